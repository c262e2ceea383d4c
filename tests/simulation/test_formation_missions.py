"""Live missions on formations other than the paper's: ``circle:20:150`` (twenty companion
processes) and the 15-drone triangular lattice of ``docs/formations/triangle15.json``, each an
``emcon-simhost mission --formation SPEC`` child process with one real ``emcon-companion`` per
drone over the embedded Zenoh router and MAVLink TCP.

Checks: every round's live positions equal the planner's float32-transport prediction (within
float32 resolution); every announced receiver reports ``done``; the receivers of each round are
exactly the planner's (the lattice has emitter sets that cannot fix some drones: those are
announced as neither emitter nor receiver, get no observation and stay exactly where they were);
each companion was handed the formation's canonical spec; the report's formation record reads
back as the formation; ``report.md`` has the polar table on the circle only. Each mission is kept
to 12 rounds (about 15-40 s on 2 cores, depending on load). ``circle:50:200`` (marked slow, 30
rounds) converges to 1e-5 m with fifty companion processes.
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

from protocol.formation_spec import formation_from_record, formation_spec, parse_formation
from simhost.planner.encoding import gene_table
from tests.support.ports import free_base_port, free_port

pytestmark = pytest.mark.simulation

DOCS = Path(__file__).resolve().parents[2] / "docs" / "formations"
FLOAT32_M = 1e-5  # float32 resolution of positions near 100 m is about 7.6e-6 m
ROUNDS = 12


def _mission(out: Path, spec: str, *extra: str, rounds: int = ROUNDS) -> dict[str, Any]:
    n = parse_formation(spec).n_drones
    cmd = [
        sys.executable,
        "-m",
        "simhost.cli",
        "mission",
        "--formation",
        spec,
        "--rounds",
        str(rounds),
        "--out",
        str(out),
        "--base-port",
        str(free_base_port(n)),
        "--zenoh-listen",
        f"tcp/127.0.0.1:{free_port()}",
        # a bound no working round reaches (the conductor waits for every report, a
        # condition): 50 companions' round 2 outlasted the 10 s default at load 18
        "--round-timeout-s",
        "120",
        *extra,
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, (
        f"mission failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    )
    return json.loads((out / "report.json").read_text())


def _events(out: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


def _check_live_equals_plan(
    out: Path, rep: dict[str, Any], spec: str, rounds: int = ROUNDS
) -> None:
    f = parse_formation(spec)
    assert formation_from_record(rep["formation"]) == f
    assert rep["complete"] is True and rep["summary"]["late_reports"] == 0
    assert len(rep["rounds"]) == rounds
    table = gene_table(f)
    prev = np.asarray(rep["initial_xy"])
    for r in rep["rounds"]:
        assert r["max_live_vs_planned_m"] <= FLOAT32_M, r["round"]
        planned = np.nonzero(table.receivers([table.code_of(tuple(r["emitters"]))])[0])[0]
        assert r["receivers"] == planned.tolist(), r["round"]
        assert set(r["states"]) == {str(k) for k in planned}
        assert set(r["states"].values()) == {"done"}, r["states"]
        live = np.asarray(r["live_xy"])
        for k in r.get("held", []):  # idle: exactly where it was
            assert k not in r["receivers"] and k not in r["emitters"]
            assert np.array_equal(live[k], prev[k]), (r["round"], k)
        prev = live
    live, planned_final = rep["live_final_xy"], rep["planned_final_xy"]
    for (x, y), (px, py) in zip(live, planned_final, strict=True):
        assert math.hypot(x - px, y - py) <= FLOAT32_M
    spawned = [e for e in _events(out) if e["event"] == "companion_spawned"]
    assert sorted(e["uav"] for e in spawned) == list(range(f.n_drones))
    for e in spawned:
        cmd = e["cmd"]
        assert cmd[cmd.index("--formation") + 1] == formation_spec(f)


def test_circle20_mission_equals_its_plan(tmp_path: Path) -> None:
    spec = "circle:20:150"
    rep = _mission(tmp_path, spec, "--start", "random:0.1:2", "--seed", "2")
    _check_live_equals_plan(tmp_path, rep, spec)
    assert rep["summary"]["final_max_error_m"] < 1e-2  # 12 rounds from 15 m off
    assert rep["summary"]["final_max_radial_dev_m"] is not None
    md = (tmp_path / "report.md").read_text()
    assert "Table 11 style" in md and "| FY19 |" in md
    assert (tmp_path / "trajectories.png").stat().st_size > 1000


def test_triangle15_mission_equals_its_plan_with_held_receivers(tmp_path: Path) -> None:
    spec = str(DOCS / "triangle15.json")
    rep = _mission(tmp_path, spec, "--seed", "1")  # default start random:0.1:0
    _check_live_equals_plan(tmp_path, rep, spec)
    assert rep["config"]["start"] == "random:0.1:0"
    held = [(r["round"], k) for r in rep["rounds"] for k in r.get("held", [])]
    assert held, "seed 1's schedule holds receivers (degenerate emitter sets): the point here"
    assert rep["summary"]["final_max_error_m"] < 1e-4
    assert rep["summary"]["final_max_radial_dev_m"] is None  # polar figures: circles only
    md = (tmp_path / "report.md").read_text()
    assert "Table 11 style" not in md and "Table 12 style" in md and "| FY14 |" in md
    starts = [e for e in _events(tmp_path) if e["event"] == "round_start" and e.get("held")]
    assert [(e["round"], k) for e in starts for k in e["held"]] == held


@pytest.mark.slow
def test_fifty_drones_converge(tmp_path: Path) -> None:
    # 50 vehicles, 50 companion processes on 2 cores: 35 s at load average 20 (docs/deploy.md).
    # 30 rounds: the 20-round plan of this seed gives FY48 emitters 0, 1, 8, 49 in round 0, a
    # geometry whose fix is 3e26 m off (refused by --max-offset-m, held as planned, but not
    # "done" as this test asks of every receiver)
    spec = "circle:50:200"
    rep = _mission(tmp_path, spec, "--start", "random:0.1:2", "--seed", "2", rounds=30)
    _check_live_equals_plan(tmp_path, rep, spec, rounds=30)
    assert rep["summary"]["final_max_error_m"] <= 1e-5
    assert rep["rounds"][0]["max_error_m"] > 1.0  # it started well off
    pids = [e["pid"] for e in _events(tmp_path) if e["event"] == "companion_spawned"]
    assert len(pids) == 50 and not any(Path(f"/proc/{p}").exists() for p in pids)
