"""A companion's :class:`CompanionStatus` (its state, target, estimates, counters)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from protocol.errors import ProtocolError
from protocol.keys import MAX_UAV_ID
from protocol.messages.values import (
    MAX_ABS_COVARIANCE_M2,
    MAX_ABS_TARGET_M,
    MAX_ABS_TIME_S,
    MAX_COUNTERS,
    MAX_ROUND,
    ROUND_REPORT_STATES,
    STATES,
    _float,
    _int,
    _json_value,
    _text,
    _vec,
)


@dataclass(frozen=True)
class CompanionStatus:
    """Companion ``uav``'s report. ``round`` is the last round it acted on (-1 before any),
    ``seq`` counts its status messages, ``target_ned`` the target it streams (local NED, m),
    ``position_estimate_xy`` its trilaterated position (formation frame, m),
    ``error_estimate_m`` its estimated distance to its desired place, ``identification`` how
    it labelled the round's emitters, ``probes`` probes taken this round, ``counters`` its
    rejection/refusal counts, ``last_error`` the last problem seen, ``detail`` a short
    human-readable reason for the state (e.g. why it is waiting).

    ``estimate_xy`` / ``covariance_xy`` (companions running the fused estimator,
    ``--noise-deg`` > 0): the estimate of its formation-frame position during the round and its
    2x2 covariance (m^2, row-major ``[[xx, xy], [yx, yy]]``, symmetric, positive semi-definite);
    None when there is none, and then left out of the JSON (old decoders keep working)."""

    TYPE: ClassVar[str] = "CompanionStatus"
    uav: int
    round: int
    state: str
    seq: int
    target_ned: tuple[float, float, float] | None = None
    position_estimate_xy: tuple[float, float] | None = None
    error_estimate_m: float | None = None
    identification: dict[str, Any] | None = None
    probes: int = 0
    counters: dict[str, int] = field(default_factory=dict)
    last_error: str | None = None
    detail: str | None = None
    t_s: float = 0.0
    estimate_xy: tuple[float, float] | None = None
    covariance_xy: tuple[tuple[float, float], tuple[float, float]] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "uav", _int("uav", self.uav, 0, MAX_UAV_ID))
        object.__setattr__(self, "round", _int("round", self.round, -1, MAX_ROUND))
        if self.state not in STATES:
            raise ProtocolError("state", f"must be one of {STATES}", self.state)
        object.__setattr__(self, "seq", _int("seq", self.seq, 0, 2**63 - 1))
        if self.target_ned is not None:
            v = _vec("target_ned", self.target_ned, 3, MAX_ABS_TARGET_M)
            object.__setattr__(self, "target_ned", v)
        if self.position_estimate_xy is not None:
            v = _vec("position_estimate_xy", self.position_estimate_xy, 2, MAX_ABS_TARGET_M)
            object.__setattr__(self, "position_estimate_xy", v)
        if self.error_estimate_m is not None:
            e = _float("error_estimate_m", self.error_estimate_m, 0.0, MAX_ABS_TARGET_M)
            object.__setattr__(self, "error_estimate_m", e)
        if self.identification is not None:
            if not isinstance(self.identification, dict):
                raise ProtocolError(
                    "identification", "must be an object or null", self.identification
                )
            ident = _json_value("identification", self.identification, 1)
            object.__setattr__(self, "identification", ident)
        object.__setattr__(self, "probes", _int("probes", self.probes, 0, 2**31 - 1))
        c = self.counters
        if not isinstance(c, dict):
            raise ProtocolError("counters", "must be an object of integers", c)
        if len(c) > MAX_COUNTERS:
            raise ProtocolError("counters", f"more than {MAX_COUNTERS} entries", len(c))
        out: dict[str, int] = {}
        for key, val in c.items():
            if not isinstance(key, str) or not 0 < len(key) <= 64:
                raise ProtocolError("counters", "keys must be strings of 1..64 characters", key)
            out[key] = _int(f"counters.{key}", val, 0, 2**63 - 1)
        object.__setattr__(self, "counters", out)
        if self.last_error is not None:
            object.__setattr__(self, "last_error", _text("last_error", self.last_error))
        if self.detail is not None:
            object.__setattr__(self, "detail", _text("detail", self.detail))
        object.__setattr__(self, "t_s", _float("t_s", self.t_s, -MAX_ABS_TIME_S, MAX_ABS_TIME_S))
        if self.estimate_xy is not None:
            v = _vec("estimate_xy", self.estimate_xy, 2, MAX_ABS_TARGET_M)
            object.__setattr__(self, "estimate_xy", v)
        if self.covariance_xy is not None:
            object.__setattr__(self, "covariance_xy", _covariance(self.covariance_xy))
        elif self.estimate_xy is not None:
            raise ProtocolError("covariance_xy", "an estimate_xy needs its covariance", None)

    def check_ids(self, n_drones: int) -> None:
        if self.uav >= n_drones:
            raise ProtocolError("uav", f"not a drone of a {n_drones}-drone formation", self.uav)

    @property
    def is_round_report(self) -> bool:
        """True when this status reports its round (done, held_*, emitting)."""
        return self.state in ROUND_REPORT_STATES


def _covariance(v: object) -> tuple[tuple[float, float], tuple[float, float]]:
    """A 2x2 covariance: two rows of two finite numbers, symmetric (to 1e-9 relative), with a
    non-negative diagonal and determinant (to rounding)."""
    name = "covariance_xy"
    if isinstance(v, str | bytes) or not isinstance(v, tuple | list) or len(v) != 2:
        raise ProtocolError(name, "must be a list of 2 rows", v)
    rows = tuple(_vec(f"{name}[{i}]", r, 2, MAX_ABS_COVARIANCE_M2) for i, r in enumerate(v))
    (a, b), (c, d) = rows
    scale = max(abs(a), abs(d), abs(b), abs(c), 1e-300)
    if abs(b - c) > 1e-9 * scale:
        raise ProtocolError(name, "must be symmetric", rows)
    if a < 0 or d < 0 or a * d - b * c < -1e-9 * scale * scale:
        raise ProtocolError(name, "must be positive semi-definite", rows)
    return ((rows[0][0], rows[0][1]), (rows[1][0], rows[1][1]))
