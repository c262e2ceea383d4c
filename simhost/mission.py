"""A live SITL mission: router, fleet, sensor, conductor and companion child processes.

:func:`run_mission` assembles everything from a :class:`MissionConfig`, runs the schedule round by
round, ends every child process and session it started, and writes the outputs to ``out_dir``:
``report.json``, ``report.md``, ``trajectories.png``, ``fitness.png``, ``mission.tlog``,
``events.jsonl`` and ``companion-K.log`` (each companion's stderr).
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companion.explore import get_explore_mode
from protocol.geometry import PAPER_FORMATION, Formation
from protocol.ids import DEFAULT_BASE_PORT, sysid_of, vehicle_url
from simhost import plots, report
from simhost.conductor import Conductor, RoundResult, round_plans, score_identification
from simhost.events import EventLog
from simhost.sensor import SensorModel

DEFAULT_ZENOH_PORT = 7447


class MissionError(RuntimeError):
    """The mission could not run (bad configuration, companions never came up, ...)."""


@dataclass(frozen=True)
class MissionConfig:
    """Everything ``emcon-simhost mission`` takes; see :mod:`simhost.mission_cli`."""

    start: str = "table9"
    explore: str = "predict"
    algorithm: str = "ga-iadns"
    schedule_file: str | None = None
    rounds: int | None = None
    dynamics: str = "instant"
    noise_deg: float = 0.0
    miss_probability: float = 0.0
    hide_emitter_ids: bool = False
    signing: bool = False
    secure_zenoh: bool = False
    spawn: bool = True
    base_port: int = DEFAULT_BASE_PORT
    out_dir: str = "out/mission"
    json_path: str | None = None
    seed: int = 1
    run: str = "mission"
    zenoh_listen: str = f"tcp/127.0.0.1:{DEFAULT_ZENOH_PORT}"
    router: str | None = None
    altitude_m: float = 10.0
    round_timeout_s: float = 10.0
    companion_timeout_s: float = 30.0
    companion_args: tuple[str, ...] = ()
    gcs_udp: str | None = None
    vehicle_host: str = "127.0.0.1"
    plan_generations: int | None = None
    plan_population: int | None = None
    formation: Formation = field(default=PAPER_FORMATION)
    # fault injection (simhost/faults.py, docs/reliability.md)
    resend_after_s: float | None = None  # None: 1 s in predict mode, 5 s in probe mode
    kill_companion: tuple[str, ...] = ()
    cut_mavlink: tuple[str, ...] = ()
    attack_mavlink: tuple[str, ...] = ()
    restart_router: str | None = None
    fault_observations: str | None = None
    fuzz_zenoh: int = 0

    def fault_plan(self) -> Any:
        from simhost.faults import plan_from_options

        return plan_from_options(
            kill_companion=self.kill_companion,
            cut_mavlink=self.cut_mavlink,
            attack_mavlink=self.attack_mavlink,
            restart_router=self.restart_router,
            fault_observations=self.fault_observations,
            fuzz_zenoh=self.fuzz_zenoh,
            seed=self.seed,
        )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["formation"] = {"radius_m": self.formation.radius_m, "n_circle": self.formation.n_circle}
        d["companion_args"] = list(self.companion_args)
        for name in ("kill_companion", "cut_mavlink", "attack_mavlink"):
            d[name] = list(d[name])
        return d


# ---- planning ----------------------------------------------------------------------------------


@dataclass
class MissionPlan:
    start_xy: np.ndarray
    schedule: list[tuple[int, ...]]
    predicted_xy: np.ndarray  # (R+1, N, 2), index 0 = start
    info: dict[str, Any]


def load_schedule(path: str | Path) -> list[tuple[int, ...]]:
    """A schedule file: JSON, either a list of emitter lists or ``{"schedule": [...]}``."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise MissionError(f"cannot read schedule file {p}: {exc}") from exc
    rows = data.get("schedule") if isinstance(data, dict) else data
    if not isinstance(rows, list) or not all(isinstance(r, list) for r in rows):
        raise MissionError(f"schedule file {p}: expected a list of emitter lists")
    return [tuple(sorted({0, 1, *(int(e) for e in r)})) for r in rows]


