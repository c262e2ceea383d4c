"""Benchmark: withheld emitter numbers under noise in the pure closed loop
(:func:`simhost.planner.noisy_identify.simulate_identifying_mission`, what a live
``--hide-emitter-ids`` mission flies exactly), against the numbers-given loop
(docs/noise.md, "Running it in a companion" and "Live missions").

    .venv/bin/python benchmarks/noise_hidden_ids.py [--seeds 11,12,13] [--sigma-deg 2]
        [--identifier-only] [--held-model] [--margin 25]

Per seed: the noise-aware plan (``emcon-simhost plan --explore predict --noise-deg S --seed N
--float32``), then the final max error with withheld numbers and with numbers given, the labels
right / made, the rounds resolved by the fused prior, fused on agreed labels, held, and the
mean NEES / share in the 2-sigma ellipse. ``--identifier-only``: no resolution (the behaviour
before it); ``--held-model``: the covariance model counting only the drone itself as a receiver
of a withheld-numbers round.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    from simhost.planner.noisy import NoisyMissionConfig, simulate_noisy_mission
    from simhost.planner.noisy_identify import simulate_identifying_mission

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="11,12,13")
    p.add_argument("--sigma-deg", type=float, default=2.0)
    p.add_argument("--identifier-only", action="store_true")
    p.add_argument("--held-model", action="store_true")
    p.add_argument("--margin", type=float, default=25.0)
    a = p.parse_args(argv)
    cfg = NoisyMissionConfig(noise_std_rad=math.radians(a.sigma_deg), float32_transport=True)
    desired = cfg.formation.all_desired_xy()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in (int(s) for s in a.seeds.split(",")):
            path = Path(tmp) / f"plan-{seed}.json"
            subprocess.run(
                [sys.executable, "-m", "simhost.cli", "plan", "--explore", "predict",
                 "--noise-deg", repr(a.sigma_deg), "--seed", str(seed), "--float32",
                 "--json", str(path)],
                cwd=ROOT, check=True, capture_output=True,
            )  # fmt: skip
            plan = json.loads(path.read_text())
            start, sched = np.asarray(plan["start_xy"]), plan["schedule"]
            m = simulate_identifying_mission(
                start, sched, cfg, seed, held_model=a.held_model,
                resolve=not a.identifier_only, partial=not a.identifier_only,
                margin_chi2=a.margin,
            )  # fmt: skip
            given = simulate_noisy_mission(start, sched, cfg, seed)
            nv = m.mission.nees()
            ok = np.isfinite(nv)
            start_m = float(np.hypot(*(start - desired).T).max())
            print(
                f"seed {seed}: withheld {m.mission.final_max_error_m:.3g} m, given "
                f"{given.final_max_error_m:.3g} m, start {start_m:.3g} m; labelled "
                f"{m.right}/{m.right + m.wrong} right, prior {m.resolved}, agreed {m.partial}, "
                f"held {m.ambiguous}; NEES {nv[ok].mean():.3g}, "
                f"{100 * np.mean(nv[ok] <= 4.0):.1f} % in 2σ",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
