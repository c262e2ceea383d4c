"""``emcon-simhost mission``: run a live SITL mission with a companion process per drone.

Examples::

    emcon-simhost mission                                  # Table 9, predict, GA-IADNS, defaults
    emcon-simhost mission --explore probe --out out/probe
    emcon-simhost mission --no-spawn --zenoh-listen tcp/0.0.0.0:7447   # companions elsewhere
    emcon-simhost mission --timing slotted --slot-s 1.0    # silent: no announcements, no replies
    emcon-simhost mission --formation circle:50:200 --start random:0.1:2   # 50 drones
    emcon-simhost mission --formation docs/formations/triangle15.json     # any formation

A bad ``--formation`` or ``--start`` (or fault option) exits 2 with the entry named, before any
router, vehicle or companion starts.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

from companion.explore import DEFAULT_MISSION_EXPLORE, explore_mode_names
from companion.peje.params import InvalidSearchParams, SearchParams
from protocol.formation_cli import add_formation_arguments, formation_from_args
from protocol.geometry import Formation
from protocol.ids import DEFAULT_BASE_PORT
from simhost import faults
from simhost.faults import FaultSet
from simhost.mission import (
    CompanionsConfig,
    ConductorConfig,
    FaultsConfig,
    FleetConfig,
    MissionConfig,
    MissionError,
    NetworkConfig,
    PlanConfig,
    SensorConfig,
    TimingConfig,
    load_schedule,
    run_mission,
)
from simhost.mission.resources import default_companion_timeout_s
from simhost.planner.noise_cli import heading_drift_deg_per_snapshot
from simhost.planner.starts import default_start_spec, start_positions
from simhost.px4sitl import config as px4_config
from simhost.report import report_passed
from simhost.sensor import SNAPSHOT_INTERVAL_S
from simhost.sitl import config as sitl_config
from simhost.vehicle.registry import DEFAULT_PERSONALITY, PERSONALITIES

_S = SearchParams()
_SEARCH_OPTIONS = (("grid_w", "w"), ("grid_h", "h"), ("step0_m", "step0_m"), ("n_inter", "n_inter"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_formation_arguments(p)
    p.add_argument(
        "--start",
        default=None,
        help="start positions: table9 (circle:10:100 only; its default) | "
        "random:<fraction of |FY01-FY00|>:<seed> (default random:0.1:0 on other formations) | "
        "FILE | inline JSON",
    )
    p.add_argument("--explore", choices=explore_mode_names(), default=DEFAULT_MISSION_EXPLORE)
    p.add_argument("--algorithm", choices=("ga-iadns", "ga", "round-robin"), default="ga-iadns")
    p.add_argument("--schedule", metavar="FILE", help="load the schedule instead of planning")
    p.add_argument("--rounds", type=int, help="rounds (N_adj) of the schedule [30]")
    p.add_argument("--dynamics", choices=("instant", "kinematic"), default="instant")
    p.add_argument(
        "--autopilot",
        choices=sorted(PERSONALITIES),
        default=DEFAULT_PERSONALITY,
        help="the simulated vehicles' autopilot (modes, preparation, OFFBOARD rules) "
        f"[{DEFAULT_PERSONALITY}]",
    )
    p.add_argument("--noise-deg", type=float, default=0.0, help="bearing noise std, degrees [0]")
    p.add_argument(
        "--miss-probability", type=float, default=0.0, help="chance a signal is missed [0]"
    )
    n = p.add_argument_group("noisy missions (with --noise-deg > 0; docs/noise.md)")
    n.add_argument("--snapshots", type=int, default=1, help="K snapshots per round [1]")
    n.add_argument(
        "--heading-drift-deg", type=float, default=None, help="heading random walk per snapshot"
    )
    n.add_argument(
        "--heading-drift-deg-s",
        type=float,
        default=None,
        help=f"heading drift rate, deg/s (snapshots {SNAPSHOT_INTERVAL_S:g} s apart)",
    )
    n.add_argument(
        "--hover-error-m",
        type=float,
        default=0.0,
        help="each vehicle holds its target with this position error std per axis [0]",
    )
    n.add_argument(
        "--odometry-drift-m-per-round",
        type=float,
        default=0.0,
        help="random walk of each vehicle's reported local position per round and axis [0]",
    )
    p.add_argument(
        "--hide-emitter-ids",
        action="store_true",
        help="withhold every emitter number but FY00's and FY01's",
    )
    p.add_argument("--signing", action="store_true", help="MAVLink 2 signing (key in --out)")
    p.add_argument(
        "--secure-zenoh",
        action="store_true",
        help="Zenoh user/password login and a per-companion access-control list on the embedded "
        "router (credentials and configs in --out/zenoh/, docs/security.md)",
    )
    p.add_argument("--no-spawn", action="store_true", help="do not start companions; wait for them")
    p.add_argument("--base-port", type=int, default=DEFAULT_BASE_PORT, help="FY0k: base+10k")
    p.add_argument("--out", default="out/mission", help="output directory [out/mission]")
    p.add_argument("--json", dest="json_path", help="also write report.json here")
    p.add_argument("--seed", type=int, default=1, help="planner and sensor seed [1]")
    p.add_argument("--run", default="mission", help="run name (Zenoh key chunk) [mission]")
    p.add_argument(
        "--zenoh-listen",
        default="tcp/127.0.0.1:7447",
        help="endpoint of the embedded router [tcp/127.0.0.1:7447]",
    )
    p.add_argument("--router", metavar="ENDPOINT", help="use an external router instead")
    p.add_argument("--altitude-m", type=float, default=10.0)
    p.add_argument(
        "--round-timeout-s",
        type=float,
        help="wait this long for a round's reports [10 s; 600 s for probe with kinematic "
        "dynamics, whose 250 probes a receiver-round are flights: 146-166 s measured]",
    )
    p.add_argument(
        "--companion-timeout-s",
        type=float,
        default=None,
        help="wait this long for the companions to come up [max(30, 0.6 N) s]",
    )
    p.add_argument(
        "--companion-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="extra argument for every companion (repeatable; use --companion-arg=--flag)",
    )
    p.add_argument("--gcs-udp", metavar="HOST:PORT", help="stream to a ground station (UDP)")
    p.add_argument(
        "--vehicle-host",
        default="127.0.0.1",
        help="address the vehicles' MAVLink TCP servers listen on (0.0.0.0: every interface)",
    )
    g = p.add_argument_group("probe search (ADNS, docs/peje.md; the companions get the same)")
    g.add_argument("--grid-w", type=int, help=f"w, grid divisions east (even) [{_S.w}]")
    g.add_argument("--grid-h", type=int, help=f"h, grid divisions north (even) [{_S.h}]")
    g.add_argument("--step0-m", type=float, help=f"ΔS0, initial grid spacing, m [{_S.step0_m}]")
    g.add_argument("--n-inter", type=int, help=f"N_inter, refinements per round [{_S.n_inter}]")
    p.add_argument("--generations", type=int, help="planner generations (GA)")
    p.add_argument("--population", type=int, help="planner population (GA)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    t = p.add_argument_group("silent missions (docs/simhost.md)")
    t.add_argument(
        "--timing",
        choices=("announced", "slotted"),
        default="announced",
        help="announced: the conductor announces every round and waits for its reports "
        "(default); slotted: the companions run the schedule on their own clocks, nothing is "
        "sent during the mission",
    )
    t.add_argument(
        "--slot-s",
        type=float,
        help="slotted: slot length D (default: the documented minimum for the plan)",
    )
    t.add_argument(
        "--guard-s",
        type=float,
        default=0.25,
        help="slotted: every move is settled this long before its slot ends [0.25]",
    )
    f = p.add_argument_group("fault injection (docs/reliability.md)")
    f.add_argument(
        "--resend-after-s",
        type=float,
        help="re-send a round's announcement and missing observations this often while reports "
        "are missing [1 predict, 5 probe]",
    )
    faults.add_arguments(f)  # one option per fault kind (simhost/faults/)
    sitl_config.add_arguments(p)  # --vehicles sitl and its options (docs/sitl.md)
    px4_config.add_arguments(p)  # --vehicles px4-sitl: --px4-dir, --px4-speed-factor


def config_from_args(args: argparse.Namespace) -> MissionConfig:
    """The mission's configuration from a parsed command line; a ValueError naming what was
    wrong for a bad formation (:class:`~protocol.geometry.InvalidFormation`, naming the entry),
    start (:class:`~simhost.planner.starts.InvalidStart`) or fault option
    (:class:`FaultSpecError`). Nothing is opened or started here."""
    formation = formation_from_args(args)
    start = args.start if args.start is not None else default_start_spec(formation)
    start_positions(start, formation)  # a bad start file fails here, before anything starts
    cfg = _config(args, formation, start)
    cfg.noise_spec()  # the noise options: InvalidNoiseSpec (a ValueError) names the wrong one
    # Fault specs against the formation's size and the schedule's length, before anything starts
    # (the mission checks them again against its plan).
    FaultSet(cfg.faults.faults).check(formation.n_drones, _planned_rounds(cfg.plan), cfg)
    return cfg


def _planned_rounds(plan: PlanConfig) -> int:
    if plan.schedule_file:
        return len(load_schedule(plan.schedule_file))
    return plan.rounds if plan.rounds is not None else SearchParams().n_adj


def _config(args: argparse.Namespace, formation: Formation, start: str) -> MissionConfig:
    sitl = sitl_config.from_args(args)  # a missing or non-executable binary: exit 2, named
    if sitl is not None and args.autopilot != "ardupilot":
        raise ValueError("--vehicles sitl flies ArduCopter: --autopilot must be ardupilot")
    sitl = sitl or px4_config.from_args(args)  # a missing PX4 folder: exit 2, named
    search = _search(args)  # a bad value: a ValueError naming the option
    return MissionConfig(
        network=NetworkConfig(
            run=args.run,
            zenoh_listen=args.zenoh_listen,
            router=args.router,
            secure_zenoh=args.secure_zenoh,
            signing=args.signing,
            vehicle_host=args.vehicle_host,
            base_port=args.base_port,
            gcs_udp=args.gcs_udp,
        ),
        sensor=SensorConfig(
            noise_deg=args.noise_deg,
            miss_probability=args.miss_probability,
            hide_emitter_ids=args.hide_emitter_ids,
            seed=args.seed,
            snapshots=args.snapshots,
            heading_drift_deg=heading_drift_deg_per_snapshot(args),
        ),
        companions=CompanionsConfig(
            spawn=not args.no_spawn,
            extra_args=tuple(args.companion_arg),
            timeout_s=(
                args.companion_timeout_s
                if args.companion_timeout_s is not None
                else default_companion_timeout_s(formation.n_drones)
            ),
        ),
        fleet=FleetConfig(
            dynamics=args.dynamics,
            altitude_m=args.altitude_m,
            autopilot=args.autopilot,
            hover_error_m=args.hover_error_m,
            odometry_drift_m_per_round=args.odometry_drift_m_per_round,
            sitl=sitl,
        ),
        conductor=ConductorConfig(
            round_timeout_s=_round_timeout_s(args, search), resend_after_s=args.resend_after_s
        ),
        timing=TimingConfig(mode=args.timing, slot_s=args.slot_s, guard_s=args.guard_s),
        faults=FaultsConfig(faults=faults.from_args(args), seed=args.seed),
        plan=PlanConfig(
            start=start,
            explore=args.explore,
            algorithm=args.algorithm,
            schedule_file=args.schedule,
            rounds=args.rounds,
            generations=args.generations,
            population=args.population,
            seed=args.seed,
            search=search,
        ),
        formation=formation,
        out_dir=args.out,
        json_path=args.json_path,
    )


def run(args: argparse.Namespace) -> int:
    try:
        cfg = config_from_args(args)  # formation, start, fault options: bad ones exit 2
    except ValueError as exc:
        print(f"emcon-simhost mission: {exc}", file=sys.stderr)
        return 2
    t0 = time.monotonic()

    def progress(line: str) -> None:
        if not args.quiet:
            print(f"[{time.monotonic() - t0:6.2f} s] {line}", flush=True)

    if cfg.fleet.sitl is not None:  # SIGTERM tears down too: every ArduCopter ended by its pid
        from simhost.sitl.process import terminate_as_interrupt

        terminate_as_interrupt()
    try:
        px4_config.isolate(args)  # --px4-netns: a private network namespace (docs/sitl.md)
    except OSError as exc:
        print(f"emcon-simhost mission: --px4-netns: {exc}", file=sys.stderr)
        return 2
    try:
        rep = run_mission(cfg, progress)
    except (MissionError, ValueError, OSError, RuntimeError) as exc:
        print(f"emcon-simhost mission: {exc}", file=sys.stderr)
        return 1
    s = rep["summary"]
    print(
        json.dumps(
            {
                "out": cfg.out_dir,
                "rounds": s["rounds_completed"],
                "final_max_error_m": s["final_max_error_m"],
                "max_live_vs_planned_m": s["max_live_vs_planned_m"],
                "late_reports": s["late_reports"],
                **(
                    {
                        "missed_reports": s["missed_reports"],
                        "half_moves": s["half_moves"],
                        "radio_during_silence": s["radio_during_silence"],
                    }
                    if "missed_reports" in s
                    else {}
                ),
                "max_altitude_error_m": s.get("max_altitude_error_m"),
                "altitude_ok": s.get("altitude_ok"),
                "wall_s": round(rep["timings"]["total_s"], 2),
            }
        ),
        flush=True,
    )
    if s.get("altitude_ok") is False:
        print(f"emcon-simhost mission: {s['altitude_problem']}", file=sys.stderr)
    return 0 if report_passed(rep) else 3


def _search(args: argparse.Namespace) -> tuple[tuple[str, float], ...]:
    """The ADNS search options given, over SITL's probe default: each probe on real ArduCopter
    is a hop and its settling, about 9.5 s (docs/sitl.md), not an instant."""
    given = {f: getattr(args, a) for a, f in _SEARCH_OPTIONS if getattr(args, a) is not None}
    if getattr(args, "vehicles", "sim") == "sitl" and args.explore == "probe":
        sitl = dataclasses.asdict(sitl_config.SITL_PROBE_SEARCH)
        given = {f: v for f, v in sitl.items() if v != getattr(_S, f) and f != "n_adj"} | given
    try:
        SearchParams(**given)
    except InvalidSearchParams as exc:
        flag = next(a for a, f in _SEARCH_OPTIONS if f == exc.field).replace("_", "-")
        raise ValueError(f"--{flag} {exc.value!r}: {exc.why}") from None
    return tuple(sorted(given.items()))


def _round_timeout_s(args: argparse.Namespace, search: tuple[tuple[str, float], ...]) -> float:
    if args.round_timeout_s is not None:
        return float(args.round_timeout_s)
    if getattr(args, "vehicles", "sim") == "sitl":  # flights and settling on real ArduCopter
        base_s = sitl_config.SITL_ROUND_TIMEOUT_S
        if args.explore == "probe":  # each probe a hop and its settling
            s = SearchParams(**dict(search))
            base_s += s.n_inter * (s.w + 1) * (s.h + 1) * sitl_config.SITL_PROBE_S
        return base_s / max(1.0, args.sitl_speedup) + 10.0
    if getattr(args, "vehicles", "sim") == px4_config.KIND:
        return px4_config.PX4_ROUND_TIMEOUT_S / max(1.0, args.px4_speed_factor or 1.0) + 10.0
    return 600.0 if (args.explore == "probe" and args.dynamics == "kinematic") else 10.0
