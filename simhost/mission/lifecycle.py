"""A live SITL mission as a lifecycle object: set up, wait until ready, run the rounds, tear
down, report.

::

    with Mission(cfg, progress) as m:  # set-up: plan, router, fleet, sensor, conductor, companions
        m.wait_ready()                 # vehicles GUIDED at altitude; companions alive and ready
        m.run_rounds()                 # the schedule; faults run on the conductor's round hooks
    rep = m.report()                   # report.json, report.md, plots (after the teardown)

or ``Mission(cfg, progress).run()`` (:func:`run_mission`). Everything set up is registered on one
:class:`contextlib.ExitStack` as it is made, so teardown closes it in reverse order (faults,
companions, conductor, sensor, fleet, Zenoh session, router process, tlog, event log) also when
set-up fails half-way. Outputs in ``cfg.out_dir``: ``report.json``, ``report.md``,
``trajectories.png``, ``fitness.png``, ``mission.tlog``, ``events.jsonl`` and ``companion-K.log``
(each companion's stderr); a ``--no-spawn`` mission writes ``companions.json`` instead (each
companion's command line, :func:`write_companion_args`) before it waits for them.
"""

from __future__ import annotations

import contextlib
import secrets
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from companion.explore import get_explore_mode
from simhost import plots, report
from simhost.conductor import Conductor, ConductorError, RoundResult, round_plans
from simhost.events import EventLog
from simhost.faults import FAULTS, FaultContext, FaultSet
from simhost.mission.config import MissionConfig, MissionError
from simhost.mission.launcher import CompanionLauncher, companion_command
from simhost.mission.network import open_zenoh
from simhost.mission.noise import apply_hold_errors, companion_noise_args, settle_round
from simhost.mission.planning import MissionPlan, make_plan
from simhost.mission.reporting import build_report
from simhost.mission.resources import raise_open_files_limit, vehicle_step_timeout_s
from simhost.mission.silent import SilentMission


