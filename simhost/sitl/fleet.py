"""A fleet of real ArduCopter SITL processes: one per drone, prepared as a ground station does.

:class:`SitlFleet` is the ``sitl`` :class:`~simhost.sitl.backend.VehicleBackend`:

* :meth:`start`: one ``arducopter`` per drone, each in ``<out>/sitl/FY0k/`` (eeprom, logs,
  ``console.log``), sysid ``sysid_of(k)``, SERIAL0 on TCP ``base_port + 10 k`` (the mission's
  ``--base-port`` numbering), SERIAL1 two above (the companion's, as on TELEM2), SERIAL2 three
  above (free for a user's ground station), RC-in on UDP four above; home at the drone's
  formation start (one mission origin, :mod:`simhost.sitl.geodesy`), rounded to ArduPilot's
  1e-7 degree grid.
* :meth:`prepare`: on every vehicle at once, on the ground station's own link (SERIAL0): ask for
  the streams it needs (SET_MESSAGE_INTERVAL: SIMSTATE, SIM_STATE, LOCAL_POSITION_NED,
  EKF_STATUS_REPORT, POSITION_TARGET_LOCAL_NED, EXTENDED_SYS_STATE, GLOBAL_POSITION_INT), wait
  for EKF_STATUS_REPORT's absolute horizontal position (not the pre-arm bit, which comes ~20 s
  earlier), GUIDED, arm (retried while a pre-arm check still fails), NAV_TAKEOFF to the mission
  altitude, settled there. A vehicle not ready within ``boot_timeout_s`` fails the mission
  (:class:`SitlNotReady`, naming the drone, its EKF flags and its console tail).
* :meth:`close`: ends every process by its pid (SIGTERM, SIGKILL after 3 s), idempotent; the
  mission's teardown calls it on success, failure and Ctrl-C.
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

from protocol.ids import GCS_SYSID, gcs_compid_of, sysid_of, vehicle_port
from simhost.sitl.geodesy import LOCATION_SCALING_FACTOR_INV, GeoOrigin
from simhost.sitl.process import SitlProcess, SitlSpec, serial_port
from simhost.sitl.tap import CompanionTap
from simhost.sitl.vehicle import STREAMS_US, SitlVehicle

#: parameters set on every vehicle after boot (PARAM_SET on the ground station's link)
DEFAULT_BOOT_TIMEOUT_S = 120.0
TAKEOFF_TIMEOUT_S = 90.0  # simulated seconds to climb and settle (x 1/speedup on the wall)


class SitlNotReady(RuntimeError):
    """A SITL vehicle was not ready in time (the message names it and its console tail)."""


def snap_to_e7(geo: GeoOrigin, xy: Sequence[float]) -> np.ndarray:
    """``xy`` moved onto ArduPilot's 1e-7 degree grid (a home is stored in degE7)."""
    lat, lon = geo.latlon_of_xy(float(xy[0]), float(xy[1]))
    x, y = geo.xy_of_latlon_e7(round(lat * 1e7), round(lon * 1e7))
    return np.array([x, y])


