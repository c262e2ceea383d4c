"""``--vehicles px4-sitl`` options: the parsed, checked configuration of a PX4 SITL fleet."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from simhost.px4sitl.geodesy import Px4Geo
from simhost.px4sitl.process import DEFAULT_BOOT_TIMEOUT_S, ENV_PX4_DIR, resolve_px4_dir

KIND = "px4-sitl"
#: round timeout on PX4: a flight of up to 15 m, then settling inside PX4's GPS-grade hover
PX4_ROUND_TIMEOUT_S = 60.0
DEFAULT_GEO = Px4Geo()  # PX4 SIH's default site


@dataclass(frozen=True)
class Px4SitlConfig:
    px4_dir: Path
    speed_factor: float = 1.0
    boot_timeout_s: float = DEFAULT_BOOT_TIMEOUT_S
    origin: Px4Geo = DEFAULT_GEO
    kind: str = KIND

    @property
    def speedup(self) -> float:  # the ArduCopter config's name (simhost.sitl.report)
        return self.speed_factor

    def companion_args(self) -> tuple[str, ...]:
        """None here (the fleet adds each companion's ``--altitude-m``); no ``--hold-trim``:
        PX4's EKF wanders at GPS grade, there is no centimetre rest offset to trim."""
        return ()

    def mission_hooks(self) -> Any:
        from simhost.px4sitl import mission

        return mission

    def to_dict(self) -> dict[str, Any]:
        return {
            "px4_dir": str(self.px4_dir),
            "px4_speed_factor": self.speed_factor,
            "px4_boot_timeout_s": self.boot_timeout_s,
            "px4_origin": [self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_m],
        }


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("real PX4 SITL (--vehicles px4-sitl, docs/sitl.md)")
    g.add_argument(
        "--px4-dir",
        metavar="DIR",
        help=f"a PX4 SITL build holding bin/px4 and etc/ [${ENV_PX4_DIR}]",
    )
    g.add_argument("--px4-speed-factor", type=float, default=None, help="PX4_SIM_SPEED_FACTOR [1]")
    g.add_argument(
        "--px4-netns",
        action="store_true",
        default=None,
        help="run the mission in a private network namespace (root; PX4 listens on every "
        "interface, docs/sitl.md)",
    )
    g.add_argument(
        "--px4-boot-timeout-s",
        type=float,
        default=None,
        help=f"start to hovering at the mission altitude [{DEFAULT_BOOT_TIMEOUT_S:g} s]",
    )


def isolate(args: argparse.Namespace) -> None:
    """``--px4-netns``: this process into a private network namespace, before anything starts
    (OSError naming why not)."""
    if getattr(args, "px4_netns", None):
        from simhost.px4sitl.netns import enter_private_netns

        enter_private_netns()


def from_args(args: argparse.Namespace) -> Px4SitlConfig | None:
    """None unless ``--vehicles px4-sitl``; a :class:`~simhost.px4sitl.process.Px4DirError` (a
    ValueError naming the folder) when the PX4 folder is missing or incomplete."""
    if getattr(args, "vehicles", "sim") != KIND:
        for opt in ("px4_dir", "px4_speed_factor", "px4_boot_timeout_s", "px4_netns"):
            if getattr(args, opt, None) is not None:
                raise ValueError(f"--{opt.replace('_', '-')} needs --vehicles {KIND}")
        return None
    d = resolve_px4_dir(args.px4_dir)
    s = 1.0 if args.px4_speed_factor is None else float(args.px4_speed_factor)
    if not (math.isfinite(s) and 0 < s <= 10):
        raise ValueError(f"--px4-speed-factor must be in (0, 10], got {args.px4_speed_factor!r}")
    boot = DEFAULT_BOOT_TIMEOUT_S if args.px4_boot_timeout_s is None else args.px4_boot_timeout_s
    if not (math.isfinite(boot) and boot > 0):
        raise ValueError(f"--px4-boot-timeout-s must be > 0, got {boot!r}")
    return Px4SitlConfig(px4_dir=d, speed_factor=s, boot_timeout_s=float(boot))
