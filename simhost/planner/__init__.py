"""The GA-IADNS schedule planner (paper §5) and the mission simulator it scores schedules with."""

from simhost.planner.ga import GAConfig, round_robin_codes
from simhost.planner.mission import simulate_mission
from simhost.planner.plan import ALGORITHMS, PlanResult, plan
from simhost.planner.starts import InvalidStart, start_positions, table9_xy

__all__ = [
    "ALGORITHMS",
    "GAConfig",
    "InvalidStart",
    "PlanResult",
    "plan",
    "round_robin_codes",
    "simulate_mission",
    "start_positions",
    "table9_xy",
]