def make_plan(cfg: MissionConfig) -> MissionPlan:
    """Start positions, the schedule (planned or loaded) and the float32-transport prediction."""
    from companion.peje.params import SearchParams
    from simhost.planner import GAConfig, plan, simulate_mission, start_positions
    from simhost.planner.plan import DEFAULT_GA_STEP_M, search_params_for

    start = start_positions(cfg.start, cfg.formation)
    params = SearchParams() if cfg.rounds is None else SearchParams(n_adj=cfg.rounds)
    info: dict[str, Any] = {"algorithm": cfg.algorithm}
    if cfg.schedule_file:
        schedule = load_schedule(cfg.schedule_file)
        info["algorithm"] = "file"
        info["schedule_file"] = str(cfg.schedule_file)
        predicted = simulate_mission(
            start, tuple(schedule), cfg.explore, params, cfg.formation, float32_transport=True
        )
        search = params
    else:
        ga_kw: dict[str, int] = {}
        if cfg.plan_generations is not None:
            ga_kw["generations"] = cfg.plan_generations
        if cfg.plan_population is not None:
            ga_kw["population"] = cfg.plan_population
        result = plan(
            start,
            algorithm=cfg.algorithm,
            explore=cfg.explore,
            seed=cfg.seed,
            params=params,
            ga=GAConfig(**ga_kw),
            formation=cfg.formation,
            float32_transport=True,
        )
        schedule = [tuple(int(e) for e in row) for row in result.schedule]
        predicted = result.positions_xy
        search = search_params_for(cfg.algorithm, params, DEFAULT_GA_STEP_M)
        info["fitness_history"] = list(result.best_fitness)
        info["planner_elapsed_s"] = result.elapsed_s
        info["planned_max_error_m"] = result.max_error_m
    info["search_params"] = dataclasses.asdict(search)
    return MissionPlan(start, list(schedule), np.asarray(predicted), info)


# ---- child processes ---------------------------------------------------------------------------


def companion_command(
    k: int,
    *,
    run: str,
    mavlink_url: str,
    zenoh_connect: str,
    signing_key_file: str | None,
    search: dict[str, Any] | None = None,
    formation: Formation = PAPER_FORMATION,
    extra: Sequence[str] = (),
) -> list[str]:
    """The ``emcon-companion`` command line of drone ``k`` (run as ``python -m companion.cli``).

    ``search`` (a :class:`companion.peje.SearchParams` as a dict) makes the companion search the
    way the planner simulated it.
    """
    cmd = [
        sys.executable,
        "-m",
        "companion.cli",
        "--uav",
        str(k),
        "--run",
        run,
        "--mavlink",
        mavlink_url,
        "--zenoh-connect",
        zenoh_connect,
        "--formation-radius-m",
        repr(float(formation.radius_m)),
        "--n-circle",
        str(formation.n_circle),
    ]
    if search:
        for flag, name in (
            ("--grid-w", "w"),
            ("--grid-h", "h"),
            ("--step0-m", "step0_m"),
            ("--n-inter", "n_inter"),
            ("--eta-inter", "eta_inter"),
            ("--eta-outer", "eta_outer"),
        ):
            cmd += [flag, repr(search[name])]
    if signing_key_file:
        cmd += ["--signing-key", signing_key_file]
    return cmd + list(extra)


def _stop_children(children: list[subprocess.Popen[bytes]], timeout_s: float = 5.0) -> None:
    for p in children:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + timeout_s
    for p in children:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5.0)


# ---- the mission -------------------------------------------------------------------------------


