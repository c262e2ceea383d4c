"""A fleet of real PX4 SITL (SIH) processes: one per drone, prepared as a PX4 ground station.

:class:`Px4Fleet` is the ``px4-sitl`` :class:`~simhost.sitl.backend.VehicleBackend`:

* :meth:`start`: claims free instance numbers (:func:`~simhost.px4sitl.process.claim_instances`:
  unique on the machine, so missions and tests side by side never clash), starts one
  ``bin/px4 -i N`` per drone in ``<out>/px4/FY0k/`` (nice -10 as root:
  :func:`~simhost.px4sitl.process.default_nice`), MAV_SYS_ID ``sysid_of(k)``, home
  (SIH_LOC_LAT0/LON0) at the drone's formation start on the 1e-7 degree grid, and opens the
  ground station link (UDP, ``18470 + N``) and the SIH truth link (``19410 + N``) of each.
* :meth:`prepare`: on every vehicle at once, as a PX4 ground station does: global position and
  home (HOME_POSITION), ``MIS_TAKEOFF_ALT`` = the mission altitude, arm (retried while a
  preflight check refuses), NAV_TAKEOFF (home altitude + the mission altitude, AMSL), hover in
  AUTO.LOITER at the altitude, then OFFBOARD once the companion's setpoints stream (PX4 refuses
  OFFBOARD without them: retried while it answers TEMPORARILY_REJECTED / FAILED).
* the companion of drone k is on its instance's onboard link: it listens on ``14540 + N``
  (:meth:`companion_url`), PX4 on ``14580 + N``.
* :meth:`close`: SIGTERM to every pid (in parallel), SIGKILL after 5 s, then each instance's
  /tmp files (PX4's sock and lock, our claim). Idempotent.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from protocol.ids import GCS_SYSID, gcs_compid_of, sysid_of
from simhost.px4sitl.geodesy import Px4Geo
from simhost.px4sitl.process import (
    DEFAULT_BOOT_TIMEOUT_S,
    Px4Process,
    Px4Spec,
    claim_instances,
    default_nice,
    release_instance,
)
from simhost.px4sitl.tap import OnboardTap
from simhost.px4sitl.vehicle import Px4Vehicle

TAKEOFF_TIMEOUT_S = 90.0  # wall seconds from the takeoff command to the hover at the altitude
#: "climbing" after the takeoff command: this far above home (the EKF altitude of a PX4 on the
#: ground wanders -0.3..+1.0 m about home, measured: a 0.5 m threshold once passed on the ground)
TAKEOFF_CLIMB_M = 2.0
#: how long the climb may take to start (PX4 climbs at MPC_TKO_SPEED 1.5 m/s once spooled up)
TAKEOFF_START_S = 20.0
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_REPOSITION = 192
#: the EKF's global position this close to the formation start before OFFBOARD
START_TOLERANCE_M = 0.3
MAV_RESULT_ACCEPTED = 0
#: the report's altitude check on PX4: its EKF altitude wanders at GPS grade (0.32 m measured
#: after the rounds of a 5-drone mission; docs/sitl.md), not ArduCopter's centimetres
PX4_ALTITUDE_TOLERANCE_M = 0.6
#: what PX4 does when the companion's setpoints stop (COM_OF_LOSS_T): Hold (AUTO.LOITER), as the
#: built-in personality; PX4's default 0 (Position mode) needs an RC this simulation has not
OFFBOARD_LOSS_ACTION = ("COM_OBL_RC_ACT", 5)
#: the hold after the last round over which the hover wander is measured (truth, 10 Hz)
HOVER_MEASURE_S = 10.0


class Px4NotReady(RuntimeError):
    """A PX4 vehicle was not ready in time (the message names it and its console tail)."""


class Px4Fleet:
    """See the module docstring."""

    name = "px4-sitl"

    def __init__(
        self,
        starts_xy: Sequence[Sequence[float]],
        *,
        px4_dir: Path,
        out_dir: Path,
        speed_factor: float = 1.0,
        boot_timeout_s: float = DEFAULT_BOOT_TIMEOUT_S,
        offboard_timeout_s: float = 60.0,
        geo: Px4Geo | None = None,
        tlog: Any = None,
        signing_key: bytes | None = None,
        instances: Sequence[int] | None = None,
        nice: int | None = None,
    ) -> None:
        from simhost.vehicle.px4 import PX4

        self.geo = geo or Px4Geo()
        self.px4_dir = Path(px4_dir)
        self.out_dir = Path(out_dir)
        self.speedup = float(speed_factor)
        self.boot_timeout_s = float(boot_timeout_s)
        self.offboard_timeout_s = float(offboard_timeout_s)
        self.tlog = tlog
        self.signing_key = signing_key  # PX4 SITL here runs unsigned (docs/sitl.md)
        self.personality = PX4()
        self.nice = default_nice() if nice is None else nice
        self.host = "127.0.0.1"
        self.starts_xy = [np.asarray(xy, dtype=float) for xy in starts_xy]
        self.origins_xy = [np.array(self.geo.snap(float(x), float(y))) for x, y in self.starts_xy]
        self._given_instances = list(instances) if instances is not None else None
        self.instances: list[int] = []
        self.processes: list[Px4Process] = []
        self.vehicles: list[Px4Vehicle] = []
        self.links: dict[int, Any] = {}
        self.truth_links: dict[int, Any] = {}
        #: the onboard relays (OnboardTap), by drone: ``inbound_filter`` like the built-in
        #: vehicle servers', so ``--setpoint-loss`` cuts a real PX4's setpoints
        self.servers: dict[int, Any] = {}
        self.timings: dict[int, dict[str, float]] = {}
        self.altitude_m: float | None = None
        self._t_start: float | None = None
        self._closed = False

    # ---- ports and links -------------------------------------------------------------------
    def ports(self, k: int) -> Any:
        return self.processes[k].spec.ports

    def companion_url(self, k: int) -> str:
        """The onboard link of drone k's instance (PX4 listens on ``14580 + N``, sends to
        ``14540 + N``) through its relay (:mod:`simhost.px4sitl.tap`: counted, recorded, cut by
        ``--setpoint-loss``); without the relay, ``udpin`` on ``14540 + N`` itself."""
        if k in self.servers:
            return f"udpout:{self.host}:{self.servers[k].port}"
        return f"udpin:{self.host}:{self.ports(k).onboard_remote}"

    def gcs_url(self, k: int) -> str:
        return f"udpin:{self.host}:{self.ports(k).gcs_remote}"

    def url(self, k: int) -> str:
        return self.gcs_url(k)

    def spare_url(self, k: int) -> str:
        """The instance's spare link (a user's ground station): PX4 sends to ``18370 + N``."""
        return f"udpin:{self.host}:{self.ports(k).spare_remote}"

    def mavsdk_url(self, k: int) -> str:
        """The spare link in MAVSDK's spelling (it listens where PX4 sends, ``18370 + N``)."""
        return f"udpin://{self.host}:{self.ports(k).spare_remote}"

    def companion_args(self, k: int) -> tuple[str, ...]:
        """The companion's hold altitude: the mission's, above the ground (home)."""
        return () if self.altitude_m is None else ("--altitude-m", repr(float(self.altitude_m)))

    def boot_params(self) -> tuple[tuple[str, float], ...]:
        """Parameters set at boot (before the commander starts): the offboard-loss action Hold
        (``COM_OBL_RC_ACT`` 5; PX4's default 0, Position mode, cannot run without an RC: "Matching
        flight task was not able to run", the vehicle descended and landed, measured) and the
        takeoff altitude."""
        out: tuple[tuple[str, float], ...] = ((OFFBOARD_LOSS_ACTION[0], OFFBOARD_LOSS_ACTION[1]),)
        if self.altitude_m is None:
            return out
        return (*out, ("MIS_TAKEOFF_ALT", float(self.altitude_m)))

    def gcs_links(self) -> dict[int, Any]:
        return dict(self.links)

    def __len__(self) -> int:
        return len(self.vehicles)

    def __getitem__(self, k: int) -> Px4Vehicle:
        return self.vehicles[k]

    def __iter__(self) -> Iterator[Px4Vehicle]:
        return iter(self.vehicles)

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self.processes if p.pid is not None]

    # ---- start -----------------------------------------------------------------------------
    def start(self) -> None:
        from protocol.mavlink import MavlinkLink

        self._t_start = time.monotonic()
        try:
            n = len(self.starts_xy)
            self.instances = self._given_instances or claim_instances(n)
            for k, origin in enumerate(self.origins_xy):
                lat, lon = self.geo.home_e7(float(origin[0]), float(origin[1]))
                spec = Px4Spec(
                    px4_dir=self.px4_dir,
                    workdir=self.out_dir / f"FY{k:02d}",
                    instance=self.instances[k],
                    sysid=sysid_of(k),
                    home_lat_e7=lat,
                    home_lon_e7=lon,
                    speed_factor=self.speedup,
                    nice=self.nice,
                    params=self.boot_params(),
                )
                proc = Px4Process(spec)
                self.processes.append(proc)
                proc.start()
                self.timings[k] = {}
            for k, origin in enumerate(self.origins_xy):
                ports = self.ports(k)
                link = MavlinkLink(
                    f"udpin:{self.host}:{ports.gcs_remote}",
                    source_system=GCS_SYSID,
                    source_component=gcs_compid_of(k),
                    target_system=sysid_of(k),
                    is_gcs=True,
                    position_interval_us=50_000,
                    reconnect_delay_s=0.1,
                )
                truth = MavlinkLink(
                    f"udpin:{self.host}:{ports.sih_remote}",
                    source_system=GCS_SYSID,
                    source_component=gcs_compid_of(k),
                    target_system=sysid_of(k),
                    is_gcs=True,
                    heartbeat_rate_hz=0.0,
                    request_streams=False,
                )
                self.vehicles.append(
                    Px4Vehicle(
                        k, origin, self.geo, link, truth=truth, speedup=self.speedup, tlog=self.tlog
                    )
                )
                self.links[k] = link
                self.truth_links[k] = truth
                link.start()
                truth.start()
                tap = OnboardTap(ports.onboard_local, ports.onboard_remote, tlog=self.tlog)
                self.servers[k] = tap
                tap.start()
                self.vehicles[k].counters_from = tap.counters
        except BaseException:
            self.close()
            raise

    # ---- prepare ---------------------------------------------------------------------------
    def prepare(self, altitude_m: float, *, events: Any = None, offboard: bool = True) -> None:
        """Every vehicle at once: ready, armed, at ``altitude_m`` above home, then (``offboard``)
        OFFBOARD once its companion streams."""
        self.altitude_m = float(altitude_m)
        errors: dict[int, BaseException] = {}

        def one(k: int) -> None:
            try:
                self._prepare_one(k, altitude_m)
                if offboard:
                    self.offboard(k)
                if events is not None:
                    events.log("vehicle_ready", uav=k, altitude_m=altitude_m, **self.timings[k])
            except BaseException as exc:
                errors[k] = exc

        with ThreadPoolExecutor(max_workers=max(1, len(self.vehicles))) as pool:
            list(pool.map(one, range(len(self.vehicles))))
        if errors:
            k = min(errors)
            others = sorted(set(errors) - {k})
            more = f" (also not ready: {', '.join(f'FY{j:02d}' for j in others)})" if others else ""
            raise Px4NotReady(f"{errors[k]}{more}") from errors[k]

    def _fail(self, k: int, what: str) -> Px4NotReady:
        v, p = self.vehicles[k], self.processes[k]
        code = p.returncode()
        state = f"exited with code {code}" if code is not None else f"pid {p.pid} running"
        texts = "; ".join(list(v.statustext)[-3:])
        return Px4NotReady(
            f"PX4 vehicle FY{k:02d} (instance {p.spec.instance}) {what} (process {state}"
            f"{', last STATUSTEXT: ' + texts if texts else ''}); console {p.console_path} ends:\n"
            f"{p.console_tail()}"
        )

    def _prepare_one(self, k: int, altitude_m: float) -> None:
        v, link, p = self.vehicles[k], self.links[k], self.processes[k]
        assert self._t_start is not None
        deadline = self._t_start + self.boot_timeout_s
        t = self.timings[k]

        def left() -> float:
            return max(0.0, deadline - time.monotonic())

        try:
            link.wait_vehicle(left())
        except TimeoutError:
            raise self._fail(k, f"sent no HEARTBEAT within {self.boot_timeout_s:g} s") from None
        t["heartbeat_s"] = time.monotonic() - self._t_start
        if not v.wait(lambda: v.ready() or not p.running(), left()):
            raise self._fail(k, f"without global position and home after {self.boot_timeout_s:g} s")
        if not p.running():
            raise self._fail(k, "exited before it was ready")
        t["ready_s"] = time.monotonic() - self._t_start
        self.set_param(k, "MIS_TAKEOFF_ALT", float(altitude_m))
        home_amsl = self._home_amsl_m(k)  # before arming: the takeoff follows the arm at once
        attempts = 0
        while True:  # PX4 disarms by itself when the takeoff does not follow (COM_DISARM_PRFLT)
            attempts += 1
            self._command(k, "arm", lambda: link.arm(timeout_s=2.0), deadline)
            t["armed_s"] = time.monotonic() - self._t_start

            def armed() -> bool:
                st = link.state
                return st is not None and st.armed

            # the COMMAND_ACK comes before the HEARTBEAT that says armed: without this wait the
            # climb check below saw "not armed" at once and burnt the attempts (measured)
            v.wait(armed, 5.0)
            # PX4 sets home again at arming (its altitude moved by up to 1.9 m, measured: the
            # takeoff to the old home + 10 m hovered at 11.87 m): the next HOME_POSITION (1 Hz)
            n_home = v.home_messages
            if v.wait(lambda n=n_home: v.home_messages > n, 1.5):
                home_amsl = self._home_amsl_m(k)
            amsl = home_amsl + altitude_m
            self._command(k, "takeoff", lambda a=amsl: self._takeoff(k, a), deadline)

            def climbing() -> bool:  # above TAKEOFF_CLIMB_M, or disarmed by itself
                return not armed() or v.altitude_m > TAKEOFF_CLIMB_M

            v.wait(climbing, max(1.0, min(TAKEOFF_START_S, deadline - time.monotonic())))
            if armed() and v.altitude_m > TAKEOFF_CLIMB_M:
                break
            if armed():
                # armed, in AUTO.TAKEOFF, "Takeoff detected", and still on the ground after 20 s
                # (once in a suite run: 130 s at 0.3 m about home, the other five climbed): disarm
                # it (forced: its land detector thinks it flies) and take off again
                t["takeoff_stuck"] = t.get("takeoff_stuck", 0) + 1
                with contextlib.suppress(TimeoutError):
                    link.disarm(timeout_s=2.0, force=True)
                v.wait(lambda: not armed(), 5.0)
            # no attempt limit: under load PX4's health checks refuse arming for longer
            # ("Arming denied: Resolve system health failures first", measured at load 6-13:
            # 5 attempts were not enough); the boot deadline bounds the retries
            if time.monotonic() > deadline:
                raise self._fail(k, f"did not take off ({attempts} attempts)")
        t["takeoff_attempts"] = attempts
        climb_deadline = time.monotonic() + TAKEOFF_TIMEOUT_S

        def hovering() -> bool:
            st = link.state
            return (
                st is not None
                and st.mode == "AUTO.LOITER"
                # near the altitude: DO_REPOSITION below sets it exactly above the current home
                and abs(v.altitude_m - altitude_m) < 2.5
                and v.landed_state == 2  # IN_AIR
            )

        if not v.wait(hovering, max(0.0, climb_deadline - time.monotonic())):
            raise self._fail(
                k, f"not hovering at {altitude_m:g} m after the takeoff (at {v.altitude_m:.2f} m)"
            )
        t["at_altitude_s"] = time.monotonic() - self._t_start
        self._goto_start(k, altitude_m, climb_deadline)
        t["at_start_s"] = time.monotonic() - self._t_start

    def _goto_start(self, k: int, altitude_m: float, deadline: float) -> None:
        """Fly back over the formation start (DO_REPOSITION by COMMAND_INT, degE7, AMSL) and
        wait until the EKF's global position is within :data:`START_TOLERANCE_M` of it.

        Measured: PX4 SIH drifts 1-3 m during boot and takeoff (its yaw and velocity estimates
        settle while it climbs), and the references FY00/FY01 never move afterwards, so
        without this the whole formation frame was 2.7 m off (6-drone run, final error 6 m)."""
        v, link = self.vehicles[k], self.links[k]
        lat, lon = self.geo.home_e7(*(float(c) for c in self.origins_xy[k]))
        amsl = self._home_amsl_m(k) + altitude_m
        acks: list[int] = []

        def on(msg: Any) -> None:
            if msg.get_msgId() == 77 and msg.command == MAV_CMD_DO_REPOSITION:
                acks.append(int(msg.result))

        link.add_listener(on)
        pkt = link.encoder.pack(
            "command_int", sysid_of(k), 1, 0, MAV_CMD_DO_REPOSITION, 0, 0,
            -1.0, 1.0, 0.0, math.nan, lat, lon, amsl,
        )  # fmt: skip
        while not acks or acks[-1] != MAV_RESULT_ACCEPTED:
            if time.monotonic() > deadline:
                raise self._fail(k, f"refused DO_REPOSITION to its start (answers {acks})")
            link.send_bytes(pkt)
            v.wait(lambda: bool(acks), 1.0)
        start = self.origins_xy[k]

        def there() -> bool:
            g = v.global_xy
            ned = v.ekf_local_ned
            return (
                bool(np.all(np.isfinite(g)))
                and float(np.hypot(*(g - start))) < START_TOLERANCE_M
                and abs(v.altitude_m - altitude_m) < 0.5
                and ned is not None
                and math.hypot(*v._ekf_vel[:2]) < 0.3
            )

        if not v.wait(there, max(5.0, deadline - time.monotonic())):
            g = v.global_xy
            raise self._fail(
                k, f"not over its start after DO_REPOSITION ({float(np.hypot(*(g - start))):.2f} m)"
            )
        self.timings[k]["start_offset_truth_m"] = float(np.hypot(*(v.position_xy - start)))

    def _takeoff(self, k: int, amsl_m: float) -> int:
        nan = math.nan
        return self.links[k].command_long(
            MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, amsl_m, timeout_s=2.0
        )

    def _home_amsl_m(self, k: int) -> float:
        v = self.vehicles[k]
        if v.home_amsl_m is not None:  # HOME_POSITION streams on the ground station link
            return v.home_amsl_m
        got: list[float] = []

        def on(msg: Any) -> None:
            if msg.get_msgId() == 242:
                got.append(msg.altitude / 1000.0)

        link = self.links[k]
        link.add_listener(on)
        deadline = time.monotonic() + 10.0
        while not got and time.monotonic() < deadline:
            with contextlib.suppress(TimeoutError):
                link.command_long(410, timeout_s=1.0)  # MAV_CMD_GET_HOME_POSITION
            time.sleep(0.2)
        if not got:
            raise TimeoutError("no HOME_POSITION altitude")
        return got[-1]

    def offboard(self, k: int, timeout_s: float | None = None) -> None:
        """Switch drone k to OFFBOARD, retried while PX4 refuses (no setpoint stream yet)."""
        v, link = self.vehicles[k], self.links[k]
        main, _ = self.personality.mode_params("OFFBOARD")
        deadline = time.monotonic() + (timeout_s or self.offboard_timeout_s)
        last: object = None
        while time.monotonic() < deadline:
            try:
                last = link.set_custom_mode(main, timeout_s=2.0)
            except TimeoutError as exc:
                last = exc
            if last == MAV_RESULT_ACCEPTED and v.wait(
                lambda: link.state is not None and link.state.mode == "OFFBOARD", 3.0
            ):
                if self._t_start is not None:
                    self.timings[k]["offboard_s"] = time.monotonic() - self._t_start
                return
            time.sleep(0.5)
        raise self._fail(k, f"refused OFFBOARD (last answer {last}; is its companion streaming?)")

    def set_mode(self, k: int, mode: str, timeout_s: float = 2.0) -> int:
        """A ground station's mode change (``AUTO.LOITER`` = HOLD, ``AUTO.RTL``, ``OFFBOARD``)."""
        main, sub = self.personality.mode_params(mode)
        return self.links[k].set_custom_mode(main, sub, timeout_s=timeout_s)

    def _command(self, k: int, what: str, send: Any, deadline: float) -> None:
        last: object = None
        while True:
            try:
                last = send()
                if last == MAV_RESULT_ACCEPTED:
                    return
            except TimeoutError as exc:
                last = exc
            if time.monotonic() > deadline or not self.processes[k].running():
                raise self._fail(k, f"refused {what} (last answer {last})")
            time.sleep(1.0)

    def set_param(self, k: int, name: str, value: float, param_type: int = 9) -> None:
        """PARAM_SET on the ground station's link (9 REAL32, 6 INT32), sent twice (UDP)."""
        link = self.links[k]
        pkt = link.encoder.pack(
            "param_set", sysid_of(k), 1, name.encode(), float(value), param_type
        )
        for _ in range(2):
            link.send_bytes(pkt)

    # ---- the report ------------------------------------------------------------------------
    def records(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for v in self.vehicles:
            p = self.processes[v.drone_id]
            rec = {
                "pid": p.pid,
                "instance": p.spec.instance,
                "workdir": str(p.spec.workdir),
                **{k: round(s, 3) for k, s in self.timings.get(v.drone_id, {}).items()},
                **v.record(),
            }
            if "at_altitude_s" in rec:
                rec["start_to_ready_s"] = rec["at_altitude_s"]
            out[str(v.drone_id)] = rec
        return out

    def measure_hover(self, duration_s: float = 10.0) -> float:
        """Every vehicle's truth sampled at 10 Hz for ``duration_s`` while it holds its last
        target: each one's wander (largest distance from the mean of its samples) goes in its
        record; returns the largest."""
        samples: dict[int, np.ndarray] = {}

        def one(k: int) -> None:
            samples[k] = self.vehicles[k].truth_samples(duration_s)

        with ThreadPoolExecutor(max_workers=max(1, len(self.vehicles))) as pool:
            list(pool.map(one, range(len(self.vehicles))))
        worst = 0.0
        for k, s in samples.items():
            s = s[np.all(np.isfinite(s), axis=1)]
            w = float(np.max(np.hypot(*(s - s.mean(axis=0)).T))) if len(s) else math.nan
            self.vehicles[k].hover_wander_m = w
            self.vehicles[k].hover_mean_xy = s.mean(axis=0) if len(s) else None
            worst = max(worst, w) if math.isfinite(w) else worst
        self.hover_wander_m = worst
        return worst

    def add_to_report(self, rep: dict[str, Any]) -> None:
        """The PX4 summary (hover wander, setpoint and true altitudes) and PX4's altitude
        tolerance (GPS grade: the EKF's own altitude wanders, :data:`PX4_ALTITUDE_TOLERANCE_M`),
        the report's altitude check done again with it."""
        from simhost.report import altitude_check

        recs = list(rep.get("sitl", {}).values())
        rep["altitude_tolerance_m"] = PX4_ALTITUDE_TOLERANCE_M
        rep["summary"].update(altitude_check(rep))
        alts = sorted({a for r in recs for a in r.get("target_altitudes_m", [])})
        final = rep["summary"].get("final_max_error_m")
        wander = getattr(self, "hover_wander_m", None)
        rep["px4_summary"] = {
            "instances": list(self.instances),
            "hover_wander_m": wander,
            "final_max_error_m": final,
            "final_error_over_wander": (final / wander) if final and wander else None,
            # each vehicle's mean truth over the hold against its desired place: the formation's
            # error without the wander of one instant
            "final_mean_max_error_m": self._mean_error(rep),
            "setpoint_altitudes_m": alts,
            "setpoints_at_mission_altitude": bool(alts)
            and all(abs(a - float(self.altitude_m or 0)) < 1e-3 for a in alts),
            "true_altitudes_m": [r.get("true_altitude_m") for r in recs],
            "home_down_m": [r.get("home_down_m") for r in recs],
        }

    def _mean_error(self, rep: dict[str, Any]) -> float | None:
        desired = rep.get("desired_xy")
        means = [getattr(v, "hover_mean_xy", None) for v in self.vehicles]
        if desired is None or any(m is None for m in means):
            return None
        d = np.asarray(desired, dtype=float)
        return float(max(np.hypot(*(np.asarray(m) - d[i])) for i, m in enumerate(means)))

    def truth_xy(self) -> np.ndarray:
        return np.stack([v.position_xy for v in self.vehicles])

    # ---- close -----------------------------------------------------------------------------
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for link in [*self.links.values(), *self.truth_links.values(), *self.servers.values()]:
            with contextlib.suppress(Exception):
                link.close()
        for p in self.processes:  # SIGTERM all first: they exit in parallel
            p.terminate()
        for p in self.processes:
            p.stop()
        started = {p.spec.instance for p in self.processes}
        for n in self.instances:  # claimed but never started (a failure half-way)
            if n not in started:
                release_instance(n)

    def __enter__(self) -> Px4Fleet:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["Px4Fleet", "Px4NotReady"]
