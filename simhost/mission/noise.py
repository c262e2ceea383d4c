"""A noisy mission's parts of the lifecycle (docs/noise.md, "Live missions"): what the
companions are told to assume, and each round's hold errors on the vehicles.

* :func:`companion_noise_args`: ``--noise-deg``, ``--snapshots``, ``--hover-error-m``,
  ``--odometry-drift-m-per-round``, ``--noise-miss-probability`` for every companion of a
  predict mission (probe: only ``--bearing-noise-std-rad`` for the identifiers; none in a
  noise-free mission: its companions run today's predict step);
* :func:`apply_hold_errors`: before round r (and after the last), every vehicle's hover and
  odometry drift of :mod:`simhost.hover` (the planner's very draws, seeded by the sensor seed)
  through :meth:`simhost.vehicle.kinematics.SimVehicle.set_hold_error`; returns the true
  positions while the sensor measures (the report's ``true_xy``);
* :func:`settle_round`: after round r the next hold errors (round r + 1's, or the final hold
  after the last round) and the round's live positions, error and live-against-planned again
  from there: the plan's position after round r is the new target with round r + 1's hover.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from simhost.mission.config import MissionConfig


def companion_noise_args(cfg: MissionConfig) -> tuple[str, ...]:
    """What a noisy mission's companions assume (the fused estimator; none noise-free).

    On real ArduCopter SITL (``cfg.fleet.sitl.frame_model()``, docs/sitl.md) the predict
    companions fuse even noise-free: the vehicles' own frame noise (EKF against truth, rest
    offsets, the truth's grid) is what a single fix cannot tell from a real offset."""
    s, f = cfg.sensor, cfg.fleet
    frame = getattr(f.sitl, "frame_model", lambda: None)() if f.sitl is not None else None
    if frame is not None and cfg.plan.explore == "predict":
        return (
            "--noise-deg",
            repr(float(s.noise_deg if cfg.noisy else frame.noise_deg)),
            "--snapshots",
            str(s.snapshots),
            "--hover-error-m",
            repr(float(frame.hover_m)),
            "--odometry-drift-m-per-round",
            repr(float(frame.drift_m_per_round)),
            "--noise-miss-probability",
            repr(float(s.miss_probability)),
        )
    if not cfg.noisy:
        return ()
    if cfg.plan.explore != "predict":  # probe keeps its round; the identifiers still take sigma
        import math

        return ("--bearing-noise-std-rad", repr(math.radians(s.noise_deg)))
    return (
        "--noise-deg",
        repr(float(s.noise_deg)),
        "--snapshots",
        str(s.snapshots),
        "--hover-error-m",
        repr(float(f.hover_error_m)),
        "--odometry-drift-m-per-round",
        repr(float(f.odometry_drift_m_per_round)),
        "--noise-miss-probability",
        repr(float(s.miss_probability)),
    )


def apply_hold_errors(
    cfg: MissionConfig, fleet: Any, conductor: Any, round_index: int
) -> np.ndarray | None:
    """Round ``round_index``'s hover and odometry drift on every vehicle; the true positions
    then (N, 2), or None in a noise-free mission (the vehicles hold exactly)."""
    from simhost.hover import hover_offsets, odometry_offsets

    if not cfg.noisy:
        return None
    f, n, seed = cfg.fleet, cfg.formation.n_drones, cfg.sensor.seed
    if f.hover_error_m > 0 or f.odometry_drift_m_per_round > 0:
        hover = hover_offsets(seed, round_index, n, f.hover_error_m)
        odo = odometry_offsets(seed, round_index, n, f.odometry_drift_m_per_round)
        for v in fleet.vehicles:
            v.set_hold_error(hover[v.drone_id], odo[v.drone_id])
    return np.asarray(conductor.live_xy(), dtype=float)


def settle_round(cfg: MissionConfig, fleet: Any, conductor: Any, res: Any, plan: Any) -> None:
    """Round ``res.round`` done: the next round's hold errors on the vehicles, and ``res``'s
    live positions and errors measured again with them (see the module docstring)."""
    from simhost.report import max_distance_m

    apply_hold_errors(cfg, fleet, conductor, res.round + 1)
    live = np.asarray(conductor.live_xy(), dtype=float)
    res.live_xy = live
    res.max_error_m = max_distance_m(live, cfg.formation.all_desired_xy())
    if plan.predicted_xy is not None:
        res.max_live_vs_planned_m = max_distance_m(live, plan.predicted_xy)