class Mission:
    """One live mission; see the module docstring. Attributes are None until set up."""

    def __init__(self, cfg: MissionConfig, progress: Callable[[str], None] | None = None) -> None:
        self.cfg = cfg
        self.say = progress or (lambda line: None)
        self.out = Path(cfg.out_dir)
        self.t_start = time.monotonic()
        self.timings: dict[str, float] = {}
        self.results: list[RoundResult] = []
        self.faults = FaultSet(cfg.faults.faults)
        self.plan: MissionPlan | None = None
        self.events: EventLog | None = None
        self.tlog: Any = None
        self.router: Any = None  # simhost.router.RouterProcess (--restart-router)
        self.secure: Any = None  # protocol.zenoh_security.SecureConfigs (--secure-zenoh)
        self.session: Any = None
        self.zenoh_endpoint = ""
        self.fleet: Any = None
        self.sensor: Any = None
        self.conductor: Conductor | None = None
        self.companions: CompanionLauncher | None = None
        self.fault_context: FaultContext | None = None
        self.silent: SilentMission | None = None  # --timing slotted
        self.signing_key: bytes | None = None
        self.signing_key_file: str | None = None
        self._stack = contextlib.ExitStack()
        self._final: dict[str, Any] = {"links": {}, "vehicles": {}, "live_xy": None}
        self._closed = False

    @property
    def n_drones(self) -> int:
        return self.cfg.formation.n_drones

    # ---- lifecycle -------------------------------------------------------------------------

    def __enter__(self) -> Mission:
        try:
            self.setup()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Tear down everything set up, in reverse order (idempotent)."""
        if not self._closed:
            self._closed = True
            self._stack.close()

    def run(self) -> dict[str, Any]:
        """The whole mission; returns the report dict (also written to ``cfg.out_dir``)."""
        with self:
            self.wait_ready()
            self.run_rounds()
        return self.report()

    # ---- set-up ----------------------------------------------------------------------------

    def setup(self) -> None:
        """Plan, then start the router, fleet, sensor, conductor and companions."""
        from protocol.mavlink import TlogWriter

        cfg, out, stack = self.cfg, self.out, self._stack
        out.mkdir(parents=True, exist_ok=True)
        raise_open_files_limit(self.n_drones)  # ~8 per drone (simhost.mission.resources)
        self.events = events = EventLog(out / "events.jsonl", run=cfg.network.run)
        stack.callback(events.close)
        stack.callback(lambda: events.log("mission_end", rounds=len(self.results)))
        events.log("mission_start", config=cfg.to_dict())

        self.plan = plan = self._make_plan()
        self._make_signing_key()
        self.faults.check(self.n_drones, len(plan.schedule), cfg)
        self._secure_configs()
        self.tlog = TlogWriter(out / "mission.tlog")
        stack.callback(self.tlog.close)

        t = time.monotonic()
        self._open_zenoh()
        if cfg.timing.slotted:
            self.silent = SilentMission(self)
            self.silent.start_tap(self._stack)
        self._start_fleet()
        self._start_sensor()
        self._start_conductor()
        self._start_companions()
        stack.callback(self.faults.close)
        self.fault_context = self._fault_context()
        stack.callback(self._read_links)  # first of the teardown
        self.timings["setup_s"] = time.monotonic() - t

    def _make_plan(self) -> MissionPlan:
        cfg = self.cfg
        t = time.monotonic()
        plan = make_plan(
            cfg.plan, cfg.formation, cfg.noise_spec(), hide_emitter_ids=cfg.sensor.hide_emitter_ids
        )
        self.timings["plan_s"] = time.monotonic() - t
        self.say(
            f"planned {len(plan.schedule)} rounds ({plan.info['algorithm']}, {cfg.plan.explore}) "
            f"in {self.timings['plan_s']:.2f} s; predicted final max error "
            f"{report.max_distance_m(plan.predicted_xy[-1], cfg.formation.all_desired_xy()):.2e} m"
        )
        assert self.events is not None
        self.events.log("planned", schedule=plan.schedule, **dict(plan.info.items()))
        return plan

    def _make_signing_key(self) -> None:
        if not self.cfg.network.signing:
            return
        from protocol.mavlink import load_signing_key

        key_path = self.out / "signing.key"
        # a passphrase, not raw bytes: the key is its SHA-256 (load_signing_key), as MAVProxy's
        # ``signing setup PASSPHRASE`` derives it, so a ground station can join (docs/gcs.md)
        key_path.touch(mode=0o600)
        key_path.write_text(secrets.token_hex(16) + "\n")
        key_path.chmod(0o600)
        self.signing_key_file = str(key_path)
        self.signing_key = load_signing_key(key_path)

    def _secure_configs(self) -> None:
        """The router child process (``--restart-router``), the ``--secure-zenoh`` configs."""
        from simhost.router import RouterProcess

        net = self.cfg.network
        if self.faults.needs_router_process and not net.router:
            self.router = RouterProcess(net.zenoh_listen, self.out / "router.log")
        if net.secure_zenoh:
            if net.router or self.router is not None:
                raise MissionError(
                    "--secure-zenoh configures the embedded router: do not pass --router or "
                    "--restart-router (see docs/security.md for a standalone secured router)"
                )
            from protocol.zenoh_security import secure_mission_configs

            self.secure = secure_mission_configs(
                net.run,
                self.n_drones,
                self.out / "zenoh",
                listen_endpoint=net.zenoh_listen,
                timing=self.cfg.timing.mode,
            )
            assert self.events is not None
            self.events.log("zenoh_secured", dictionary=str(self.secure.dictionary_file))

    def _open_zenoh(self) -> None:
        if self.router is not None:
            self._stack.callback(self.router.stop)  # after the session is closed
        self.session, self.zenoh_endpoint = open_zenoh(
            self.cfg.network, self.router, self.secure.router_config if self.secure else None
        )
        self._stack.callback(self.session.close)

    def _start_fleet(self) -> None:
        from simhost.vehicle import Fleet

        cfg, plan = self.cfg, self.plan
        assert plan is not None
        if cfg.fleet.sitl is not None:  # real ArduCopter or PX4 SITL processes (docs/sitl.md)
            from simhost.backends import mission_hooks

            self.fleet = mission_hooks(cfg.fleet.sitl).start_fleet(self)
            return
        self.fleet = Fleet(
            plan.start_xy,
            base_port=cfg.network.base_port,
            dynamics=cfg.fleet.dynamics,
            signing_key=self.signing_key,
            tlog=self.tlog,
            gcs_udp=cfg.network.gcs_udp_address(),
            host=cfg.network.vehicle_host,
            personality=cfg.fleet.personality(),
        )
        self._stack.callback(self._read_fleet)  # after the fleet is closed
        self._stack.callback(self.fleet.close)  # before the session: no packet after the counts
        self.fleet.start()

    def _read_fleet(self) -> None:
        self._final["vehicles"] = {v.drone_id: dict(v.counters) for v in self.fleet.vehicles}
        self._final["live_xy"] = np.stack([v.position_xy for v in self.fleet.vehicles])
        if hasattr(self.fleet, "records"):  # a real autopilot fleet (simhost.sitl)
            self._final["sitl"] = self.fleet.records()

    def _start_sensor(self) -> None:
        from simhost.sensor_service import SensorService

        vehicles = {v.drone_id: v for v in self.fleet.vehicles}
        self.sensor = SensorService(
            self.session,
            self.cfg.network.run,
            vehicles,
            self.cfg.sensor.model(),
            on_event=self.events,
            onboard=self.cfg.timing.slotted,
            # a probe is a flight under kinematic dynamics: the companion's query timeout (its
            # move model's flight time + --probe-timeout-s) bounds the wait, not this one
            probe_timeout_s=(
                2.0
                if self.cfg.fleet.dynamics == "instant" and self.cfg.fleet.sitl is None
                else 60.0
            ),
            snapshots=self.cfg.sensor.snapshots,
            heading_drift_rad=self.cfg.sensor.heading_drift_rad,
        )
        self._stack.callback(self.sensor.close)
        self.sensor.start()

    def _start_conductor(self) -> None:
        cfg = self.cfg
        self.conductor = Conductor(
            self.session,
            cfg.network.run,
            self.sensor,
            {v.drone_id: v for v in self.fleet.vehicles},
            cfg.formation,
            explore=cfg.plan.explore,
            round_timeout_s=cfg.conductor.round_timeout_s,
            resend_after_s=(
                cfg.conductor.resend_after_s
                if cfg.conductor.resend_after_s is not None
                else get_explore_mode(cfg.plan.explore).default_resend_after_s
            ),
            events=self.events,
            timing=cfg.timing.mode,
            altitude_m=cfg.fleet.altitude_m,
        )
        self._stack.callback(self.conductor.close)
        self.conductor.start()

    def _companion_command(self, k: int) -> list[str]:
        cfg, plan = self.cfg, self.plan
        assert plan is not None
        secure = self.secure
        return companion_command(
            k,
            run=cfg.network.run,
            mavlink_url=(
                self.fleet.companion_url(k)  # SITL: its own SERIAL1, never the conductor's
                if hasattr(self.fleet, "companion_url")
                else cfg.network.vehicle_url(k)
            ),
            zenoh_connect=self.zenoh_endpoint,
            signing_key_file=self.signing_key_file,
            search=plan.info["search_params"],
            formation=cfg.formation,
            extra=(
                *cfg.companions.extra_args,
                *(("--zenoh-config", str(secure.companion_configs[k])) if secure else ()),
                *(self.silent.companion_args(k) if self.silent is not None else ()),
                *companion_noise_args(cfg),
                *self.faults.companion_args(k),
                *(cfg.fleet.sitl.companion_args() if cfg.fleet.sitl is not None else ()),
                *(getattr(self.fleet, "companion_args", lambda _k: ())(k)),  # PX4: altitude
            ),
        )

    def _start_companions(self) -> None:
        assert self.events is not None
        self.companions = CompanionLauncher(self.out, self._companion_command, self.events)
        self._stack.callback(self.companions.close)
        if self.cfg.companions.spawn:
            ids = range(self.n_drones)
            self.companions.reset_logs(ids)
            for k in ids:
                if not self.faults.defers_spawn(k):
                    self.companions.spawn(k)
        else:
            write_companion_args(self.out / COMPANIONS_FILE, self._companion_command, self.n_drones)

    def _fault_context(self) -> FaultContext:
        cfg, plan = self.cfg, self.plan
        assert plan is not None and self.conductor is not None and self.events is not None
        return FaultContext(
            run=cfg.network.run,
            formation=cfg.formation,
            n_rounds=len(plan.schedule),
            seed=cfg.faults.seed,
            signing=cfg.network.signing,
            zenoh_endpoint=self.zenoh_endpoint,
            vehicle_host=cfg.network.vehicle_host,
            fleet=self.fleet,
            conductor=self.conductor,
            sensor=self.sensor,
            events=self.events,
            companions=self.companions if cfg.companions.spawn else None,
            router=self.router,
            tlog=self.tlog,
            ready_timeout_s=cfg.companions.timeout_s,
        )

    def _read_links(self) -> None:
        if self.conductor is not None:
            self._final["links"] = self.conductor.link_counters()

    # ---- ready -----------------------------------------------------------------------------

    def wait_ready(self) -> None:
        """Vehicles armed in their offboard mode (ArduPilot GUIDED, PX4 OFFBOARD) at altitude;
        every companion alive, ready and subscribed (in a silent mission: ready on its onboard
        status, then briefed). Faults that act before the takeoff (``--boot-order``) run first."""
        if self.silent is not None:
            self.silent.wait_ready()
            return
        cfg, conductor, n = self.cfg, self.conductor, self.n_drones
        assert conductor is not None and self.companions is not None
        assert self.fault_context is not None
        self.faults.before_prepare(self.fault_context)
        t = time.monotonic()
        urls = {k: cfg.network.vehicle_url(k) for k in range(n)}
        personality = self.fleet.personality
        if cfg.fleet.sitl is not None:  # real autopilots: streams, EKF, mode, arm, takeoff
            from simhost.backends import mission_hooks

            mission_hooks(cfg.fleet.sitl).prepare_fleet(self)
        else:
            conductor.prepare_vehicles(
                urls,
                altitude_m=cfg.fleet.altitude_m,
                signing_key=self.signing_key,
                personality=personality,
                # PX4's OFFBOARD step waits for the companions' setpoints: as long as they may
                # take
                timeout_s=max(vehicle_step_timeout_s(n), cfg.companions.timeout_s),
            )
            self.timings["prepare_vehicles_s"] = time.monotonic() - t
            self.say(
                f"vehicles ({personality.name}) armed, {personality.offboard_mode}, at "
                f"{cfg.fleet.altitude_m:g} m"
            )

        t = time.monotonic()
        timeout_s = cfg.companions.timeout_s
        if not cfg.companions.spawn:
            self.say(
                f"waiting for {n} companions on {self.zenoh_endpoint} (run {cfg.network.run!r}) ..."
            )
        companions = self.companions
        spawned = cfg.companions.spawn

        def all_exited() -> bool:
            return spawned and companions.exit_codes(range(n)) is not None

        missing = conductor.wait_companions(range(n), timeout_s, give_up=all_exited)
        codes = companions.exit_codes(missing) if spawned and missing else None
        if codes is not None:
            raise MissionError(
                f"companions {missing} exited before they were alive (exit codes "
                f"{sorted(set(codes.values()))}; see {self.out}/companion-K.log)"
            )
        if missing:
            raise MissionError(
                f"companions {missing} not alive after {timeout_s} s (exited children: "
                f"{len(self.companions.exited())}; see {self.out}/companion-K.log)"
            )
        not_ready = self._wait_companions_ready_reengaging(range(n), timeout_s)
        if not_ready:
            raise MissionError(f"companions not ready (uav: last state): {not_ready}")
        unmatched = self.sensor.wait_subscribers(cfg.formation.non_reference_ids, timeout_s)
        if unmatched or not conductor.wait_round_publisher(timeout_s):
            raise MissionError(f"no bearings subscriber for {unmatched} / round subscriber")
        self.timings["wait_companions_s"] = time.monotonic() - t
        self.say(f"{n} companions alive")

    def _wait_companions_ready_reengaging(self, ids: range, timeout_s: float) -> dict[int, str]:
        """Wait for the companions to be ready; meanwhile, a vehicle that left its offboard mode
        after the preparation engaged it (PX4's offboard-loss failsafe: a companion starved of
        the CPU for 2.6 s at load 18 lost OFFBOARD to Hold before the first round, measured) is
        asked for it again, as a ground station would, once a second (event
        ``offboard_reengaged``). Returns ``{uav: last state}`` of those not ready."""
        conductor = self.conductor
        assert conductor is not None
        personality = self.fleet.personality
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            pending = conductor.wait_companions_ready(ids, max(0.0, min(1.0, left)))
            if not pending or left <= 1.0:
                return pending
            for k, state in pending.items():
                try:
                    link = conductor.gcs_link(k)
                    mode = link.state.mode
                except (ConductorError, AttributeError):
                    continue  # no ground-station link or no heartbeat yet
                if state != "waiting_guided" or mode in (None, personality.offboard_mode):
                    continue
                try:
                    result: object = personality.command_mode(link, personality.offboard_mode)
                except TimeoutError as exc:
                    result = f"no answer ({exc})"
                self.events.log("offboard_reengaged", uav=k, mode_before=mode, result=result)

    # ---- rounds ----------------------------------------------------------------------------

    def run_rounds(self) -> list[RoundResult]:
        """Run the schedule round by round (faults act on the conductor's round hooks); in a
        silent mission, on the slot clock."""
        if self.silent is not None:
            return self.silent.run_rounds()
        plan, conductor = self.plan, self.conductor
        assert plan is not None and conductor is not None and self.fault_context is not None
        t = time.monotonic()
        plans = round_plans(
            plan.schedule, self.n_drones, list(plan.predicted_xy[1:]), self.cfg.formation
        )
        if not self.faults.empty:
            self.faults.install(self.fault_context)
        for rp in plans:
            true_xy = apply_hold_errors(self.cfg, self.fleet, conductor, rp.round)
            res = conductor.run_round(rp)
            if true_xy is not None:
                res.start_xy = true_xy  # where every vehicle was while the sensor measured
                settle_round(self.cfg, self.fleet, conductor, res, rp)
            self.results.append(res)
            lvp = res.max_live_vs_planned_m
            self.say(
                f"round {rp.round + 1:2d}/{len(plans)} "
                f"emitters {','.join(map(str, rp.emitters)):9s}"
                f" max error {res.max_error_m:.2e} m  live-planned "
                f"{'-' if lvp is None else f'{lvp:.1e}'} m  {res.wall_s:.2f} s"
                + (f"  LATE {res.late}" if res.late else "")
            )
        self.timings["rounds_s"] = time.monotonic() - t
        return self.results

    # ---- report ----------------------------------------------------------------------------

    def report(self) -> dict[str, Any]:
        """Build and write the report (after :meth:`close`); returns it."""
        assert self.plan is not None
        self.close()
        t = time.monotonic()
        sensor, conductor = self.sensor, self.conductor
        rep = build_report(
            self.cfg,
            self.plan,
            self.results,
            self._final["live_xy"],
            self.timings,
            sensor_counters=dict(sensor.counters) if sensor else {},
            probes_per_uav=dict(sensor.probes_per_uav) if sensor else {},
            conductor_counters=dict(conductor.counters) if conductor else {},
            vehicle_counters=self._final["vehicles"],
            link_counters=self._final["links"],
            tlog_setpoints=tlog_setpoints(self.out / "mission.tlog"),
            latest_status=dict(conductor.latest.items()) if conductor else {},
            altitude_exempt=self.faults.altitude_exempt(),
        )
        if not self.faults.empty:
            rep["faults"] = self.faults.report(FAULTS)
        rep["summary"]["companions_absent"] = sorted({k for r in self.results for k in r.absent})
        rep["summary"]["resends"] = sum(r.resends for r in self.results)
        if "sitl" in self._final:
            from simhost.sitl.report import add_sitl_report

            add_sitl_report(rep, self._final["sitl"], self.cfg)
            if hasattr(self.fleet, "add_to_report"):  # PX4 SITL: its summary and tolerance
                self.fleet.add_to_report(rep)
        if self.silent is not None:
            self.silent.add_to_report(rep)
        self.timings["report_s"] = time.monotonic() - t
        self.timings["total_s"] = time.monotonic() - self.t_start
        rep["timings"] = self.timings
        write_outputs(rep, self.out, self.cfg.json_path)
        return rep


def run_mission(
    cfg: MissionConfig, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run one live mission; returns the report dict (also written to ``cfg.out_dir``)."""
    return Mission(cfg, progress).run()


COMPANIONS_FILE = "companions.json"


def write_companion_args(path: Path, command: Callable[[int], list[str]], n_drones: int) -> None:
    """``companions.json`` of a ``--no-spawn`` mission: what each companion computer must run.

    ``{"companions": {"K": {"args": [...], "mavlink": URL, "zenoh_connect": ENDPOINT}}}``:
    ``emcon-companion`` + ``args`` + ``--mavlink URL --zenoh-connect ENDPOINT``, where ``args``
    carry the drone number, run, formation spec, search parameters and signing key file, and
    the two endpoints are the simhost's own view (its ``--vehicle-host`` and router endpoint):
    a companion on another host replaces them by how it reaches the simhost (docs/deploy.md).
    Written atomically (a companion launcher may poll for it)."""
    import json

    out: dict[str, Any] = {}
    for k in range(n_drones):
        cmd = command(k)[3:]  # drop "python -m companion.cli"
        ep: dict[str, str] = {}
        for flag, key in (("--mavlink", "mavlink"), ("--zenoh-connect", "zenoh_connect")):
            i = cmd.index(flag)
            ep[key] = cmd[i + 1]
            del cmd[i : i + 2]
        out[str(k)] = {"args": cmd, **ep}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"companions": out}, indent=1) + "\n")
    tmp.replace(path)


def tlog_setpoints(path: Path) -> dict[int, int]:
    """SET_POSITION_TARGET_LOCAL_NED packets per source system in a tlog."""
    from protocol.mavlink import read_tlog

    counts: dict[int, int] = {}
    for rec in read_tlog(path):
        if rec.msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            s = int(rec.msg.get_srcSystem())
            counts[s] = counts.get(s, 0) + 1
    return counts


def write_outputs(rep: dict[str, Any], out: Path, json_path: str | None = None) -> None:
    report.write_json(rep, out / "report.json")
    report.write_markdown(rep, out / "report.md")
    plots.plot_trajectories(rep, out / "trajectories.png")
    plots.plot_fitness(rep, out / "fitness.png")
    if json_path:
        report.write_json(rep, Path(json_path))
