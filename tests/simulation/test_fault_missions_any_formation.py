"""The fault campaign on a formation other than the paper's ten drones: ``circle:15:120``.

Drone numbers 12-14 exist only there: faults naming them are checked against the formation's
size (accepted here, refused with exit status 2 on the paper's formation, before anything
starts); the Zenoh fuzzer covers every one of the 15 bearings and status keys; the vehicle port of
each attacked or cut drone comes from ``protocol.ids.vehicle_port``. Each row is evaluated as in
``docs/reliability.md`` (no crash, no lost report, no move on bad input, live = plan).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from simhost.reliability import OBSERVATION_FAULTS, Case, run_case

pytestmark = pytest.mark.simulation

FORMATION = ("--formation", "circle:15:120", "--start", "random:0.1:1")
BASE = (*FORMATION, "--rounds", "8", "--seed", "3")


def _passed(case: Case, tmp_path: Path) -> dict:
    run = run_case(case, tmp_path / case.name)
    assert run.report is not None, f"no report: {run.returncode}\n{run.stderr[-3000:]}"
    failed = {r["row"]: [k for k, ok in r["checks"].items() if not ok] for r in run.rows}
    assert all(r["passed"] for r in run.rows), f"failed checks: {failed}\n{run.rows}"
    for r in run.rows:
        assert r["crashes"] == 0 and r["lost_reports"] == 0 and r["bad_moves"] == 0, r
    assert len(run.report["desired_xy"]) == case.n_drones == 15
    return run.report


def test_zenoh_and_mavlink_faults_on_fifteen_drones(tmp_path: Path) -> None:
    case = Case(
        "formation15-faults-s3",
        (
            *BASE,
            *("--fault-observations", OBSERVATION_FAULTS, "--fuzz-zenoh", "2"),
            *("--attack-mavlink", "14@5:malformed", "--cut-mavlink", "13@4"),
        ),
        ("observations", "zenoh_fuzz", "mavlink_malformed", "mavlink_cut"),
    )
    rep = _passed(case, tmp_path)
    inj = rep["faults"]["injected"]
    assert inj["fuzz_sent_bearings"] == 8 * 2 * 15  # rounds x per key x every drone's key
    assert {f"fuzz_sent_bearings_{k}" for k in range(15)} <= set(inj)
    assert inj["fuzz_sent_status"] == 8 * 2 * 15


def test_companion_fourteen_killed_for_good(tmp_path: Path) -> None:
    case = Case(
        "formation15-never-back-s3", (*BASE, "--kill-companion", "12@5"), ("kill_never_back",)
    )
    rep = _passed(case, tmp_path)
    assert rep["summary"]["companions_absent"] == [12]


@pytest.mark.parametrize(
    "fault",
    [
        ("--kill-companion", "12@5"),
        ("--cut-mavlink", "13@2"),
        ("--attack-mavlink", "14@1:malformed"),
    ],
)
def test_fault_on_a_drone_outside_the_formation_is_refused(
    fault: tuple[str, str], tmp_path: Path
) -> None:
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "simhost.cli", "mission", "--out", str(out), *fault],
        capture_output=True,
        text=True,
        timeout=60,
    )
    # on the paper's ten drones: refused before any router, vehicle or companion starts
    assert proc.returncode == 2, proc.stderr
    assert "outside 0..9" in proc.stderr and not out.exists()
