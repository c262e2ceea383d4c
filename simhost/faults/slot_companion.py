"""What the two faults on one companion of a silent mission (``--start-late K@SLOT``,
``--miss-slot K@SLOT``) share: the ``K@SLOT`` option, the check that the mission starts its
companions, and the evidence that the mission still converged, silently, with each faulted
companion's missed slots (``summary.slots_missed``) as its fault says they must be."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from simhost.evidence import CONVERGED_M, silent_checks
from simhost.faults.base import Evidence, FaultSpecError, MissionSettings
from simhost.faults.spec import DroneRoundFault

if TYPE_CHECKING:
    from simhost.evidence import CaseRun


@dataclass
class SlotCompanionFault(DroneRoundFault):
    """A fault on companion ``uav`` at slot ``round`` of a silent mission. A subclass says what
    the fault does and, in :meth:`slot_checks`, what the report must show of its slots."""

    metavar: ClassVar[str] = "K@SLOT"
    timings: ClassVar[frozenset[str]] = frozenset({"slotted"})

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        super().check(n_drones, n_rounds, cfg)
        if not cfg.companions.spawn:
            raise FaultSpecError(f"{self.option} needs companions started by the mission")

    @classmethod
    def slot_checks(
        cls, k: int, r: int, gone: list[int], rep: dict[str, Any], checks: dict[str, bool]
    ) -> str:
        """Add the checks of companion ``k``'s missed slots ``gone`` (its fault at slot ``r``)
        to ``checks``; the evidence line."""
        raise NotImplementedError

    @classmethod
    def evaluate(cls, row: str, run: CaseRun, checks: dict[str, bool]) -> Evidence:
        rep = run.rep
        plan = rep.get("faults", {}).get("plan", {}).get(cls.plan_key, [])
        missed = rep.get("summary", {}).get("slots_missed", {})
        lines = []
        for f in plan:
            k, r = int(f["uav"]), int(f["round"])
            lines.append(cls.slot_checks(k, r, missed.get(str(k), []), rep, checks))
        final = rep.get("summary", {}).get("final_max_error_m")
        checks["the mission converged"] = final is not None and final <= CONVERGED_M
        half = silent_checks(rep, checks)
        return Evidence("; ".join(lines) + f"; final max error {final:.2e} m", len(plan), half)
