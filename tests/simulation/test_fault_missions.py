"""The fast half of the reliability campaign (``scripts/reliability_campaign.py --quick``): four
live predict missions with faults and bad input, each row checked as in ``docs/reliability.md``.

* zenoh-faults: observations lost (10 %), duplicated, delayed, stale replays, announcements
  reordered; malformed Zenoh payloads on every key; malformed MAVLink from a third process; a
  flight-controller link cut.
* signing: unsigned, wrongly signed and replayed setpoints from a third process; malformed input
  under signing; a link cut with signed reconnection.
* restarts: a companion SIGKILLed and restarted; the Zenoh router process SIGKILLed and restarted.
* never-back: a companion SIGKILLed for good.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from simhost.reliability import Case, actions_per_round, quick_cases, run_case

pytestmark = pytest.mark.simulation

CASES = {c.name.rsplit("-s", 1)[0]: c for c in quick_cases(3)}


def _run(case: Case, tmp_path: Path) -> dict:
    run = run_case(case, tmp_path / case.name)
    assert run.report is not None, f"no report: {run.returncode}\n{run.stderr[-3000:]}"
    failed = {r["row"]: [k for k, ok in r["checks"].items() if not ok] for r in run.rows}
    assert all(r["passed"] for r in run.rows), f"failed checks: {failed}\n{run.rows}"
    for r in run.rows:
        assert r["crashes"] == 0 and r["lost_reports"] == 0 and r["bad_moves"] == 0, r
    return {"run": run, "rows": {r["row"]: r for r in run.rows}}


def test_zenoh_faults_and_bad_input_change_nothing(tmp_path: Path) -> None:
    res = _run(CASES["zenoh-faults"], tmp_path)
    rep = res["run"].report
    inj = rep["faults"]["injected"]
    assert inj["observations_lost"] > 0 and inj["observations_stale_replayed"] > 0
    assert rep["summary"]["resends"] > 0  # lost observations were re-sent, not waited out
    # every drone acted at most once per round, and exactly as planned
    assert max(actions_per_round(res["run"].out).values()) == 1
    assert rep["summary"]["final_live_vs_planned_m"] <= 1e-5
    cut = next(e for e in rep["faults"]["events"] if e["fault"] == "cut_mavlink")
    assert cut["setpoint_stream_resumed"] and cut["resumed_after_s"] < 5


def test_signing_rejects_forged_setpoints(tmp_path: Path) -> None:
    res = _run(CASES["signing"], tmp_path)
    forged = next(
        e
        for e in res["run"].report["faults"]["events"]
        if e["fault"] == "attack_mavlink" and e["kind"] == "forged"
    )
    assert forged["sent"]["unsigned"] and forged["sent"]["wrong_key"] and forged["sent"]["replay"]
    assert forged["counted"]["unsigned_rejected"] == forged["sent"]["unsigned"]
    assert forged["counted"]["bad_signature"] == forged["sent"]["wrong_key"]
    assert forged["counted"]["replay_rejected"] == forged["sent"]["replay"]
    assert forged["moved_m"] == 0.0 and forged["target_unchanged"]


def test_companion_and_router_restarts(tmp_path: Path) -> None:
    res = _run(CASES["restarts"], tmp_path)
    rep = res["run"].report
    assert rep["summary"]["final_max_error_m"] <= rep["summary"]["planned_final_max_error_m"] + 1e-5
    assert rep["summary"]["companions_absent"] == [3]  # only in the round it was dead
    assert [r["round"] for r in rep["rounds"] if r["absent"]] == [5]


def test_companion_that_never_comes_back_is_reported(tmp_path: Path) -> None:
    res = _run(CASES["never-back"], tmp_path)
    rep = res["run"].report
    assert rep["complete"] is True
    assert rep["summary"]["companions_absent"] == [6]
    assert all(6 in r["absent"] for r in rep["rounds"] if r["round"] >= 5 and 6 in r["receivers"])
