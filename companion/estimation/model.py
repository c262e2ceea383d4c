"""The measurement model's inputs: snapshots of body-frame bearings and beliefs about emitters.

A receiver whose vehicle-local origin sits at ``o`` (formation frame, unknown) takes snapshot s at
local position ``l_s`` (LOCAL_POSITION_NED as (east, north), known) and measures, for every emitter
j it hears, the body-frame bearing

    b_sj = direction(o + l_s -> e_j + d_j) - psi_s + n_sj,    n_sj ~ N(0, sigma^2) iid

``psi_s`` is the snapshot's unknown heading offset, ``e_j`` the position the receiver assumes for
emitter j (its desired place, or a broadcast estimate) and ``d_j`` the emitter's unknown offset
from it, which the receiver models as ``N(0, cov_j)`` (:class:`EmitterBelief`). FY00 and FY01 sit
at their desired places: ``cov = 0``. Angles are radians, positions metres, formation frame
(x east, y north; ``docs/frames.md``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.estimation.errors import InvalidSnapshot
from protocol.geometry import Formation

FloatArray = NDArray[np.float64]

NEVER_MOVED = -1
"""``EmitterBelief.epoch`` of a drone that has not moved since the start."""


def _finite_xy(name: str, value: ArrayLike) -> tuple[float, float]:
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidSnapshot(f"{name} must be two finite numbers", value=value) from exc
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise InvalidSnapshot(f"{name} must be two finite numbers", value=value)
    return float(a[0]), float(a[1])


@dataclass(frozen=True)
class Snapshot:
    """One instant's bearings: ``bearings_rad[i]`` to emitter ``emitters[i]``, taken at
    vehicle-local ``local_xy`` (east, north, metres from the vehicle's start).

    Build one with :meth:`of` from a mapping ``emitter -> bearing_rad``. Emitters are distinct,
    bearings finite (any real value; only differences within a snapshot matter).
    """

    local_xy: tuple[float, float]
    emitters: tuple[int, ...]
    bearings_rad: tuple[float, ...]

    def __post_init__(self) -> None:
        _finite_xy("Snapshot.local_xy", self.local_xy)
        if len(self.emitters) != len(self.bearings_rad):
            raise InvalidSnapshot(
                "Snapshot needs one bearing per emitter",
                emitters=self.emitters,
                bearings_rad=self.bearings_rad,
            )
        if len(set(self.emitters)) != len(self.emitters):
            raise InvalidSnapshot("Snapshot names an emitter twice", emitters=self.emitters)
        for j, b in zip(self.emitters, self.bearings_rad, strict=True):
            if isinstance(j, bool) or not isinstance(j, int | np.integer) or j < 0:
                raise InvalidSnapshot("emitter ids must be integers >= 0", emitter=j)
            if not math.isfinite(b):
                raise InvalidSnapshot("bearings must be finite", emitter=j, bearing_rad=b)

    @classmethod
    def of(cls, local_xy: ArrayLike, bearings_rad: Mapping[int, float]) -> Snapshot:
        """From a mapping ``emitter -> body-frame bearing (rad)``, sorted by emitter."""
        items = sorted((int(j), float(b)) for j, b in bearings_rad.items())
        return cls(
            local_xy=_finite_xy("local_xy", local_xy),
            emitters=tuple(j for j, _ in items),
            bearings_rad=tuple(b for _, b in items),
        )

    def without(self, emitter: int) -> Snapshot:
        """This snapshot with emitter ``emitter``'s bearing removed."""
        keep = [i for i, j in enumerate(self.emitters) if j != emitter]
        return Snapshot(
            self.local_xy,
            tuple(self.emitters[i] for i in keep),
            tuple(self.bearings_rad[i] for i in keep),
        )


@dataclass(frozen=True, eq=False)
class EmitterBelief:
    """Where a receiver assumes an emitter is: ``xy`` (formation frame) with the offset of the
    emitter's true position from it modelled as ``N(0, cov_m2)``.

    ``epoch`` the round at which the emitter last moved (:data:`NEVER_MOVED` before its first
    move): what a broadcast belief would be stamped with; the estimator does not need it.
    """

    xy: tuple[float, float]
    cov_m2: FloatArray = field(default_factory=lambda: np.zeros((2, 2)))
    epoch: int = NEVER_MOVED

    def __post_init__(self) -> None:
        object.__setattr__(self, "xy", _finite_xy("EmitterBelief.xy", self.xy))
        c = np.array(self.cov_m2, dtype=float)
        if c.shape != (2, 2) or not np.all(np.isfinite(c)):
            raise InvalidSnapshot("EmitterBelief.cov_m2 must be a finite 2x2", cov_m2=self.cov_m2)
        c = 0.5 * (c + c.T)
        if np.linalg.eigvalsh(c)[0] < -1e-12 * max(1.0, float(np.trace(c))):
            raise InvalidSnapshot("EmitterBelief.cov_m2 must be positive semidefinite", cov_m2=c)
        c.setflags(write=False)
        object.__setattr__(self, "cov_m2", c)

    @property
    def exact(self) -> bool:
        """True when the position is known exactly (FY00 and FY01)."""
        return not np.any(self.cov_m2)

    @property
    def xy_array(self) -> FloatArray:
        return np.array(self.xy)


def desired_beliefs(
    formation: Formation,
    emitters: tuple[int, ...] | range | list[int],
    cov_m2: Mapping[int, ArrayLike] | None = None,
    epochs: Mapping[int, int] | None = None,
) -> dict[int, EmitterBelief]:
    """Every emitter at its desired place (what the companion assumes), with the covariances
    ``cov_m2[j]`` (a 2x2, or a variance meaning ``variance * I``; default 0: exact) and epochs
    ``epochs[j]`` (default :data:`NEVER_MOVED`). FY00 and FY01 are always exact."""
    out: dict[int, EmitterBelief] = {}
    for j in emitters:
        k = formation.check_id(j)
        c: ArrayLike = 0.0
        if cov_m2 is not None and not formation.is_reference(k):
            c = cov_m2.get(k, 0.0)
        c_arr = np.asarray(c, dtype=float)
        if c_arr.ndim == 0:
            c_arr = float(c_arr) * np.eye(2)
        out[k] = EmitterBelief(
            tuple(formation.desired_xy(k)),
            c_arr,
            NEVER_MOVED if epochs is None else int(epochs.get(k, NEVER_MOVED)),
        )
    return out


def direction_and_gradient(p_xy: FloatArray, e_xy: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``direction_rad(p -> e)`` and its gradient with respect to p, shapes (...,) and (..., 2).

    d/dp atan2(e_y - p_y, e_x - p_x) = (d_y, -d_x) / |d|^2 with d = e - p.
    """
    d = np.asarray(e_xy, dtype=float) - np.asarray(p_xy, dtype=float)
    n2 = d[..., 0] ** 2 + d[..., 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.stack([d[..., 1] / n2, -d[..., 0] / n2], axis=-1)
    return np.arctan2(d[..., 1], d[..., 0]), g


@dataclass(frozen=True, eq=False)
class JointPrior:
    """A receiver's prior covariance of the errors of ``[o, d_j for j in offset_ids]`` (its
    origin and the offsets of this round's uncertain emitters), cross terms included
    (:meth:`companion.estimation.NetworkState.joint_prior`). ``cov`` (2 + 2m, 2 + 2m)."""

    offset_ids: tuple[int, ...]
    cov: FloatArray

    def __post_init__(self) -> None:
        n = 2 + 2 * len(self.offset_ids)
        c = np.asarray(self.cov, dtype=float)
        if c.shape != (n, n) or not np.all(np.isfinite(c)):
            raise InvalidSnapshot(
                f"JointPrior.cov must be a finite {n}x{n} for offsets {self.offset_ids}",
                shape=c.shape,
            )
        object.__setattr__(self, "cov", 0.5 * (c + c.T))
