"""Seeded GA-IADNS plans (paper GA parameters) on formations other than the paper's circle.

Predict mode from ``random:0.1:<seed>`` (every drone but FY00, FY01 within 10 % of |FY01 - FY00|
of its place): the triangular lattice of 15, the 3x4 grid and ``circle:25:150`` end within 1e-6 m,
``circle:200:400`` within 1e-5 m. Held receivers (degenerate emitter sets) never move in their
round. Timing is in ``benchmarks/scale.py``, not here.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from companion.peje import SearchParams
from protocol.formation_spec import parse_formation
from protocol.geometry import Formation
from simhost.cli import main as simhost_main
from simhost.planner import InvalidStart, plan, simulate_mission, start_positions
from simhost.planner.encoding import gene_table

pytestmark = pytest.mark.simulation

DOCS = Path(__file__).resolve().parents[2] / "docs" / "formations"
TINY = ["-S", "4", "-G", "2", "--n-adj", "8", "--n-inter", "4"]


@pytest.mark.parametrize(
    ("spec", "seed"),
    [(str(DOCS / "triangle15.json"), 0), (str(DOCS / "grid3x4.json"), 1), ("circle:25:150", 2)],
    ids=["triangle15", "grid3x4", "circle:25:150"],
)
def test_seeded_predict_plans_end_within_a_micrometre(spec: str, seed: int) -> None:
    f = parse_formation(spec)
    start = start_positions(f"random:0.1:{seed}", f)
    res = plan(start, explore="predict", seed=seed, formation=f)
    assert res.max_error_m < 1e-6, res.max_error_per_round_m
    assert res.max_error_per_round_m[0] > 1.0  # it started well off
    # the mission the plan predicts is the simulator's, and held receivers stay put
    traj = simulate_mission(start, res.schedule, "predict", SearchParams(), f, False)
    assert np.array_equal(traj, res.positions_xy)
    table = gene_table(f)
    held = table.held_rows(table.codes(res.schedule))
    for r in range(len(res.schedule)):
        for k in np.nonzero(held[r])[0]:
            assert np.array_equal(traj[r + 1, k], traj[r, k])
    if not f.is_circle:
        assert res.max_radial_error_m is None and res.max_angular_error_deg is None


def test_circle_of_200_ends_within_10_micrometres() -> None:
    f = parse_formation("circle:200:400")
    res = plan(start_positions("random:0.1:0", f), explore="predict", seed=0, formation=f)
    assert res.max_error_m < 1e-5
    assert res.max_radial_error_m is not None and res.max_radial_error_m < 1e-5


def test_probe_plan_on_the_grid_reaches_the_search_resolution() -> None:
    f = parse_formation(str(DOCS / "grid3x4.json"))
    res = plan(start_positions("random:0.1:0", f), explore="probe", seed=0, formation=f)
    # ADNS ends on a grid of spacing 4 m * 0.5^9 * 0.8^29 = 1.2e-5 m (docs/peje.md)
    assert res.max_error_m < 1e-4 < res.max_error_per_round_m[0]


def test_plan_cli_formation_file_and_aliases(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "grid.json"
    args = ["plan", "--formation", str(DOCS / "grid3x4.json"), "--explore", "predict", *TINY]
    assert simhost_main([*args, "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["start"] == "random:0.1:0"  # the default start off the paper's circle
    assert parse_formation(json.dumps(d["formation"])) == parse_formation(
        str(DOCS / "grid3x4.json")
    )
    assert d["max_radial_error_m"] is None and d["max_angular_error_deg"] is None
    assert len(d["final_xy"]) == 12
    assert "radial" not in capsys.readouterr().out

    # --radius / --n-circle are circle:<n+1>:R
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    base = ["plan", "--explore", "predict", "--start", "random:0.1:3", *TINY]
    assert simhost_main([*base, "--radius", "150", "--n-circle", "24", "--json", str(a)]) == 0
    assert simhost_main([*base, "--formation", "circle:25:150", "--json", str(b)]) == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert da["formation"] == db["formation"] == {"radius_m": 150.0, "n_circle": 24}
    assert da["schedule"] == db["schedule"] and da["final_xy"] == db["final_xy"]


def test_plan_cli_refuses_bad_formations_naming_the_entry(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"desired_xy": [[0, 0], [20, 0], [40, 0], [40, 0.0], [10, 17]]}')
    assert simhost_main(["plan", "--formation", str(bad), *TINY]) == 2
    err = capsys.readouterr().err
    assert "desired_xy[3]" in err and "duplicates desired_xy[2]" in err and str(bad) in err
    assert simhost_main(["plan", "--formation", "circle:4:100", *TINY]) == 2
    assert "N" in capsys.readouterr().err
    grid = str(DOCS / "grid3x4.json")
    assert simhost_main(["plan", "--formation", grid, "--start", "table9", *TINY]) == 2
    assert "table9" in capsys.readouterr().err
    both = ["plan", "--formation", "circle:10:100", "--radius", "100", *TINY]
    assert simhost_main(both) == 2
    assert "not both" in capsys.readouterr().err


def test_random_start_scales_with_the_reference_baseline() -> None:
    f = Formation.from_points([[0, 0], [50, 0], [0, 50], [50, 50], [25, 80]])
    start = start_positions("random:0.2:4", f)
    d = np.hypot(*(start - f.all_desired_xy()).T)
    assert d[0] == d[1] == 0.0 and np.all(d[2:] <= 0.2 * 50.0) and np.all(d[2:] > 0)


def test_start_files_name_the_entry(tmp_path: Path) -> None:
    f = parse_formation(str(DOCS / "v11.json"))
    good = f.all_desired_xy().tolist()
    s = tmp_path / "start.json"
    s.write_text(json.dumps({"start_xy": good}))
    assert np.array_equal(start_positions(str(s), f), f.all_desired_xy())
    assert np.array_equal(start_positions(json.dumps({"xy": good}), f), f.all_desired_xy())
    bad = [*good[:3], [1.0, "x"], *good[4:]]
    with pytest.raises(InvalidStart, match=r"xy\[3\]") as info:
        start_positions(json.dumps({"xy": bad}), f)
    assert info.value.entry == "xy[3]"
    with pytest.raises(InvalidStart, match="11 rows"):
        start_positions(json.dumps({"xy": good[:10]}), f)
    with pytest.raises(InvalidStart, match="malformed JSON"):
        start_positions('{"xy": [', f)
    with pytest.raises(InvalidStart, match="circle:10:100 only"):
        start_positions("table9", f)
