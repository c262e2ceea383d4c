"""A live noisy mission end to end (docs/noise.md, "Live missions"): ``emcon-simhost mission
--noise-deg 0.5 --snapshots 2`` as a child process with ten real companions running the fused
estimator, the embedded Zenoh router and MAVLink TCP vehicles.

Checks: the report's ``estimates`` (one per receiver-round, each with a valid covariance and
the true position) and ``crlb`` fields; the estimates are consistent with their covariances
(mean NEES near 2); the final error is within 3x the worst drone's bound; the live mission
flew its noise-aware plan's seeded prediction (the companions run the very functions the
planner simulated: live equals planned within float32); every companion received its K
snapshots; report.md shows the per-drone table.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.support.ports import free_base_port, free_port

pytestmark = pytest.mark.simulation  # ~25 s on the loaded 2-core machine

FLOAT32_M = 1e-5


def _run(out: Path, *extra: str) -> dict[str, Any]:
    cmd = [
        sys.executable,
        "-m",
        "simhost.cli",
        "mission",
        "--out",
        str(out),
        "--base-port",
        str(free_base_port(10)),
        "--zenoh-listen",
        f"tcp/127.0.0.1:{free_port()}",
        "--seed",
        "12",
        "--quiet",
        *extra,
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"mission failed:\n{proc.stdout}\n{proc.stderr}"
    return json.loads((out / "report.json").read_text())


def test_live_noisy_mission_reports_consistent_estimates_near_the_bound(tmp_path: Path) -> None:
    rep = _run(tmp_path, "--noise-deg", "0.5", "--snapshots", "2", "--rounds", "20")
    assert rep["complete"] and rep["config"]["noise_deg"] == 0.5
    assert rep["config"]["snapshots"] == 2
    crlb = rep["crlb"]
    assert crlb["sigma_deg"] == 0.5 and crlb["snapshots"] == 2
    bound = crlb["per_drone_rms_m"]
    assert bound[0] is None and bound[1] is None and all(b > 0 for b in bound[2:])
    est = rep["estimates"]
    receiver_rounds = sum(
        len([k for k in r["receivers"] if r["states"].get(str(k)) == "done"]) for r in rep["rounds"]
    )
    assert len(est) == receiver_rounds > 100
    nees = []
    for e in est:
        assert set(e) == {"round", "uav", "estimate_xy", "covariance_xy", "true_xy"}
        cov = np.asarray(e["covariance_xy"])
        assert cov.shape == (2, 2) and np.allclose(cov, cov.T)
        assert np.all(np.linalg.eigvalsh(cov) > 0)
        d = np.asarray(e["estimate_xy"]) - np.asarray(e["true_xy"])
        nees.append(float(d @ np.linalg.solve(cov, d)))
    assert 0.8 < float(np.mean(nees)) < 4.0  # ideal 2 (chi-square, 2 dof)
    assert 0.6 < float(np.mean(np.asarray(nees) <= 4.0)) <= 1.0  # ideal 86.5 % in 2 sigma
    final = rep["summary"]["final_max_error_m"]
    assert final <= 3.0 * crlb["worst_m"]
    assert final < 0.5 * 12.0  # Table 9 starts up to 12 m off
    assert rep["summary"]["max_live_vs_planned_m"] <= FLOAT32_M  # the plan's own prediction
    assert rep["plan"]["noise"]["snapshots"] == 2
    assert (
        rep["counters"]["sensor"]["snapshots_published"]
        == 2 * rep["counters"]["sensor"]["observations_published"]
    )
    md = (tmp_path / "report.md").read_text()
    assert "| UAV | final error (m) | reported 1σ (m) | CRLB (m) |" in md
    last = {e["uav"]: e for e in est}
    for d in rep["estimation"]["per_drone"][2:]:
        sigma = math.sqrt(np.trace(np.asarray(last[d["uav"]]["covariance_xy"])))
        assert d["reported_1sigma_m"] == pytest.approx(sigma)
