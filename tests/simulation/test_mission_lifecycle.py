"""A whole live mission driven step by step through :class:`simhost.mission.Mission` in this
process (ten real companion processes), with observation faults and Zenoh fuzzing acting on the
sensor's and conductor's hook points: every round still ends where the plan says, the faults
were injected and counted, and the report carries the flat config and the fault plan."""

from __future__ import annotations

from pathlib import Path

import pytest

from simhost import faults
from simhost.evidence import FLOAT32_M
from simhost.mission import FaultsConfig, Mission, MissionConfig, NetworkConfig, PlanConfig
from simhost.ports import free_base_port, free_port

pytestmark = pytest.mark.simulation


def test_mission_steps_with_faults_on_the_hooks(tmp_path: Path) -> None:
    parsed = faults.parse_options(
        {"fault_observations": "loss=0.2,dup=0.2,stale=0.2,reorder=0.3", "fuzz_zenoh": 2}
    )
    cfg = MissionConfig(
        network=NetworkConfig(
            run="lifecycle",
            zenoh_listen=f"tcp/127.0.0.1:{free_port()}",
            base_port=free_base_port(10),
        ),
        faults=FaultsConfig(faults=parsed, seed=4),
        plan=PlanConfig(rounds=6, seed=4),
        out_dir=str(tmp_path),
    )
    lines: list[str] = []
    with Mission(cfg, lines.append) as m:
        assert m.plan is not None and len(m.plan.schedule) == 6
        assert m.companions is not None and len(m.companions.children) == 10
        m.wait_ready()
        results = m.run_rounds()
    assert all(p.poll() is not None for p in m.companions.children)  # torn down
    rep = m.report()
    assert len(results) == 6 and all(not r.late for r in results)
    assert all(r.max_live_vs_planned_m is not None for r in results)
    assert max(r.max_live_vs_planned_m or 0.0 for r in results) <= FLOAT32_M
    assert rep["complete"] is True and "round  6/6" in lines[-1]
    inj = rep["faults"]["injected"]
    assert inj["observations_lost"] > 0 and inj["announcements_reordered"] > 0
    assert inj["fuzz_sent_round"] == 2 * 6
    assert rep["counters"]["conductor"]["status_rejected"] == inj["fuzz_sent_status"] == 2 * 10 * 6
    assert rep["faults"]["plan"]["observations"]["loss"] == 0.2
    assert rep["faults"]["plan"]["fuzz_zenoh"] == 2 and rep["faults"]["plan"]["kills"] == []
    assert rep["config"]["fault_observations"] == "loss=0.2,dup=0.2,stale=0.2,reorder=0.3"
    assert rep["config"]["seed"] == 4 and rep["config"]["run"] == "lifecycle"
    assert list(rep["timings"]) == [
        "plan_s", "setup_s", "prepare_vehicles_s", "wait_companions_s", "rounds_s", "report_s",
        "total_s",
    ]  # fmt: skip
    assert (tmp_path / "report.json").exists() and (tmp_path / "report.md").exists()
