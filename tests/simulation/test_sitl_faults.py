"""The faults on real ArduCopter SITL, all in one mission (one fleet for the suite's budget):
wind, a GPS glitch, a GPS loss, a companion killed for good, RTL from the ground station. Each
is a reliability row (``simhost.reliability.sitl_combined_case``); every row's checks must pass
and no ArduCopter process may be left. The separate missions of docs/reliability.md's SITL
table: ``scripts/reliability_campaign.py --sitl BINARY``."""

from __future__ import annotations

from pathlib import Path

import pytest

from simhost.reliability import run_case, sitl_combined_case
from tests.support.sitl import assert_none_left, report_pids, sitl_binary

pytestmark = [pytest.mark.simulation, pytest.mark.slow]


@pytest.mark.timeout(320)
def test_every_sitl_fault_is_a_passing_row(tmp_path: Path) -> None:
    binary = sitl_binary()
    run = run_case(sitl_combined_case(str(binary)), tmp_path / "m")
    assert run.report is not None, run.stderr[-2000:]
    assert_none_left(report_pids(run.report), binary)
    failed = {r["row"]: [k for k, ok in r["checks"].items() if not ok] for r in run.rows}
    assert all(not v for v in failed.values()), (failed, [r["happened"] for r in run.rows])
