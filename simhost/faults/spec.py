"""Parsing and range checks shared by the fault options (``K@ROUND[:WORD]``), and
:class:`DroneRoundFault`, the base of the faults given as ``K@ROUND``."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, ClassVar, Self

from simhost.faults.base import Fault, FaultSpecError, MissionSettings

_AT = re.compile(r"^(\d+)@(\d+)(?::(\w+))?$")


def parse_at(option: str, text: str) -> tuple[int, int, str | None]:
    """``K@ROUND[:WORD]`` as (K, ROUND, WORD or None); FaultSpecError naming the option."""
    m = _AT.match(text.strip())
    if not m:
        raise FaultSpecError(f"{option}: expected K@ROUND[:WORD], got {text!r}")
    return int(m.group(1)), int(m.group(2)), m.group(3)


def check_drone_round(fault: Any, n_drones: int | None, n_rounds: int) -> None:
    """The fault's ``uav`` (unless ``n_drones`` is None) and ``round`` exist in the mission."""
    if n_drones is not None and not 0 <= fault.uav < n_drones:
        raise FaultSpecError(f"{fault}: drone {fault.uav} outside 0..{n_drones - 1}")
    if not 0 <= fault.round < n_rounds:
        raise FaultSpecError(f"{fault}: round {fault.round} outside 0..{n_rounds - 1}")


@dataclass
class DroneRoundFault(Fault):
    """A fault on drone ``uav`` at round (or slot) ``round``, given as ``K@ROUND`` (the
    :attr:`metavar` names it in errors): the parse and the check every such fault shares."""

    uav: int
    round: int

    metavar: ClassVar[str] = "K@ROUND"
    repeatable: ClassVar[bool] = True

    @classmethod
    def parse(cls, text: Any) -> Self:
        k, r, opt = parse_at(cls.option, str(text))
        if opt is not None:
            raise FaultSpecError(f"{cls.option}: expected {cls.metavar}, got {text!r}")
        return cls(k, r)

    def check(self, n_drones: int, n_rounds: int, cfg: MissionSettings) -> None:
        check_drone_round(self, n_drones, n_rounds)


def need_sitl(option: str, cfg: Any) -> None:
    """FaultSpecError unless the mission flies SITL vehicles."""
    if getattr(cfg.fleet, "sitl", None) is None:
        raise FaultSpecError(
            f"{option} acts on the autopilot's simulator: it needs --vehicles sitl or px4-sitl"
        )