def _zenoh_session(
    cfg: MissionConfig, router: Any = None, secure_router_config: Path | None = None
) -> tuple[Any, str]:
    """Open the simhost's session: the embedded router, or a client of ``cfg.router`` (or of
    ``router``, an ``emcon-simhost router`` child process the mission runs itself).
    ``secure_router_config`` (``--secure-zenoh``) is the embedded router's config file with
    user/password authentication and the per-companion access control."""
    from protocol import zenoh_session

    if router is not None:
        router.start()
        return zenoh_session.open_client(router.endpoint), router.endpoint
    if cfg.router:
        return zenoh_session.open_client(cfg.router), cfg.router
    try:
        if secure_router_config is not None:
            conf = zenoh_session.config_from_file(secure_router_config)
            return zenoh_session.open_session(conf), cfg.zenoh_listen
        return zenoh_session.open_router(cfg.zenoh_listen), cfg.zenoh_listen
    except Exception as exc:  # zenoh.ZError does not subclass OSError
        if "Address already in use" in str(exc):
            raise MissionError(
                f"cannot listen on {cfg.zenoh_listen}: the address is in use (another mission or "
                "router?); choose another with --zenoh-listen, or join it with --router"
            ) from None
        raise MissionError(f"cannot open the Zenoh router on {cfg.zenoh_listen}: {exc}") from None


def _tlog_setpoints(path: Path) -> dict[int, int]:
    from protocol.mavlink import read_tlog

    counts: dict[int, int] = {}
    for rec in read_tlog(path):
        if rec.msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            s = int(rec.msg.get_srcSystem())
            counts[s] = counts.get(s, 0) + 1
    return counts


