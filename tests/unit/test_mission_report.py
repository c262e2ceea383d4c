"""Report figures and tables from a synthetic report dict (known deviations)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from protocol.geometry import PAPER_FORMATION, polar_to_xy
from simhost import plots, report
from simhost.conductor import receivers_of, round_plans, score_identification
from simhost.sensor import SensorModel

pytestmark = pytest.mark.unit


def _report(live: np.ndarray) -> dict:
    desired = PAPER_FORMATION.all_desired_xy()
    rounds = [
        {
            "round": 0,
            "emitters": [0, 1],
            "receivers": list(range(2, 10)),
            "live_xy": live.tolist(),
            "planned_xy": live.tolist(),
            "max_live_vs_planned_m": 0.0,
            "max_error_m": report.max_distance_m(live, desired),
            "wall_s": 0.1,
            "late": [],
        }
    ]
    rep = {
        "run": "t",
        "formation": {"radius_m": 100.0, "n_circle": 9},
        "desired_xy": desired.tolist(),
        "initial_xy": (desired + 3.0 * (np.arange(10) >= 2)[:, None]).tolist(),
        "planned_final_xy": live.tolist(),
        "live_final_xy": live.tolist(),
        "rounds": rounds,
        "identifications": {"3": {"count": 2, "right": 2, "held_ambiguous_rounds": 1}},
    }
    rep["summary"] = report.summarise(rep)
    return rep


def test_summary_and_tables_show_known_deviations(tmp_path: Path) -> None:
    desired = PAPER_FORMATION.all_desired_xy()
    live = desired.copy()
    live[4] = polar_to_xy(100.0 + 2e-4, math.radians(120.0) + math.radians(1e-4))
    rep = _report(live)
    s = rep["summary"]
    assert s["final_max_radial_dev_m"] == pytest.approx(2e-4, rel=1e-6)
    assert s["final_max_angular_dev_deg"] == pytest.approx(1e-4, rel=1e-4)
    assert s["final_live_vs_planned_m"] == 0.0
    md = report.render_markdown(rep)
    fy04 = next(line for line in md.splitlines() if line.startswith("| FY04 | 100.000200"))
    assert "0.000200 ↑" in fy04 and "0.000100 ↑" in fy04
    assert "| FY03 | 2 | 2 | 1 |" in md
    report.write_json(rep, tmp_path / "r.json")
    plots.plot_trajectories(rep, tmp_path / "t.png")
    plots.plot_fitness(rep, tmp_path / "f.png")
    assert (tmp_path / "t.png").stat().st_size > 1000
    assert (tmp_path / "f.png").stat().st_size > 1000


def test_round_plans_add_fixed_emitters_and_receivers() -> None:
    plans = round_plans([(4,), (0, 1, 2, 9)], 10)
    assert plans[0].emitters == (0, 1, 4)
    assert plans[0].receivers == (2, 3, 5, 6, 7, 8, 9)
    assert plans[1].k_outer == 1 and receivers_of((0, 1, 2, 9), 10) == plans[1].receivers
    with pytest.raises(ValueError, match="outside"):
        round_plans([(12,)], 10)


def test_identification_scored_against_track_truth() -> None:
    tracks = SensorModel(seed=8).tracks(3, (0, 1, 4, 6))
    truth = {str(t): e for t, e in enumerate(tracks.emitters_by_track)}
    assert score_identification({"labels": truth}, tracks, hidden=(4, 6)) == (2, 2)
    swapped = dict(truth)
    t4, t6 = str(tracks.track_of(4)), str(tracks.track_of(6))
    swapped[t4], swapped[t6] = 6, 4
    assert score_identification({"labels": swapped}, tracks, hidden=(4, 6)) == (2, 0)
    assert score_identification({"ambiguous": True}, tracks, hidden=(4, 6)) == (0, 0)


def test_altitude_check_fails_a_mission_off_its_altitude() -> None:
    live = PAPER_FORMATION.all_desired_xy()
    rep = _report(live)
    assert rep["summary"]["altitude_ok"] is None  # no altitudes: nothing checked
    assert report.report_passed({**rep, "complete": True})
    rep["mission_altitude_m"] = 10.0
    alts = [10.0] * 10
    rep["rounds"][0]["live_alt_m"] = alts
    rep["rounds"].append(
        {**rep["rounds"][0], "round": 1, "live_alt_m": [*alts[:4], 9.95, *alts[5:]]}
    )
    s = report.summarise(rep)
    assert s["altitude_ok"] is True and s["max_altitude_error_m"] == pytest.approx(0.05)
    rep["rounds"].append(
        {**rep["rounds"][0], "round": 2, "live_alt_m": [*alts[:6], 4.2, *alts[7:]]}
    )
    s = report.summarise(rep)
    assert s["altitude_ok"] is False and s["max_altitude_error_m"] == pytest.approx(5.8)
    assert s["altitude_problem"] == (
        "wrong altitude: FY06 at 4.200 m after round 2, the mission altitude is 10 m "
        "(tolerance 0.1 m)"
    )
    rep["summary"] = s
    assert not report.report_passed({**rep, "complete": True})
    assert "altitude: FAILED" in report.render_markdown(rep)
    rep["altitude_exempt"] = {"6": 2}  # sent home by a fault from round 2 on
    s = report.summarise(rep)
    assert s["altitude_ok"] is True and s["max_altitude_error_m"] == pytest.approx(0.05)
    rep["altitude_exempt"] = {"6": 3}  # not yet in round 2
    assert report.summarise(rep)["altitude_ok"] is False
