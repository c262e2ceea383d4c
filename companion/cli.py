"""``emcon-companion``: the per-UAV companion daemon (see :mod:`companion.daemon`).

Example (drone FY03 of run ``demo``, vehicle on TCP 5790, simhost router on 7447)::

    emcon-companion --uav 3 --mavlink tcp:127.0.0.1:5790 \
        --zenoh-connect tcp/127.0.0.1:7447 --run demo --explore predict

A silent mission (no announcements; the schedule is run on the companion's own clock, nothing
leaves the drone; docs/protocol.md "Timings")::

    emcon-companion --uav 3 --mavlink tcp:127.0.0.1:5790 --zenoh-connect tcp/127.0.0.1:7447 \
        --run demo --timing slotted --mission plan.json --slot-s 1.0 --t0-unix-s 1731000000

(without ``--mission`` it waits for the one pre-mission brief on ``emcon/<run>/mission``).

``--formation SPEC`` (``circle:N:R``, a JSON file or inline JSON; ``--formation-radius-m`` and
``--n-circle`` are circle aliases) must be the mission's: ``emcon-simhost mission`` passes
``protocol.formation_spec.formation_spec(f)``.

Stops on SIGINT/SIGTERM within 2 s (sessions closed). Logs one JSON object per line on stderr.
Exit codes: 0 stopped by signal, 2 bad arguments, 1 start-up failure.
"""

from __future__ import annotations

import argparse
import gc
import math
import signal
import sys
import threading
from pathlib import Path

from companion.autopilot import AUTO, AUTOPILOTS, DEFAULT_AUTOPILOT, get_autopilot
from companion.autopilot.altitude import DEFAULT_MIN_ALTITUDE_M
from companion.clock import Clock, OffsetClock
from companion.daemon import TIMINGS, Companion, CompanionConfig
from companion.estimation.receiver import NoiseModel
from companion.explore import explore_mode_names
from companion.logs import LEVELS, JsonLogger
from companion.mission_file import load_mission
from companion.peje import SearchParams
from companion.slots import DEFAULT_SETTLE_S, MoveModel
from protocol.formation_cli import add_formation_arguments, formation_from_args
from protocol.geometry import Formation
from protocol.mavlink import load_signing_key
from protocol.messages import MissionBrief


def _noise_model(a: argparse.Namespace) -> NoiseModel | None:
    """The fused estimator's assumptions (None without ``--noise-deg``); ValueError names the
    option that is wrong."""
    if not math.isfinite(a.noise_deg) or a.noise_deg < 0:
        raise ValueError(f"--noise-deg must be finite and >= 0, got {a.noise_deg}")
    if a.noise_deg == 0:
        extra = [
            name
            for name, on in (
                ("--snapshots", a.snapshots != 1),
                ("--hover-error-m", a.hover_error_m != 0),
                ("--odometry-drift-m-per-round", a.odometry_drift_m_per_round != 0),
                ("--noise-miss-probability", a.noise_miss_probability != 0),
            )
            if on
        ]
        if extra:
            raise ValueError(f"{', '.join(extra)} need --noise-deg > 0")
        return None
    return NoiseModel(
        noise_std_rad=math.radians(a.noise_deg),
        snapshots=a.snapshots,
        hover_std_m=a.hover_error_m,
        odometry_drift_m=a.odometry_drift_m_per_round,
        miss_probability=a.noise_miss_probability,
    )