class SitlFleet:
    """See the module docstring."""

    name = "sitl"

    def __init__(
        self,
        starts_xy: Sequence[Sequence[float]],
        *,
        binary: Path,
        out_dir: Path,
        base_port: int,
        speedup: float = 1.0,
        defaults: Path | None = None,
        boot_timeout_s: float = DEFAULT_BOOT_TIMEOUT_S,
        geo: GeoOrigin | None = None,
        tlog: Any = None,
        signing_key: bytes | None = None,
        personality: Any = None,
    ) -> None:
        from simhost.vehicle.ardupilot import ArduCopter

        self.geo = geo or GeoOrigin()
        if self.geo.lat_e7 != round(self.geo.lat_e7) or self.geo.lon_e7 != round(self.geo.lon_e7):
            raise ValueError("the mission origin must lie on the 1e-7 degree grid")
        self.binary = Path(binary)
        self.out_dir = Path(out_dir)
        self.base_port = int(base_port)
        self.speedup = float(speedup)
        self.defaults = defaults
        self.boot_timeout_s = float(boot_timeout_s)
        self.signing_key = signing_key
        self.tlog = tlog
        self.personality = personality if personality is not None else ArduCopter()
        self.host = "127.0.0.1"
        self.altitude_m: float | None = None  # the mission altitude (companion_args)
        self.origins_xy = [snap_to_e7(self.geo, xy) for xy in starts_xy]
        self.processes: list[SitlProcess] = []
        self.vehicles: list[SitlVehicle] = []
        self.links: dict[int, Any] = {}
        self.taps: dict[int, Any] = {}  # CompanionTap per drone: the companion's SERIAL1 relay
        self.timings: dict[int, dict[str, float]] = {}
        self._t_start: float | None = None
        self._closed = False

    # ---- ports and links -------------------------------------------------------------------
    def instance_base_port(self, k: int) -> int:
        return vehicle_port(self.base_port, k)

    def gcs_url(self, k: int) -> str:
        """SERIAL0: the mission's ground station (the conductor)."""
        return f"tcp:{self.host}:{serial_port(self.instance_base_port(k), 0)}"

    def companion_url(self, k: int) -> str:
        """SERIAL1 (TELEM2 on a real drone): drone k's companion, through its recording relay
        (:mod:`simhost.sitl.tap`: the companion's packets in ``mission.tlog``)."""
        if k in self.taps:
            return f"tcp:{self.host}:{self.taps[k].port}"
        return f"tcp:{self.host}:{serial_port(self.instance_base_port(k), 1)}"

    def spare_url(self, k: int) -> str:
        """SERIAL2: free for a user's ground station (MAVProxy, QGroundControl)."""
        return f"tcp:{self.host}:{serial_port(self.instance_base_port(k), 2)}"

    def url(self, k: int) -> str:
        return self.gcs_url(k)

    def gcs_links(self) -> dict[int, Any]:
        return dict(self.links)

    def __len__(self) -> int:
        return len(self.vehicles)

    def __getitem__(self, k: int) -> SitlVehicle:
        return self.vehicles[k]

    def __iter__(self) -> Iterator[SitlVehicle]:
        return iter(self.vehicles)

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self.processes if p.pid is not None]

    # ---- start -----------------------------------------------------------------------------
    def start(self) -> None:
        from protocol.mavlink import MavlinkLink

        self._t_start = time.monotonic()
        try:
            for k, origin in enumerate(self.origins_xy):
                spec = SitlSpec(
                    binary=self.binary,
                    workdir=self.out_dir / f"FY{k:02d}",
                    instance=k,
                    sysid=sysid_of(k),
                    base_port=self.instance_base_port(k),
                    home=self.geo.home_arg(float(origin[0]), float(origin[1])),
                    speedup=self.speedup,
                    defaults=self.defaults,
                )
                proc = SitlProcess(spec)
                self.processes.append(proc)
                proc.start()
                self.timings[k] = {}
            for k, origin in enumerate(self.origins_xy):
                link = MavlinkLink(
                    self.gcs_url(k),
                    source_system=GCS_SYSID,
                    source_component=gcs_compid_of(k),
                    target_system=sysid_of(k),
                    signing_key=self.signing_key,
                    is_gcs=True,
                    position_interval_us=STREAMS_US[32],
                    reconnect_delay_s=0.1,
                )
                self.vehicles.append(
                    SitlVehicle(k, origin, self.geo, link, speedup=self.speedup, tlog=self.tlog)
                )
                self.links[k] = link
                link.start()
                tap = CompanionTap(
                    (self.host, serial_port(self.instance_base_port(k), 1)),
                    tlog=self.tlog,
                    sysid=sysid_of(k),
                )
                self.taps[k] = tap
                tap.start()
                self.vehicles[k].counters_from = tap.counters
        except BaseException:
            self.close()
            raise

    # ---- prepare ---------------------------------------------------------------------------
    def companion_args(self, k: int) -> tuple[str, ...]:
        """The companion's hold altitude: the mission's (``altitude_m``, set by the mission
        before the companions start). Without it a companion of a silent mission, which never
        hears an announcement's altitude, held where NAV_TAKEOFF left the vehicle (9.96 m of
        10, measured: ArduCopter reports the take-off done within a few centimetres)."""
        alt = self.altitude_m
        return () if alt is None else ("--altitude-m", repr(float(alt)))

    def prepare(self, altitude_m: float, *, events: Any = None) -> None:
        """Every vehicle at once: streams, EKF ready, GUIDED, armed, at ``altitude_m``."""
        errors: dict[int, BaseException] = {}

        def one(k: int) -> None:
            try:
                self._prepare_one(k, altitude_m)
                if events is not None:
                    events.log("vehicle_ready", uav=k, altitude_m=altitude_m, **self.timings[k])
            except BaseException as exc:  # reported below, in drone order
                errors[k] = exc

        with ThreadPoolExecutor(max_workers=max(1, len(self.vehicles))) as pool:
            list(pool.map(one, range(len(self.vehicles))))
        if errors:
            k = min(errors)
            exc = errors[k]
            others = sorted(set(errors) - {k})
            more = f" (also not ready: {', '.join(f'FY{j:02d}' for j in others)})" if others else ""
            raise SitlNotReady(f"{exc}{more}") from exc

    def _fail(self, k: int, what: str) -> SitlNotReady:
        v, p = self.vehicles[k], self.processes[k]
        code = p.returncode()
        state = f"exited with code {code}" if code is not None else f"pid {p.pid} running"
        texts = "; ".join(list(v.statustext)[-3:])
        return SitlNotReady(
            f"SITL vehicle FY{k:02d} {what} (process {state}, EKF flags {v.ekf_flags:#06x}"
            f"{', last STATUSTEXT: ' + texts if texts else ''}); console "
            f"{p.console_path} ends:\n{p.console_tail()}"
        )

    def _prepare_one(self, k: int, altitude_m: float) -> None:
        v, link, p = self.vehicles[k], self.links[k], self.processes[k]
        assert self._t_start is not None
        deadline = self._t_start + self.boot_timeout_s
        t = self.timings[k]

        def left() -> float:
            return deadline - time.monotonic()

        def alive_or_fail(what: str) -> None:
            if not p.running():
                raise self._fail(k, what)

        try:
            link.wait_vehicle(max(0.0, left()))
        except TimeoutError:
            raise self._fail(k, f"sent no HEARTBEAT within {self.boot_timeout_s:g} s") from None
        t["heartbeat_s"] = time.monotonic() - self._t_start
        self._ask_streams(k, deadline)
        if not v.wait(lambda: v.ekf_ready() or not p.running(), max(0.0, left())):
            raise self._fail(
                k, f"EKF without absolute horizontal position after {self.boot_timeout_s:g} s"
            )
        alive_or_fail("exited before its EKF was ready")
        t["ekf_ready_s"] = time.monotonic() - self._t_start
        self._command(k, "GUIDED", lambda: link.set_mode("GUIDED", timeout_s=2.0), deadline)
        self._command(k, "arm", lambda: link.arm(timeout_s=2.0), deadline)
        t["armed_s"] = time.monotonic() - self._t_start
        self._command(k, "takeoff", lambda: link.takeoff(altitude_m, timeout_s=2.0), deadline)
        climb_deadline = time.monotonic() + TAKEOFF_TIMEOUT_S / self.speedup + 30.0

        def at_altitude() -> bool:
            ned = v.ekf_local_ned
            return ned is not None and abs(-ned[2] - altitude_m) < 0.05

        if not v.wait(at_altitude, max(0.0, climb_deadline - time.monotonic())):
            raise self._fail(k, f"not at {altitude_m:g} m after the takeoff")
        t["at_altitude_s"] = time.monotonic() - self._t_start
        # from here on every GUIDED target is the companion's: their altitudes are the mission's
        # (during the take-off ArduCopter reports its target with z = 0)
        with v._cond:
            v.targets_applied = 0
            v.target_downs.clear()

    def _command(self, k: int, what: str, send: Any, deadline: float) -> None:
        """Send until accepted (ArduCopter refuses while a pre-arm check fails, e.g. right
        after the EKF switched to GPS), up to the deadline."""
        last: object = None
        while True:
            try:
                last = send()
                if last == 0:
                    return
            except TimeoutError as exc:
                last = exc
            if time.monotonic() > deadline or not self.processes[k].running():
                raise self._fail(k, f"refused {what} (last answer {last})")
            time.sleep(0.5 / self.speedup)

    def _ask_streams(self, k: int, deadline: float) -> None:
        link = self.links[k]
        for mid, us in STREAMS_US.items():
            while True:
                try:
                    if link.request_message_interval(mid, us, timeout_s=1.0) == 0:
                        break
                except TimeoutError:
                    pass
                if time.monotonic() > deadline:
                    raise self._fail(k, f"did not accept a stream request for message {mid}")

    def set_param(self, k: int, name: str, value: float) -> None:
        """PARAM_SET on the ground station's link (simulator parameters: wind, GPS faults)."""
        link = self.links[k]
        pkt = link.encoder.pack("param_set", sysid_of(k), 1, name.encode(), float(value), 9)
        link.send_bytes(pkt)

    # ---- the report ------------------------------------------------------------------------
    def records(self) -> dict[str, dict[str, Any]]:
        """Per vehicle: start-to-ready timings, EKF-vs-truth offset now, largest overshoot."""
        out: dict[str, dict[str, Any]] = {}
        for v in self.vehicles:
            rec = {
                "pid": self.processes[v.drone_id].pid,
                "workdir": str(self.processes[v.drone_id].spec.workdir),
                **{k: round(s, 3) for k, s in self.timings.get(v.drone_id, {}).items()},
                **v.record(),
            }
            if "ekf_ready_s" in rec:
                rec["start_to_ready_s"] = rec.get("at_altitude_s", rec["ekf_ready_s"])
            out[str(v.drone_id)] = rec
        return out

    def truth_xy(self) -> np.ndarray:
        return np.stack([v.position_xy for v in self.vehicles])

    def measure_hold(self, hold_s: float, rate_hz: float = 10.0) -> dict[str, float]:
        """Sample every vehicle's truth and EKF (formation frame) at ``rate_hz`` for ``hold_s``
        simulated seconds while it holds: per vehicle the truth's wander (largest distance from
        its mean) and the EKF-vs-truth offset (mean, least, largest) go in its record
        (``final_hold``); returns the fleet's worst."""
        n = len(self.vehicles)
        truth: list[list[np.ndarray]] = [[] for _ in range(n)]
        ekf: list[list[np.ndarray]] = [[] for _ in range(n)]
        end = time.monotonic() + hold_s / self.speedup
        while time.monotonic() < end:
            for k, v in enumerate(self.vehicles):
                truth[k].append(v.position_xy)
                ekf[k].append(v.ekf_xy)
            time.sleep(1.0 / rate_hz)
        out = {"max_truth_wander_m": 0.0, "min_ekf_vs_truth_m": math.inf}
        out["max_ekf_vs_truth_m"] = 0.0
        for k, v in enumerate(self.vehicles):
            t, e = np.asarray(truth[k]), np.asarray(ekf[k])
            ok = np.all(np.isfinite(t), axis=1) & np.all(np.isfinite(e), axis=1)
            t, e = t[ok], e[ok]
            if not len(t):
                continue
            wander = float(np.max(np.hypot(*(t - t.mean(axis=0)).T)))
            off = np.hypot(*(e - t).T)
            v.final_hold = {
                "hold_s": hold_s,
                "samples": len(t),
                "truth_mean_xy": [float(x) for x in t.mean(axis=0)],
                "truth_wander_m": wander,
                "ekf_vs_truth_mean_m": float(off.mean()),
                "ekf_vs_truth_min_m": float(off.min()),
                "ekf_vs_truth_max_m": float(off.max()),
            }
            out["max_truth_wander_m"] = max(out["max_truth_wander_m"], wander)
            out["min_ekf_vs_truth_m"] = min(out["min_ekf_vs_truth_m"], float(off.min()))
            out["max_ekf_vs_truth_m"] = max(out["max_ekf_vs_truth_m"], float(off.max()))
        self.final_hold = out
        return out

    # ---- close -----------------------------------------------------------------------------
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for tap in self.taps.values():
            with contextlib.suppress(Exception):
                tap.close()
        for link in self.links.values():
            with contextlib.suppress(Exception):
                link.close()
        for p in self.processes:  # SIGTERM all first: they exit in parallel
            p.terminate()
        for p in self.processes:
            p.stop()

    def __enter__(self) -> SitlFleet:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["LOCATION_SCALING_FACTOR_INV", "SitlFleet", "SitlNotReady", "snap_to_e7"]
