"""The noise options of ``emcon-simhost plan`` (degrees at this edge, radians inside).

``--noise-deg S`` (default 0: no noise, today's plan byte for byte) plans for bearings with
S degrees of Gaussian noise (:mod:`simhost.planner.noise_plan`); ``--snapshots``,
``--hover-error-m``, ``--heading-drift-deg``, ``--miss-probability`` and ``--sensor-seed`` (the
mission's sensor seed, default ``--seed`` as ``emcon-simhost mission`` has it) describe the rest
of the sensor and need ``--noise-deg`` > 0.
"""

from __future__ import annotations

import argparse
import math

from simhost.planner.noise_plan import InvalidNoiseSpec, NoiseSpec
from simhost.planner.noise_search import DEFAULT_POLISH_SWEEPS
from simhost.planner.plan import PlanResult
from simhost.sensor import SNAPSHOT_INTERVAL_S


def add_noise_arguments(parser: argparse.ArgumentParser) -> None:
    a = parser.add_argument
    a("--noise-deg", type=float, default=0.0, help="bearing noise std (deg); 0: noise-free")
    a("--snapshots", type=int, default=1, help="K, snapshots per round (with --noise-deg)")
    a("--hover-error-m", type=float, default=0.0, help="hover std per axis and round (m)")
    a("--heading-drift-deg", type=float, default=None, help="heading random walk per snapshot")
    a(
        "--heading-drift-deg-s",
        type=float,
        default=None,
        help=f"heading drift rate (deg/s; snapshots {SNAPSHOT_INTERVAL_S:g} s apart)",
    )
    a(
        "--odometry-drift-m-per-round",
        type=float,
        default=0.0,
        help="random walk of each vehicle's reported local position per round and axis (m)",
    )
    a("--miss-probability", type=float, default=0.0, help="chance a signal is missed")
    a("--sensor-seed", type=int, default=None, help="the mission's sensor seed (default --seed)")
    a(
        "--polish-sweeps",
        type=int,
        default=DEFAULT_POLISH_SWEEPS,
        help="noise-aware schedule polish: at most this many sweeps (0: the GA alone)",
    )


def noise_from_args(args: argparse.Namespace) -> NoiseSpec | None:
    """The :class:`NoiseSpec` of the options, None without noise; raises
    :class:`InvalidNoiseSpec` naming the option that is wrong."""
    sigma_deg = float(args.noise_deg)
    if not math.isfinite(sigma_deg) or sigma_deg < 0:
        raise InvalidNoiseSpec(f"--noise-deg must be finite and >= 0, got {args.noise_deg}")
    extras = {
        "--snapshots": args.snapshots != 1,
        "--hover-error-m": args.hover_error_m != 0.0,
        "--heading-drift-deg": args.heading_drift_deg is not None,
        "--heading-drift-deg-s": getattr(args, "heading_drift_deg_s", None) is not None,
        "--odometry-drift-m-per-round": getattr(args, "odometry_drift_m_per_round", 0.0) != 0.0,
        "--miss-probability": args.miss_probability != 0.0,
        "--sensor-seed": args.sensor_seed is not None,
    }
    if sigma_deg == 0.0:
        given = [name for name, on in extras.items() if on]
        if given:
            raise InvalidNoiseSpec(f"{', '.join(given)} need --noise-deg > 0")
        return None
    drift = heading_drift_deg_per_snapshot(args)
    return NoiseSpec(
        noise_std_rad=math.radians(sigma_deg),
        snapshots=args.snapshots,
        hover_std_m=args.hover_error_m,
        heading_drift_rad=None if drift is None else math.radians(drift),
        miss_probability=args.miss_probability,
        sensor_seed=args.sensor_seed,
        polish_sweeps=args.polish_sweeps,
        odometry_drift_m=getattr(args, "odometry_drift_m_per_round", 0.0),
    )


def heading_drift_deg_per_snapshot(args: argparse.Namespace) -> float | None:
    """``--heading-drift-deg`` (per snapshot) or ``--heading-drift-deg-s`` times the snapshot
    interval (:data:`simhost.sensor.SNAPSHOT_INTERVAL_S`); None: a fresh heading per snapshot."""
    per_s = getattr(args, "heading_drift_deg_s", None)
    if per_s is not None and args.heading_drift_deg is not None:
        raise InvalidNoiseSpec("give --heading-drift-deg or --heading-drift-deg-s, not both")
    if per_s is not None:
        return float(per_s) * SNAPSHOT_INTERVAL_S
    return args.heading_drift_deg


def noise_summary(result: PlanResult) -> str | None:
    """One line about a noisy plan (None for a noise-free one)."""
    n = result.noise
    if n is None:
        return None
    s = n.spec
    model = ""
    if n.expected_error_m is not None:
        model = f", modelled final error {n.expected_error_m:.3g} m"
        if n.ga_expected_error_m is not None:
            model += f" (GA {n.ga_expected_error_m:.3g} m, {n.polish_sweeps} polish sweeps)"
    return (
        f"  noise {math.degrees(s.noise_std_rad):g} deg, K={s.snapshots}, sensor seed "
        f"{n.sensor_seed}: {n.fitness} fitness{model}, CRLB worst drone {n.crlb_worst_m:.3g} m; "
        f"predicted ({'fused estimator' if n.estimate_xy is not None else 'probe'}, seeded) "
        f"final max error {result.max_error_m:.3g} m"
    )