def build_parser() -> argparse.ArgumentParser:
    d = SearchParams()
    p = argparse.ArgumentParser(prog="emcon-companion", description=__doc__.split("\n")[0])
    p.add_argument("--uav", type=int, required=True, help="this drone's number K (sysid K+1)")
    p.add_argument("--mavlink", required=True, help="flight controller URL: tcp:H:P or udp:H:P")
    p.add_argument(
        "--autopilot",
        choices=(AUTO, *sorted(AUTOPILOTS)),
        default=DEFAULT_AUTOPILOT,
        help="the flight controller's autopilot (modes, readiness rule, pre-streaming); "
        "auto: from the vehicle's HEARTBEAT.autopilot [auto]",
    )
    p.add_argument(
        "--zenoh-connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh router endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    p.add_argument("--run", required=True, help="run name (Zenoh key chunk)")
    p.add_argument(
        "--explore",
        choices=explore_mode_names(),
        default=None,
        help="explore mode this companion accepts (default: follow the announcement)",
    )
    p.add_argument(
        "--signing-key",
        type=Path,
        default=None,
        help="MAVLink 2 signing key file (32 raw bytes or a passphrase)",
    )
    p.add_argument("--zenoh-config", type=Path, default=None, help="JSON5 Zenoh config file")
    p.add_argument(
        "--max-offset-m",
        type=float,
        default=None,
        help="refuse targets farther than this from the start point (m) [max(40, 0.4 |FY01 - "
        "FY00|): the planner's gate]",
    )
    p.add_argument(
        "--hold-trim",
        action="store_true",
        help="move the streamed target until the autopilot's own position estimate rests on the "
        "intended point (real ArduCopter rests ~2 cm off; companion/hold_trim.py)",
    )
    add_formation_arguments(p, radius_flags=("--formation-radius-m",))
    p.add_argument(
        "--altitude-m",
        type=float,
        default=None,
        help="hold this altitude above the start (default: the round announcement's, else the "
        "altitude the vehicle settles at once airborne)",
    )
    p.add_argument(
        "--min-altitude-m",
        type=float,
        default=DEFAULT_MIN_ALTITUDE_M,
        help=f"never send a target below this height above the start [{DEFAULT_MIN_ALTITUDE_M:g}]",
    )
    p.add_argument("--grid-w", type=int, default=d.w)
    p.add_argument("--grid-h", type=int, default=d.h)
    p.add_argument("--step0-m", type=float, default=d.step0_m)
    p.add_argument("--n-inter", type=int, default=d.n_inter)
    p.add_argument("--eta-inter", type=float, default=d.eta_inter)
    p.add_argument("--eta-outer", type=float, default=d.eta_outer)
    p.add_argument("--probe-timeout-s", type=float, default=2.0)
    p.add_argument(
        "--stream-rate-hz",
        type=float,
        default=None,
        help="re-send the current target at this rate (default: the autopilot's, ArduPilot 4, "
        "PX4 10)",
    )
    p.add_argument(
        "--identify",
        choices=("consistency", "hierarchical"),
        default="consistency",
        help="identification method for withheld emitter numbers",
    )
    p.add_argument(
        "--deviation-m",
        type=float,
        default=20.0,
        help="assumed max distance from the desired place (identification)",
    )
    p.add_argument(
        "--bearing-noise-std-rad",
        type=float,
        default=0.0,
        help="assumed per-bearing noise std (identification)",
    )
    n = p.add_argument_group("noisy bearings (docs/noise.md): the fused estimator")
    n.add_argument(
        "--noise-deg",
        type=float,
        default=0.0,
        help="bearing noise std (deg); > 0: predict rounds fuse every snapshot (0: today's step)",
    )
    n.add_argument("--snapshots", type=int, default=1, help="K snapshots per round observation")
    n.add_argument("--hover-error-m", type=float, default=0.0, help="vehicles' hover std (m)")
    n.add_argument(
        "--odometry-drift-m-per-round",
        type=float,
        default=0.0,
        help="random walk of the local position per round and axis (m)",
    )
    n.add_argument(
        "--noise-miss-probability",
        type=float,
        default=0.0,
        help="chance a signal is missed (what the covariance model counts on)",
    )
    p.add_argument("--log-level", choices=sorted(LEVELS), default="info")
    t = p.add_argument_group("silent missions (--timing slotted)")
    t.add_argument(
        "--timing",
        choices=TIMINGS,
        default="announced",
        help="announced: follow the conductor's round announcements (default); slotted: run the "
        "mission's schedule on this companion's own clock, publishing nothing off the drone",
    )
    t.add_argument(
        "--mission",
        type=Path,
        default=None,
        help="the mission (a MissionBrief JSON, or emcon-simhost plan --json output); without "
        "it a slotted companion waits for the one pre-mission brief",
    )
    t.add_argument("--t0-unix-s", type=float, default=None, help="slot 0 starts (unix seconds)")
    t.add_argument("--slot-s", type=float, default=None, help="slot length D (seconds)")
    t.add_argument(
        "--guard-s", type=float, default=None, help="moves settled this long before a slot ends"
    )
    t.add_argument(
        "--clock-offset-s",
        type=float,
        default=0.0,
        help="read the wall clock this many seconds off (simulates a clock error; tests)",
    )
    t.add_argument(
        "--move-model",
        choices=("instant", "kinematic"),
        default="kinematic",
        help="how long the vehicle takes to move (instant: SITL instant dynamics)",
    )
    t.add_argument("--max-speed-mps", type=float, default=10.0, help="vehicle speed limit")
    t.add_argument("--max-accel-mps2", type=float, default=5.0, help="vehicle acceleration limit")
    t.add_argument(
        "--settle-s",
        type=float,
        default=DEFAULT_SETTLE_S,
        help="time to see a move settled in LOCAL_POSITION_NED",
    )
    return p


def _mission(
    a: argparse.Namespace, formation: Formation, search: SearchParams
) -> MissionBrief | None:
    """The mission of a slotted companion's ``--mission`` file (None: wait for the brief)."""
    timing_flags = (a.t0_unix_s, a.slot_s, a.guard_s)
    if a.timing != "slotted":
        if a.mission is not None or any(v is not None for v in timing_flags):
            raise ValueError("--mission, --t0-unix-s, --slot-s, --guard-s need --timing slotted")
        return None
    if a.mission is None:
        if any(v is not None for v in timing_flags):
            raise ValueError("--t0-unix-s, --slot-s and --guard-s complete a --mission file")
        return None
    return load_mission(
        a.mission,
        run=a.run,
        t0_unix_s=a.t0_unix_s,
        slot_s=a.slot_s,
        guard_s=a.guard_s,
        formation=formation,
        search=search,
    )


def config_from_args(a: argparse.Namespace) -> CompanionConfig:
    if not a.zenoh_connect and a.zenoh_config is None:
        raise ValueError("give --zenoh-connect ENDPOINT or --zenoh-config FILE")
    key = load_signing_key(a.signing_key) if a.signing_key is not None else None
    if not (math.isfinite(a.clock_offset_s) and abs(a.clock_offset_s) <= 3600):
        raise ValueError(f"--clock-offset-s must be within ±3600 s, got {a.clock_offset_s}")
    formation = formation_from_args(a)
    search = SearchParams(
        w=a.grid_w,
        h=a.grid_h,
        step0_m=a.step0_m,
        n_inter=a.n_inter,
        eta_inter=a.eta_inter,
        eta_outer=a.eta_outer,
    )
    return CompanionConfig(
        uav=a.uav,
        mavlink_url=a.mavlink,
        zenoh_connect=tuple(a.zenoh_connect),
        run=a.run,
        explore=a.explore,
        formation=formation,
        search=search,
        max_offset_m=a.max_offset_m,
        hold_trim=a.hold_trim,
        altitude_m=a.altitude_m,
        min_altitude_m=a.min_altitude_m,
        signing_key=key,
        zenoh_config=a.zenoh_config,
        probe_timeout_s=a.probe_timeout_s,
        stream_rate_hz=a.stream_rate_hz,
        identify_method=a.identify,
        deviation_m=a.deviation_m,
        bearing_noise_std_rad=a.bearing_noise_std_rad,
        noise=_noise_model(a),
        autopilot=None if a.autopilot == AUTO else get_autopilot(a.autopilot),
        timing=a.timing,
        mission=_mission(a, formation, search),
        move_model=MoveModel(
            kind=a.move_model,
            max_speed_mps=a.max_speed_mps,
            max_accel_mps2=a.max_accel_mps2,
            settle_s=a.settle_s,
        ),
    )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    log = JsonLogger(args.log_level, uav=args.uav, run=args.run)
    try:
        cfg = config_from_args(args)
    except (ValueError, OSError) as exc:
        log.error("bad_arguments", error=str(exc))
        print(f"emcon-companion: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        log.info("signal", signal=signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    clock: Clock | None = OffsetClock(args.clock_offset_s) if args.clock_offset_s else None
    companion = Companion(cfg, log, clock)
    try:
        companion.start()
        # Start-up objects (numpy, scipy, zenoh, pymavlink) never die: keep them out of the
        # cyclic GC so a full collection cannot stall a round for milliseconds.
        gc.collect()
        gc.freeze()
    except Exception as exc:
        log.error("start_failed", error=repr(exc))
        companion.close()
        return 1
    try:
        while not stop.wait(0.1):
            pass
    finally:
        companion.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
