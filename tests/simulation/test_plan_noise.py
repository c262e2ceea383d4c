"""Planning for noise: ``plan(noise=...)`` and ``emcon-simhost plan --noise-deg``.

The noisy plan's trajectory is the seeded closed-loop noisy simulation (predict) or the seeded
noisy probe simulation (probe), its JSON carries the noise record, the same seeds give the same
plan, and without noise options the plan is today's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.estimation import crlb_rms_m
from companion.peje.params import SearchParams
from protocol.geometry import PAPER_FORMATION
from simhost.cli import main as simhost_main
from simhost.planner import GAConfig, plan, table9_xy
from simhost.planner.encoding import gene_table
from simhost.planner.noise_fitness import expected_final_error_m
from simhost.planner.noise_plan import InvalidNoiseSpec, NoiseSpec
from simhost.planner.noisy import NoisyMissionConfig, simulate_noisy_mission
from simhost.planner.probe_noisy import ProbeNoise, simulate_noisy_probe

pytestmark = pytest.mark.simulation

F = PAPER_FORMATION
PARAMS = SearchParams(n_adj=8, n_inter=3)
GA = GAConfig(population=6, generations=3)
TINY = ["-S", "6", "-G", "3", "--n-adj", "8", "--n-inter", "3"]
NOISE_KEYS = {
    "noise_deg",
    "noise_std_rad",
    "snapshots",
    "hover_error_m",
    "heading_drift_deg",
    "miss_probability",
    "sensor_seed",
    "estimator",
    "fitness",
    "polish_sweeps",
    "expected_error_m",
    "ga_expected_error_m",
    "expected_rms_m",
    "crlb_rms_m",
    "crlb_worst_m",
    "estimate_xy",
    "estimate_cov_m2",
    "status",
    "moved",
}


def test_noisy_predict_plan_is_the_seeded_closed_loop_of_its_noise_aware_schedule() -> None:
    spec = NoiseSpec(math.radians(0.5), snapshots=2, sensor_seed=9, polish_sweeps=1)
    res = plan(table9_xy(), explore="predict", seed=3, params=PARAMS, ga=GA, noise=spec)
    n = res.noise
    assert n is not None and n.sensor_seed == 9 and n.fitness == "covariance-model"
    cfg = NoisyMissionConfig(noise_std_rad=spec.noise_std_rad, snapshots=2)
    mission = simulate_noisy_mission(table9_xy(), res.schedule, cfg, 9)
    assert np.array_equal(res.positions_xy, mission.positions_xy)
    assert np.array_equal(res.noise.estimate_xy, mission.estimate_xy, equal_nan=True)
    assert res.max_error_m == pytest.approx(mission.final_max_error_m, rel=0, abs=0)
    bound = crlb_rms_m(res.schedule, spec.noise_std_rad, 2)
    assert np.array_equal(n.crlb_rms_m, bound) and n.crlb_worst_m == float(bound[2:].max())
    codes = gene_table(F).codes(res.schedule)
    model = spec.network_model(F)
    assert n.expected_error_m == pytest.approx(expected_final_error_m(codes[None], model)[0])
    assert n.expected_error_m is not None and n.ga_expected_error_m is not None
    assert n.expected_error_m <= n.ga_expected_error_m
    # it chose for noise: the noise-free plan of the same seed models worse
    free = plan(table9_xy(), explore="predict", seed=3, params=PARAMS, ga=GA)
    free_err = expected_final_error_m(gene_table(F).codes(free.schedule)[None], model)[0]
    assert n.expected_error_m < free_err
    assert free.noise is None and "noise" not in free.to_json_dict()


def test_noisy_probe_plan_keeps_todays_schedule_and_flies_it_with_noisy_probes() -> None:
    spec = NoiseSpec(math.radians(0.2), hover_std_m=0.05)
    res = plan(table9_xy(), explore="probe", seed=1, params=PARAMS, ga=GA, noise=spec)
    free = plan(table9_xy(), explore="probe", seed=1, params=PARAMS, ga=GA)
    assert res.schedule == free.schedule
    assert res.best_fitness == free.best_fitness
    codes = gene_table(F).codes(res.schedule)
    probe = ProbeNoise(spec.noise_std_rad, hover_std_m=0.05)
    want = simulate_noisy_probe(table9_xy(), codes, PARAMS, F, [1], probe)[0]
    assert np.array_equal(res.positions_xy, want)
    n = res.noise
    assert n is not None and n.estimate_xy is None and n.fitness == "noise-free"
    d = res.to_json_dict()["noise"]
    assert d["estimator"] == "probe" and d["estimate_xy"] is None and d["sensor_seed"] == 1


def test_plan_cli_noise_options_write_the_noise_record_reproducibly(tmp_path: Path) -> None:
    args = ["plan", "--explore", "predict", "--seed", "2", "--float32", *TINY]
    noisy = [*args, "--noise-deg", "0.5", "--snapshots", "3", "--hover-error-m", "0.02"]
    noisy += ["--miss-probability", "0.05", "--heading-drift-deg", "0.3", "--polish-sweeps", "1"]
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert simhost_main([*noisy, "--json", str(a)]) == 0
    assert simhost_main([*noisy, "--json", str(b)]) == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    for d in (da, db):
        d.pop("elapsed_s")
    assert da == db  # seeded: the same plan, trajectory and estimates
    n = da["noise"]
    assert set(n) == NOISE_KEYS
    assert n["noise_deg"] == pytest.approx(0.5) and n["snapshots"] == 3
    assert n["hover_error_m"] == 0.02 and n["miss_probability"] == 0.05
    assert n["heading_drift_deg"] == pytest.approx(0.3) and n["sensor_seed"] == 2
    r, drones = 8, F.n_drones
    assert np.asarray(n["estimate_cov_m2"], dtype=float).shape == (r, drones, 2, 2)
    est = np.asarray(n["estimate_xy"], dtype=float)  # None -> NaN: drones not receiving
    assert est.shape == (r, drones, 2) and np.all(np.isnan(est[:, :2]))
    assert np.isfinite(est).any()
    assert n["crlb_rms_m"][:2] == [None, None] and all(v > 0 for v in n["crlb_rms_m"][2:])
    assert n["crlb_worst_m"] == max(n["crlb_rms_m"][2:])
    assert len(n["status"]) == r and len(n["moved"]) == r
    assert len(da["max_error_per_round_m"]) == r + 1
    # another sensor seed: the same schedule, other bearings
    c = tmp_path / "c.json"
    assert simhost_main([*noisy, "--sensor-seed", "5", "--json", str(c)]) == 0
    dc = json.loads(c.read_text())
    assert dc["schedule"] == da["schedule"] and dc["noise"]["sensor_seed"] == 5
    assert dc["final_xy"] != da["final_xy"]


def test_plan_cli_without_noise_is_unchanged_and_rejects_noise_options_without_noise(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["plan", "--explore", "predict", "--seed", "1", "--float32", *TINY]
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert simhost_main([*args, "--json", str(a)]) == 0
    assert simhost_main([*args, "--noise-deg", "0", "--json", str(b)]) == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    da.pop("elapsed_s"), db.pop("elapsed_s")
    assert "noise" not in da and da == db
    ref = plan(table9_xy(), explore="predict", seed=1, params=SearchParams(n_adj=8, n_inter=3),
               ga=GA, float32_transport=True)  # fmt: skip
    assert da["final_xy"] == ref.final_xy.tolist() and db["schedule"] == da["schedule"]
    capsys.readouterr()
    assert simhost_main([*args, "--snapshots", "10"]) == 2
    assert "--snapshots need --noise-deg > 0" in capsys.readouterr().err
    assert simhost_main([*args, "--noise-deg", "-1"]) == 2
    assert simhost_main([*args, "--noise-deg", "0.1", "--miss-probability", "1.5"]) == 2
    assert "miss probability" in capsys.readouterr().err


def test_noise_spec_names_what_is_wrong() -> None:
    with pytest.raises(InvalidNoiseSpec, match="snapshots"):
        NoiseSpec(0.01, snapshots=0)
    with pytest.raises(InvalidNoiseSpec, match="noise std"):
        NoiseSpec(0.0)
    with pytest.raises(InvalidNoiseSpec, match="hover"):
        NoiseSpec(0.01, hover_std_m=math.nan)
