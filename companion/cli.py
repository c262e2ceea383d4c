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

A flight controller on a serial port (``--mavlink serial:/dev/ttyAMA0:921600``; any device
path, e.g. ``/dev/serial/by-id/...``): a device that disappears is reopened with back-off,
counted and logged. ``--config FILE.toml`` takes every long option from a file (the command
line overrides it; :mod:`companion.config_file`, ``docs/companion.example.toml``).
``emcon-companion check [the same options]`` is the preflight (:mod:`companion.preflight`).

Stops on SIGINT/SIGTERM within 2 s (the setpoint stream stops, sessions closed). Logs one JSON
object per line on stderr (``--log-to stdout`` for journald). Exit codes: 0 stopped by signal,
2 bad arguments (a bad config file, an unknown key, a missing serial device), 1 start-up
failure.
"""

from __future__ import annotations

import argparse
import gc
import math
import signal
import sys
import threading

from companion.autopilot import AUTO, get_autopilot
from companion.clock import Clock, OffsetClock
from companion.config_file import name_key, parse_with_config
from companion.daemon import Companion, CompanionConfig
from companion.estimation.receiver import NoiseModel
from companion.logs import JsonLogger
from companion.mission_file import load_mission
from companion.options import build_parser
from companion.peje import SearchParams
from companion.preflight import main as check_main
from companion.slots import MoveModel
from protocol.formation_cli import formation_from_args
from protocol.geometry import Formation
from protocol.mavlink import LinkUrl, LinkUrlError, load_signing_key
from protocol.mavlink.serial_link import check_device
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


def mavlink_url(a: argparse.Namespace) -> LinkUrl:
    """``--mavlink`` parsed; ValueError naming the option (a bad scheme, host, port, baud)."""
    try:
        return LinkUrl.parse(a.mavlink)
    except LinkUrlError as exc:
        raise ValueError(f"--mavlink: {exc}") from None


def config_from_args(a: argparse.Namespace) -> CompanionConfig:
    mavlink_url(a)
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
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["check"]:
        return check_main(argv[1:])
    args, config_path, from_file = parse_with_config(build_parser(), argv)
    stream = sys.stdout if args.log_to == "stdout" else sys.stderr
    log = JsonLogger(args.log_level, stream=stream, uav=args.uav, run=args.run)
    try:
        cfg = config_from_args(args)
        url = mavlink_url(args)
        if url.is_serial and (why := check_device(url.device)):
            raise ValueError(f"--mavlink {args.mavlink}: {why}")
    except (ValueError, OSError) as exc:
        msg = name_key(exc, config_path, from_file)
        log.error("bad_arguments", error=msg)
        print(f"emcon-companion: {msg}", file=sys.stderr)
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
