"""The quick error-vs-sigma section: every output exists, is finite and says what it should."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from simhost.experiments import noise_vs_sigma

pytestmark = pytest.mark.simulation


def test_quick_noise_section_writes_finite_tables_and_figure(tmp_path: Path) -> None:
    assert noise_vs_sigma.main(["--out", str(tmp_path), "--quick"]) == 0
    for name in ("noise_vs_sigma.png", "noise_vs_sigma_seeds.csv", "noise_aware_plan.csv"):
        assert (tmp_path / name).stat().st_size > 0, name
    with (tmp_path / "noise_vs_sigma.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    got = {(r["method"], float(r["sigma_deg"]), int(r["snapshots"])) for r in rows}
    want = {(m, s, 1) for m in ("probe", "today", "fused") for s in (0.1, 1.0)}
    want |= {("fused", s, 10) for s in (0.1, 1.0)}
    assert got == want
    for r in rows:
        for key in ("median_m", "q25_m", "q75_m", "min_m", "max_m", "crlb_worst_m"):
            assert math.isfinite(float(r[key])) and float(r[key]) > 0, (r, key)
        assert float(r["min_m"]) <= float(r["median_m"]) <= float(r["max_m"])
        assert float(r["median_over_bound"]) > 1.0  # no estimator beats the bound
    med = {(r["method"], float(r["sigma_deg"]), int(r["snapshots"])): float(r["median_m"])
           for r in rows}  # fmt: skip
    for s in (0.1, 1.0):
        assert med[("fused", s, 1)] < med[("today", s, 1)]  # fusing beats one snapshot
        assert med[("fused", s, 10)] < med[("fused", s, 1)]  # more snapshots help
    with (tmp_path / "noise_aware_plan.csv").open() as fh:
        plan_rows = list(csv.DictReader(fh))
    assert {r["schedule"] for r in plan_rows} == {"noise-free", "noise-aware"}
    assert all(math.isfinite(float(r["final_max_error_m"])) for r in plan_rows)
    text = (tmp_path / "noise_vs_sigma.md").read_text()
    assert "| σ (°) |" in text and "noise_vs_sigma.png" in text and "Noise-aware" in text
