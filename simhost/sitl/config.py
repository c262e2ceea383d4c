"""``--vehicles sitl`` options: the parsed, checked configuration of a SITL fleet."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion.peje.params import SearchParams
from simhost.sitl.geodesy import GeoOrigin
from simhost.sitl.process import ENV_BINARY, default_defaults, resolve_binary

VEHICLE_KINDS = ("sim", "sitl", "px4-sitl")
DEFAULT_GEO = GeoOrigin()  # ArduPilot SITL's default site
#: boot timeout: process start to EKF ready, GUIDED and armed (42 s at speedup 1, measured)
DEFAULT_BOOT_TIMEOUT_S = 180.0
#: round timeout on SITL: a first round of Table 9 moves up to 15 m (flight and settling)
SITL_ROUND_TIMEOUT_S = 60.0
#: a companion's probe query waits this long (simulated seconds) beyond its move model's flight
#: time: ArduCopter settles 2-6 s after a hop of 0.1-5 m (the built-in default 2 s made every
#: probe of a SITL probe mission time out: "probe seq 1: error reply b'Timeout'", measured)
SITL_PROBE_TIMEOUT_S = 20.0
#: a probe on SITL (simulated seconds): the hop, ArduCopter's settling, the observation (9.5 s
#: measured in round 0 of a Table 9 probe mission); a probe round's timeout allows this per probe
SITL_PROBE_S = 12.0
#: a SITL probe mission's ADNS search unless given (``--grid-w --grid-h --n-inter --step0-m``):
#: the paper's 5 x 5 grid and 10 refinements are up to 250 probes a round, 40 min of flying on
#: real ArduCopter; this one is at most 27 (docs/sitl.md, table of differences, "probe count")
SITL_PROBE_SEARCH = SearchParams(w=2, h=2, n_inter=3)


@dataclass(frozen=True)
class FrameNoise:
    """What a real ArduCopter's position does that the noise-free predict step does not model,
    as the companions' fused estimator is told it (``--noise-deg``, ``--hover-error-m``,
    ``--odometry-drift-m-per-round``; docs/sitl.md, "What limits the accuracy"): the EKF's
    position differs from the truth by 1.3-3.6 cm and that difference moves by about 1 cm
    within seconds; each emitter rests 1-2 cm off where it was sent; the truth the sensor
    measures is on the 1e-7 degree grid (about 1 cm: 1e-4 rad at 100 m). The estimator takes
    the emitters' offsets as a per-round hover of 2 cm, the receiver's own frame error as a slow
    drift of 5 mm per round (so its fixes are averaged over several rounds) and the bearings
    at 0.005 degrees: chosen with ``benchmarks/sitl_frame_model.py`` (the Table 9 mission in a
    world whose frame errors are 1-1.5 cm, fresh or slowly varying): the small bearing noise
    matters most; this setting beat the plain predict step when the frame error changes from
    round to round and matched it when it stays."""

    noise_deg: float = 0.005
    hover_m: float = 0.02
    drift_m_per_round: float = 0.005


FRAME_NOISE = FrameNoise()


@dataclass(frozen=True)
class SitlConfig:
    binary: Path
    speedup: float = 1.0
    defaults: Path | None = None
    boot_timeout_s: float = DEFAULT_BOOT_TIMEOUT_S
    origin: GeoOrigin = DEFAULT_GEO
    hold_trim: bool = True  # companions trim their targets onto the EKF (companion/hold_trim.py)
    #: predict companions fuse their fixes over rounds with this frame noise (None: the plain
    #: predict step of the built-in vehicles; ``--sitl-predict-step``)
    frame_noise: FrameNoise | None = FRAME_NOISE
    #: simulated seconds every vehicle holds after the last round, sampled, before the final
    #: positions are read (``--sitl-final-hold-s``; 0: read at once)
    final_hold_s: float = 0.0

    def companion_args(self) -> tuple[str, ...]:
        trim = ("--hold-trim",) if self.hold_trim else ()
        return (*trim, "--probe-timeout-s", repr(SITL_PROBE_TIMEOUT_S / self.speedup))

    def frame_model(self) -> FrameNoise | None:
        """The frame noise the companions of a predict mission assume (simhost.mission.noise)."""
        return self.frame_noise

    def to_dict(self) -> dict[str, Any]:
        return {
            "sitl_binary": str(self.binary),
            "sitl_speedup": self.speedup,
            "sitl_defaults": None if self.defaults is None else str(self.defaults),
            "sitl_boot_timeout_s": self.boot_timeout_s,
            "sitl_origin": [self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_m],
            "sitl_hold_trim": self.hold_trim,
            "sitl_final_hold_s": self.final_hold_s,
            "sitl_frame_noise": None
            if self.frame_noise is None
            else {
                "noise_deg": self.frame_noise.noise_deg,
                "hover_m": self.frame_noise.hover_m,
                "drift_m_per_round": self.frame_noise.drift_m_per_round,
            },
        }


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("real autopilots (docs/sitl.md)")
    g.add_argument(
        "--vehicles",
        choices=VEHICLE_KINDS,
        default="sim",
        help="sim: the built-in vehicle simulation (default); sitl: one real ArduCopter SITL "
        "process per drone; px4-sitl: one real PX4 SITL (SIH) process per drone",
    )
    g.add_argument(
        "--sitl-binary",
        metavar="PATH",
        help=f"the ArduCopter SITL binary [${ENV_BINARY}]",
    )
    g.add_argument("--sitl-speedup", type=float, default=1.0, help="SITL --speedup [1]")
    g.add_argument(
        "--sitl-defaults",
        metavar="FILE",
        help="SITL parameter defaults [copter.parm beside the binary, when present]",
    )
    g.add_argument(
        "--sitl-no-hold-trim",
        action="store_true",
        help="companions send their targets untrimmed (ArduCopter then rests ~2 cm off them)",
    )
    g.add_argument(
        "--sitl-predict-step",
        action="store_true",
        help="predict companions move on each round's fix alone (the built-in vehicles' step) "
        "instead of fusing their fixes over rounds with the SITL frame noise (docs/sitl.md)",
    )
    g.add_argument(
        "--sitl-final-hold-s",
        type=float,
        default=0.0,
        help="after the last round every vehicle holds S simulated seconds, its truth and EKF "
        "sampled, before the final positions are read [0: at once]",
    )
    g.add_argument(
        "--sitl-boot-timeout-s",
        type=float,
        default=None,
        help=f"start to EKF ready and armed, per vehicle [{DEFAULT_BOOT_TIMEOUT_S:g} s / speedup,"
        " at least 60 s: a loaded machine runs the simulation slower than asked]",
    )


def from_args(args: argparse.Namespace) -> SitlConfig | None:
    """None for ``--vehicles sim``; a :class:`~simhost.sitl.process.SitlBinaryError` (a
    ValueError naming the path) for a missing or non-executable binary."""
    if getattr(args, "vehicles", "sim") != "sitl":
        for opt in ("sitl_binary", "sitl_defaults", "sitl_boot_timeout_s"):
            if getattr(args, opt, None) is not None:
                raise ValueError(f"--{opt.replace('_', '-')} needs --vehicles sitl")
        return None
    for opt in ("hover_error_m", "odometry_drift_m_per_round"):
        if getattr(args, opt, 0.0):
            raise ValueError(
                f"--{opt.replace('_', '-')} models the built-in vehicles' hover: a SITL vehicle "
                "hovers (and its EKF drifts) by itself"
            )
    if getattr(args, "dynamics", "instant") != "instant":
        raise ValueError("--dynamics is the built-in vehicles' model: SITL flies ArduCopter's own")
    binary = resolve_binary(args.sitl_binary)
    speedup = float(args.sitl_speedup)
    if not (math.isfinite(speedup) and 0 < speedup <= 20):
        raise ValueError(f"--sitl-speedup must be in (0, 20], got {args.sitl_speedup!r}")
    if args.sitl_defaults is not None:
        defaults: Path | None = Path(args.sitl_defaults)
        if not defaults.is_file():
            raise ValueError(f"--sitl-defaults {args.sitl_defaults!r} does not exist")
    else:
        defaults = default_defaults(binary)
    boot = args.sitl_boot_timeout_s
    if boot is None:
        boot = max(60.0, DEFAULT_BOOT_TIMEOUT_S / speedup)
    if not (math.isfinite(boot) and boot > 0):
        raise ValueError(f"--sitl-boot-timeout-s must be > 0, got {boot!r}")
    hold = float(getattr(args, "sitl_final_hold_s", 0.0))
    if not (math.isfinite(hold) and 0 <= hold <= 600):
        raise ValueError(f"--sitl-final-hold-s must be in [0, 600], got {hold!r}")
    return SitlConfig(
        binary=binary,
        final_hold_s=hold,
        speedup=speedup,
        defaults=defaults,
        boot_timeout_s=boot,
        hold_trim=not args.sitl_no_hold_trim,
        frame_noise=None if getattr(args, "sitl_predict_step", False) else FRAME_NOISE,
    )
