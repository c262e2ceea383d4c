"""Benchmark: which frame-noise model the SITL companions' fused estimator should assume.

A real ArduCopter holds each target by its own EKF, which differs from the truth by 1-3 cm and
moves by about 1 cm within seconds (docs/sitl.md, "What limits the accuracy"). This models that
world in process, without SITL: every drone (the references too) sits at ``start + target +
f_k(r)``, its local position reporting the target (the hold trim puts the EKF on it), ``f_k`` an
AR(1) frame error per round (stationary std ``--frame-std-m`` per axis, correlation ``rho``
from round to round); bearings are exact at the true positions. It flies the Table 9 start on
the golden seed-1 predict schedule (15 rounds, as the SITL must-show) with

* the plain predict step (``companion.peje.predict_step``: one fix, move by it), and
* the fused estimator (``simhost.planner.noisy.simulate_noisy_mission``, the companions' own
  :func:`companion.estimation.receiver.receiver_round`) assuming each (noise, hover, drift,
  deadband) of the sweep,

and prints the median and worst final max true error over ``--seeds`` frame-error draws.

    .venv/bin/python benchmarks/sitl_frame_model.py [--seeds 6] [--rounds 15]
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import simhost.planner.noisy as noisy  # noqa: E402
from benchmarks.noise_accuracy import golden_schedule  # noqa: E402
from companion.estimation import ControlConfig  # noqa: E402
from companion.peje import float32_quantize, predict_step  # noqa: E402
from companion.peje.order import angle_emitters  # noqa: E402
from protocol.geometry import PAPER_FORMATION as F  # noqa: E402
from simhost.planner.starts import table9_xy  # noqa: E402

WORLDS = ((0.015, 0.5), (0.01, 0.9), (0.01, 0.0))  # (frame std per axis m, round correlation)
SWEEP = {  # what the fused estimator assumes
    "noise_deg": (0.005, 0.01),
    "hover_m": (0.01, 0.02, 0.03),
    "drift_m": (0.005, 0.01),
    "deadband_sigma": (0.5,),
}


def frame_errors(seed: int, rounds: int, sd: float, rho: float) -> np.ndarray:
    """(rounds + 1, N, 2) AR(1) frame errors: round r's, and the final hold's."""
    rng = np.random.default_rng(seed + 1000)
    f = np.zeros((rounds + 1, F.n_drones, 2))
    f[0] = rng.normal(0, sd, (F.n_drones, 2))
    for r in range(1, rounds + 1):
        f[r] = rho * f[r - 1] + math.sqrt(1 - rho**2) * rng.normal(0, sd, (F.n_drones, 2))
    return f


def _angles(p: np.ndarray, k: int, em: tuple[int, ...]) -> np.ndarray:
    u = p[0] - p[k]
    out = []
    for j in em:
        v = p[j] - p[k]
        a = math.atan2(u[0] * v[1] - u[1] * v[0], u[0] * v[0] + u[1] * v[1])
        out.append(a + 2 * math.pi if a < 0 else a)
    return np.array(out)


def predict_world(start: np.ndarray, sched: list, f: np.ndarray) -> float:
    target = np.zeros((F.n_drones, 2))
    for r, em in enumerate(sched):
        pos = start + target + f[r]
        new = target.copy()
        for k in F.non_reference_ids:
            if k in em:
                continue
            try:
                st = predict_step(
                    target[k], _angles(pos, k, angle_emitters((0, *em), F)), (0, *em), k, F
                )
            except ValueError:  # a degenerate fix: the companion holds
                continue
            new[k] = float32_quantize(np.asarray(st.target_local_xy))
        target = new
    fin = start + target + f[len(sched)]
    return float(np.max(np.hypot(*(fin - F.all_desired_xy()).T)))


def fused_world(start: np.ndarray, sched: list, f: np.ndarray, a: dict) -> float:
    # the world's positions: no hover seen by the local position, the frame error unseen
    noisy.hover_offsets = lambda _s, _r, n, _h: np.zeros((n, 2))  # type: ignore[assignment]
    noisy.odometry_offsets = lambda _s, r, _n, _d: -f[r]  # type: ignore[assignment]
    cfg = noisy.NoisyMissionConfig(
        noise_std_rad=math.radians(a["noise_deg"]),
        hover_std_m=a["hover_m"],
        odometry_drift_m=a["drift_m"],
        float32_transport=True,
        control=ControlConfig(deadband_sigma=a["deadband_sigma"]),
    )
    return noisy.simulate_noisy_mission(start, sched, cfg, 0).final_max_error_m


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--rounds", type=int, default=15)
    a = ap.parse_args(argv)
    sched = golden_schedule()[: a.rounds]
    start = table9_xy()
    for sd, rho in WORLDS:
        fs = [frame_errors(s, len(sched), sd, rho) for s in range(a.seeds)]
        base = [predict_world(start, sched, f) for f in fs]
        print(
            f"world: frame error std {sd} m per axis, round-to-round correlation {rho}: "
            f"predict step median {np.median(base):.4f} m, worst {np.max(base):.4f} m"
        )
        for vals in itertools.product(*SWEEP.values()):
            assume = dict(zip(SWEEP, vals, strict=True))
            v = [fused_world(start, sched, f, assume) for f in fs]
            print(f"  fused {assume}: median {np.median(v):.4f} m, worst {np.max(v):.4f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
