"""What a mission of N drones needs from the machine: open files and timeouts that grow with N.

Measured on the 2-core development machine (``benchmarks/live_scale.py``): the mission process
holds about 7.5 file descriptors per drone (377 at N = 50: each vehicle's listening socket, its
companion's and the ground station's connections, the ground station's own socket, each
companion's log file; plus Zenoh's), so 250 drones need about 1900, more than the common
soft limit of 1024. :func:`raise_open_files_limit` lifts the soft limit towards the hard one.

A companion process takes about 0.25 s of CPU to start (imports: numpy, pymavlink's dialect,
zenoh) and 50 of them start at once, so on a loaded 2-core machine they are alive tens of
seconds after they were spawned; the default timeouts scale with N.
"""

from __future__ import annotations

import resource

FILES_PER_DRONE = 8
FILES_BASE = 256

COMPANION_TIMEOUT_S = 30.0  # the default of a ten-drone mission, as always
COMPANION_TIMEOUT_PER_DRONE_S = 0.6
VEHICLE_STEP_TIMEOUT_S = 10.0  # per preparation step (GUIDED, arm, take-off), as always
VEHICLE_STEP_TIMEOUT_PER_DRONE_S = 0.2


def files_needed(n_drones: int) -> int:
    """File descriptors a mission of ``n_drones`` may hold (measured share, with a margin)."""
    return FILES_BASE + FILES_PER_DRONE * int(n_drones)


def raise_open_files_limit(n_drones: int) -> tuple[int, int]:
    """Raise the soft RLIMIT_NOFILE to :func:`files_needed` (capped by the hard limit) when it is
    lower; returns the (soft, hard) limits in force afterwards."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = files_needed(n_drones)
    if soft != resource.RLIM_INFINITY and soft < want:
        new = want if hard == resource.RLIM_INFINITY else min(want, hard)
        if new > soft:
            resource.setrlimit(resource.RLIMIT_NOFILE, (new, hard))
            soft = new
    return soft, hard


def default_companion_timeout_s(n_drones: int) -> float:
    """``--companion-timeout-s`` default: 30 s, or 0.6 s per drone when more (150 s for 250)."""
    return max(COMPANION_TIMEOUT_S, COMPANION_TIMEOUT_PER_DRONE_S * int(n_drones))


def vehicle_step_timeout_s(n_drones: int) -> float:
    """Timeout of one vehicle preparation step: 10 s, or 0.2 s per drone when more (every
    vehicle is prepared at once, while the companions start and take the CPU)."""
    return max(VEHICLE_STEP_TIMEOUT_S, VEHICLE_STEP_TIMEOUT_PER_DRONE_S * int(n_drones))