def run_mission(
    cfg: MissionConfig, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run one live mission; returns the report dict (also written to ``cfg.out_dir``)."""
    say = progress or (lambda line: None)
    t_start = time.monotonic()
    return _run_mission(cfg, say, t_start)


def _run_mission(cfg: MissionConfig, say: Callable[[str], None], t_start: float) -> dict[str, Any]:
    from protocol.mavlink import TlogWriter, load_signing_key
    from simhost.sensor_service import SensorService
    from simhost.vehicle import Fleet

    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    events = EventLog(out / "events.jsonl")
    events.log("mission_start", config=cfg.to_dict())

    t = time.monotonic()
    plan = make_plan(cfg)
    timings["plan_s"] = time.monotonic() - t
    n = cfg.formation.n_drones
    say(
        f"planned {len(plan.schedule)} rounds ({plan.info['algorithm']}, {cfg.explore}) in "
        f"{timings['plan_s']:.2f} s; predicted final max error "
        f"{report.max_distance_m(plan.predicted_xy[-1], cfg.formation.all_desired_xy()):.2e} m"
    )
    events.log("planned", schedule=plan.schedule, **{k: v for k, v in plan.info.items()})

    signing_key_file: str | None = None
    signing_key: bytes | None = None
    if cfg.signing:
        key_path = out / "signing.key"
        key_path.write_bytes(os.urandom(32))
        key_path.chmod(0o600)
        signing_key_file = str(key_path)
        signing_key = load_signing_key(key_path)

    from simhost.faults import CompanionControl, FaultRunner, RouterProcess

    fault_plan = cfg.fault_plan()
    fault_plan.check(n, len(plan.schedule), signing=cfg.signing)
    router_proc = (
        RouterProcess(cfg.zenoh_listen, out / "router.log")
        if fault_plan.router_restart is not None and not cfg.router
        else None
    )
    if fault_plan.router_restart is not None and router_proc is None:
        raise MissionError("--restart-router runs its own router: do not pass --router")
    secure = None
    if cfg.secure_zenoh:
        if cfg.router or router_proc is not None:
            raise MissionError(
                "--secure-zenoh configures the embedded router: do not pass --router or "
                "--restart-router (see docs/security.md for a standalone secured router)"
            )
        from protocol.zenoh_security import secure_mission_configs

        secure = secure_mission_configs(cfg.run, n, out / "zenoh", listen_endpoint=cfg.zenoh_listen)
        events.log("zenoh_secured", dictionary=str(secure.dictionary_file))
    faults: FaultRunner | None = None
    children: list[subprocess.Popen[bytes]] = []
    by_uav: dict[int, subprocess.Popen[bytes]] = {}
    logs: list[Any] = []
    session = None
    fleet = None
    sensor = None
    conductor = None
    tlog = TlogWriter(out / "mission.tlog")
    results: list[RoundResult] = []
    try:
        t = time.monotonic()
        session, zenoh_endpoint = _zenoh_session(
            cfg, router_proc, secure.router_config if secure else None
        )
        fleet = Fleet(
            plan.start_xy,
            base_port=cfg.base_port,
            dynamics=cfg.dynamics,
            signing_key=signing_key,
            tlog=tlog,
            gcs_udp=_parse_udp(cfg.gcs_udp),
            host=cfg.vehicle_host,
        )
        fleet.start()
        vehicles = {v.drone_id: v for v in fleet.vehicles}
        model = SensorModel(
            noise_std_rad=float(np.radians(cfg.noise_deg)),
            miss_probability=cfg.miss_probability,
            hide_emitter_ids=cfg.hide_emitter_ids,
            seed=cfg.seed,
        )
        sensor = SensorService(session, cfg.run, vehicles, model, on_event=events)
        sensor.start()
        conductor = Conductor(
            session,
            cfg.run,
            sensor,
            vehicles,
            cfg.formation,
            explore=cfg.explore,
            round_timeout_s=cfg.round_timeout_s,
            resend_after_s=(
                cfg.resend_after_s
                if cfg.resend_after_s is not None
                else get_explore_mode(cfg.explore).default_resend_after_s
            ),
            events=events,
        )
        conductor.start()

        def spawn(k: int) -> int:
            log_fh = open(out / f"companion-{k}.log", "ab")  # noqa: SIM115
            logs.append(log_fh)
            cmd = companion_command(
                k,
                run=cfg.run,
                mavlink_url=vehicle_url(cfg.vehicle_host, cfg.base_port, k),
                zenoh_connect=zenoh_endpoint,
                signing_key_file=signing_key_file,
                search=plan.info["search_params"],
                formation=cfg.formation,
                extra=(
                    *cfg.companion_args,
                    *(("--zenoh-config", str(secure.companion_configs[k])) if secure else ()),
                ),
            )
            proc = subprocess.Popen(
                cmd, stdout=log_fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
            )
            children.append(proc)
            by_uav[k] = proc
            events.log("companion_spawned", uav=k, pid=proc.pid, cmd=cmd)
            return proc.pid

        def kill(k: int) -> int | None:
            proc = by_uav.get(k)
            if proc is None or proc.poll() is not None:
                return None
            proc.kill()  # SIGKILL: no goodbye, no liveliness undeclare
            proc.wait(5.0)
            events.log("companion_killed", uav=k, pid=proc.pid)
            return proc.pid

        if cfg.spawn:
            for f in (out / f"companion-{k}.log" for k in range(n)):
                f.write_bytes(b"")
            for k in range(n):
                spawn(k)
        if not fault_plan.empty:
            faults = FaultRunner(
                fault_plan,
                run=cfg.run,
                n_drones=n,
                zenoh_endpoint=zenoh_endpoint,
                fleet=fleet,
                conductor=conductor,
                sensor=sensor,
                companions=CompanionControl(kill=kill, spawn=spawn) if cfg.spawn else None,
                router=router_proc,
                tlog=tlog,
                events=events,
                signing=cfg.signing,
                ready_timeout_s=cfg.companion_timeout_s,
            )
        timings["setup_s"] = time.monotonic() - t

        t = time.monotonic()
        urls = {k: vehicle_url(cfg.vehicle_host, cfg.base_port, k) for k in range(n)}
        conductor.prepare_vehicles(urls, altitude_m=cfg.altitude_m, signing_key=signing_key)
        timings["prepare_vehicles_s"] = time.monotonic() - t
        say(f"vehicles armed, GUIDED, at {cfg.altitude_m:g} m")

        t = time.monotonic()
        if not cfg.spawn:
            say(f"waiting for {n} companions on {zenoh_endpoint} (run {cfg.run!r}) ...")
        missing = conductor.wait_companions(range(n), cfg.companion_timeout_s)
        if missing:
            dead = [p.args for p in children if p.poll() is not None]
            raise MissionError(
                f"companions {missing} not alive after {cfg.companion_timeout_s} s "
                f"(exited children: {len(dead)}; see {out}/companion-K.log)"
            )
        not_ready = conductor.wait_companions_ready(range(n), cfg.companion_timeout_s)
        if not_ready:
            raise MissionError(f"companions not ready (uav: last state): {not_ready}")
        unmatched = sensor.wait_subscribers(
            cfg.formation.non_reference_ids, cfg.companion_timeout_s
        )
        if unmatched or not conductor.wait_round_publisher(cfg.companion_timeout_s):
            raise MissionError(f"no bearings subscriber for {unmatched} / round subscriber")
        timings["wait_companions_s"] = time.monotonic() - t
        say(f"{n} companions alive")

        t = time.monotonic()
        plans = round_plans(plan.schedule, n, list(plan.predicted_xy[1:]))
        if faults is not None:
            faults.install()
        for rp in plans:
            if faults is not None:
                faults.before_round(rp.round)
            res = conductor.run_round(rp)
            results.append(res)
            lvp = res.max_live_vs_planned_m
            say(
                f"round {rp.round + 1:2d}/{len(plans)} "
                f"emitters {','.join(map(str, rp.emitters)):9s}"
                f" max error {res.max_error_m:.2e} m  live-planned "
                f"{'-' if lvp is None else f'{lvp:.1e}'} m  {res.wall_s:.2f} s"
                + (f"  LATE {res.late}" if res.late else "")
            )
        timings["rounds_s"] = time.monotonic() - t
    finally:
        if conductor is not None:
            link_counters = conductor.link_counters()
        if faults is not None:
            faults.close()
        _stop_children(children)
        for fh in logs:
            fh.close()
        if conductor is not None:
            conductor.close()
        if sensor is not None:
            sensor.close()
        if fleet is not None:
            fleet.close()  # first, so no packet is counted after the counters are read
        vehicle_counters = (
            {v.drone_id: dict(v.counters) for v in fleet.vehicles} if fleet is not None else {}
        )
        final_live = (
            np.stack([v.position_xy for v in fleet.vehicles]) if fleet is not None else None
        )
        if session is not None:
            session.close()
        if router_proc is not None:
            router_proc.stop()
        tlog.close()
        events.log("mission_end", rounds=len(results))

    t = time.monotonic()
    rep = build_report(
        cfg,
        plan,
        results,
        final_live,
        timings,
        sensor_counters=dict(sensor.counters) if sensor else {},
        probes_per_uav=dict(sensor.probes_per_uav) if sensor else {},
        conductor_counters=dict(conductor.counters) if conductor else {},
        vehicle_counters=vehicle_counters,
        link_counters=link_counters if conductor is not None else {},
        tlog_setpoints=_tlog_setpoints(out / "mission.tlog"),
        latest_status={k: st for k, st in (conductor.latest.items() if conductor else [])},
    )
    if faults is not None:
        rep["faults"] = faults.report()
    rep["summary"]["companions_absent"] = sorted({k for r in results for k in r.absent})
    rep["summary"]["resends"] = sum(r.resends for r in results)
    timings["report_s"] = time.monotonic() - t
    timings["total_s"] = time.monotonic() - t_start
    rep["timings"] = timings
    write_outputs(rep, out, cfg.json_path)
    events.close()
    return rep


def _parse_udp(text: str | None) -> tuple[str, int] | None:
    if not text:
        return None
    host, _, port = text.rpartition(":")
    return host or "127.0.0.1", int(port)


def build_report(
    cfg: MissionConfig,
    plan: MissionPlan,
    results: list[RoundResult],
    final_live: np.ndarray | None,
    timings: dict[str, float],
    *,
    sensor_counters: dict[str, int],
    probes_per_uav: dict[int, int],
    conductor_counters: dict[str, int],
    vehicle_counters: dict[int, dict[str, int]],
    link_counters: dict[int, dict[str, int]],
    tlog_setpoints: dict[int, int],
    latest_status: dict[int, Any],
) -> dict[str, Any]:
    desired = cfg.formation.all_desired_xy()
    n_rounds_done = len(results)
    planned_final = plan.predicted_xy[n_rounds_done] if n_rounds_done else plan.start_xy
    live_final = final_live if final_live is not None else plan.start_xy
    model = SensorModel(seed=cfg.seed)
    idents: dict[str, dict[str, int]] = {}
    hidden_all = list(cfg.formation.non_reference_ids)
    rounds_out = []
    for res in results:
        tracks = model.tracks(res.round, res.emitters)
        hidden = [e for e in res.emitters if e in hidden_all] if cfg.hide_emitter_ids else []
        for k, st in res.reports.items():
            d = idents.setdefault(str(k), {"count": 0, "right": 0, "held_ambiguous_rounds": 0})
            if st.state == "held_ambiguous":
                d["held_ambiguous_rounds"] += 1
            if hidden:
                made, right = score_identification(st.identification, tracks, hidden)
                d["count"] += made
                d["right"] += right
        pred = plan.predicted_xy[res.round + 1]
        rounds_out.append(
            {
                "round": res.round,
                "emitters": list(res.emitters),
                "receivers": list(res.receivers),
                "states": {str(k): st.state for k, st in res.reports.items()},
                "probes": {str(k): st.probes for k, st in res.reports.items()},
                "late": res.late,
                "absent": res.absent,
                "resends": res.resends,
                "live_xy": res.live_xy.tolist(),
                "planned_xy": pred.tolist(),
                "max_live_vs_planned_m": res.max_live_vs_planned_m,
                "max_error_m": res.max_error_m,
                "planned_max_error_m": report.max_distance_m(pred, desired),
                "wall_s": res.wall_s,
            }
        )
    setpoints = {
        str(sysid_of(k)): int(c.get("setpoints_received", 0)) for k, c in vehicle_counters.items()
    }
    rep: dict[str, Any] = {
        "schema": report.REPORT_SCHEMA,
        "run": cfg.run,
        "config": {
            k: v
            for k, v in cfg.to_dict().items()
            if k not in ("formation", "companion_args") and v is not None
        },
        "formation": {"radius_m": cfg.formation.radius_m, "n_circle": cfg.formation.n_circle},
        "plan": {**plan.info, "schedule": [list(r) for r in plan.schedule]},
        "desired_xy": desired.tolist(),
        "initial_xy": plan.start_xy.tolist(),
        "planned_final_xy": np.asarray(planned_final).tolist(),
        "planned_mission_final_xy": plan.predicted_xy[-1].tolist(),
        "live_final_xy": np.asarray(live_final).tolist(),
        "rounds": rounds_out,
        "timings": timings,
        "counters": {
            "setpoints_per_sysid": setpoints,
            "tlog_setpoints_per_sysid": {str(k): v for k, v in sorted(tlog_setpoints.items())},
            "vehicles": {str(k): v for k, v in vehicle_counters.items()},
            "gcs_links": {str(k): v for k, v in link_counters.items()},
            "sensor": sensor_counters,
            "probe_replies_per_uav": {str(k): v for k, v in sorted(probes_per_uav.items())},
            "conductor": conductor_counters,
            "companions": {str(k): dict(st.counters) for k, st in sorted(latest_status.items())},
        },
        "identifications": idents if cfg.hide_emitter_ids else {},
        "complete": n_rounds_done == len(plan.schedule),
    }
    rep["summary"] = report.summarise(rep)
    return rep


def write_outputs(rep: dict[str, Any], out: Path, json_path: str | None = None) -> None:
    report.write_json(rep, out / "report.json")
    report.write_markdown(rep, out / "report.md")
    plots.plot_trajectories(rep, out / "trajectories.png")
    plots.plot_fitness(rep, out / "fitness.png")
    if json_path:
        report.write_json(rep, Path(json_path))
