"""The command-line options of ``emcon-companion`` and ``emcon-companion check``: one parser,
shared by the daemon (:mod:`companion.cli`), the preflight (:mod:`companion.preflight`) and the
config file (:mod:`companion.config_file`, whose keys are these long option names)."""

from __future__ import annotations

import argparse
from pathlib import Path

from companion.autopilot import AUTO, AUTOPILOTS, DEFAULT_AUTOPILOT
from companion.autopilot.altitude import DEFAULT_MIN_ALTITUDE_M
from companion.daemon import TIMINGS
from companion.explore import explore_mode_names
from companion.logs import LEVELS
from companion.peje import SearchParams
from companion.slots import DEFAULT_SETTLE_S
from protocol.formation_cli import add_formation_arguments

DESCRIPTION = "``emcon-companion``: the per-UAV companion daemon (see :mod:`companion.daemon`)."


def build_parser(prog: str = "emcon-companion") -> argparse.ArgumentParser:
    d = SearchParams()
    p = argparse.ArgumentParser(
        prog=prog,
        description=DESCRIPTION,
        epilog="emcon-companion check [these options]: the preflight on the drone (link, "
        "heartbeat, streams, EKF, offboard mode, Zenoh, formation, signing key); "
        "docs/companion.md",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="take the long options from this TOML file (keys: the option names without "
        "the dashes); the command line overrides it",
    )
    p.add_argument("--uav", type=int, required=True, help="this drone's number K (sysid K+1)")
    p.add_argument(
        "--mavlink",
        required=True,
        help="flight controller URL: tcp:H:P, udp:H:P (listen), udpout:H:P or "
        "serial:DEVICE[:BAUD] (e.g. serial:/dev/ttyAMA0:921600)",
    )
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
    p.add_argument(
        "--log-to",
        choices=("stderr", "stdout"),
        default="stderr",
        help="where the JSON-lines log goes (stdout under systemd: journald) [stderr]",
    )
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
