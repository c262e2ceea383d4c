"""Rounds of a live mission as data: who emits, who receives, who is held, what came of it.

Pure records and helpers the conductor (:mod:`simhost.conductor`) and the silent slot clock
(:mod:`simhost.silent`) share: :class:`RoundPlan` (one round of the schedule with its planned
positions), :func:`round_plans`, :func:`receivers_of`, :func:`held_receivers` (receivers the
planner idles for a degenerate emitter set, ``protocol.conditioning``), the identification
score, :class:`RoundResult` (one round's outcome) with its distance figure
(:func:`max_distance_m`) and :func:`run_parallel` (the vehicle
preparation's thread fan-out). No sockets: testable on their own.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from protocol.geometry import Formation
from protocol.messages import CompanionStatus
from simhost.sensor import RoundTracks


def max_distance_m(a: ArrayLike, b: ArrayLike) -> float:
    """Largest per-drone distance between two position sets of shape (n, 2)."""
    pa = np.asarray(a, dtype=float)
    pb = np.asarray(b, dtype=float)
    if pa.shape != pb.shape:
        raise ValueError(f"position sets differ in shape: {pa.shape} vs {pb.shape}")
    return float(np.max(np.hypot(*(pa - pb).T))) if len(pa) else 0.0


def receivers_of(emitters: Iterable[int], n_drones: int) -> tuple[int, ...]:
    """Every drone that does not emit (FY00 and FY01 always emit)."""
    em = set(emitters)
    return tuple(k for k in range(n_drones) if k not in em)


@dataclass(frozen=True)
class RoundPlan:
    """One round to execute: emitters (with 0 and 1), receivers, step index, prediction.

    ``held``: drones that neither emit nor receive because the round's emitter set cannot fix
    them (the planner's :meth:`~simhost.planner.encoding.GeneTable.held_rows`); they are not
    announced as receivers, get no observation and stay idle, exactly as the plan holds them."""

    round: int
    emitters: tuple[int, ...]
    receivers: tuple[int, ...]
    k_outer: int
    predicted_xy: np.ndarray | None = None
    held: tuple[int, ...] = ()


def held_receivers(emitters: Sequence[int], formation: Formation) -> tuple[int, ...]:
    """Drones the planner holds in a round of ``emitters`` (a degenerate fix, at most two
    emitters besides FY00 and FY01); () for emitter sets the gene table does not know."""
    from simhost.planner.encoding import gene_table

    table = gene_table(formation)
    try:
        code = table.code_of(tuple(emitters))
    except ValueError:
        return ()
    return tuple(int(k) for k in np.nonzero(table.held_rows([code])[0])[0])


def round_plans(
    schedule: Sequence[Sequence[int]],
    n_drones: int,
    predicted_xy: Sequence[np.ndarray] | None = None,
    formation: Formation | None = None,
) -> list[RoundPlan]:
    """Turn a schedule (the emitters of each round) into round plans.

    ``schedule[r]`` lists round r's emitters; FY00 and FY01 are added when missing. ``predicted_xy``
    (optional) holds the planner's positions after each round, shape (n_drones, 2) each. With
    ``formation`` the receivers the planner holds for a degenerate fix are left out
    (:func:`held_receivers`, ``RoundPlan.held``), so the live round is the planned one.
    """
    if predicted_xy is not None and len(predicted_xy) != len(schedule):
        raise ValueError(f"prediction has {len(predicted_xy)} rounds, the schedule {len(schedule)}")
    if formation is not None and formation.n_drones != n_drones:
        raise ValueError(f"formation has {formation.n_drones} drones, not {n_drones}")
    plans = []
    for r, picks in enumerate(schedule):
        em = tuple(sorted({0, 1, *(int(e) for e in picks)}))
        if any(not 0 <= e < n_drones for e in em):
            raise ValueError(f"round {r}: emitters {em} outside 0..{n_drones - 1}")
        pred = None if predicted_xy is None else np.asarray(predicted_xy[r], dtype=float)
        held = () if formation is None else held_receivers(em, formation)
        recv = tuple(k for k in receivers_of(em, n_drones) if k not in held)
        plans.append(RoundPlan(r, em, recv, r, pred, held))
    return plans


def identification_labels(ident: Mapping[str, Any] | None) -> dict[int, int]:
    """Track -> emitter labels a companion reported (``identification["labels"]`` or the dict
    itself when its keys are track numbers); unknown shapes give an empty dict."""
    if not ident:
        return {}
    raw = ident.get("labels", ident.get("tracks", ident))
    out: dict[int, int] = {}
    if isinstance(raw, Mapping):
        for t, e in raw.items():
            if str(t).isdigit() and isinstance(e, int) and not isinstance(e, bool):
                out[int(t)] = e
    return out


def score_identification(
    ident: Mapping[str, Any] | None, tracks: RoundTracks, hidden: Iterable[int]
) -> tuple[int, int]:
    """(labels made for hidden emitters, how many right) against the sensor's track truth."""
    hidden_set = set(hidden)
    made = right = 0
    for track, emitter in identification_labels(ident).items():
        if not 0 <= track < len(tracks.emitters_by_track):
            made += 1
            continue
        truth = tracks.emitters_by_track[track]
        if truth not in hidden_set:
            continue
        made += 1
        right += int(truth == emitter)
    return made, right


def run_parallel(
    fn: Callable[[int, Any], None], items: Sequence[tuple[int, Any]], max_workers: int
) -> None:
    """``fn(k, item)`` for every ``(k, item)`` on up to ``max_workers`` threads; waits for all,
    then raises the exception of the first failed ``k`` in ``items`` order (if any)."""
    from concurrent.futures import ThreadPoolExecutor

    if not items:
        return
    with ThreadPoolExecutor(min(max_workers, len(items)), thread_name_prefix="prepare") as pool:
        futures = [pool.submit(fn, k, item) for k, item in items]
    for fut in futures:
        exc = fut.exception()
        if exc is not None:
            raise exc


@dataclass
class RoundResult:
    round: int
    emitters: tuple[int, ...]
    receivers: tuple[int, ...]
    reports: dict[int, CompanionStatus]
    late: list[int]
    live_xy: np.ndarray
    wall_s: float
    max_live_vs_planned_m: float | None
    max_error_m: float
    published: list[int] = field(default_factory=list)
    absent: list[int] = field(default_factory=list)  # not alive at the start, no report
    resends: int = 0
    # silent missions (simhost.silent): drones without a report of the slot, drones that ended
    # the slot neither where it began nor at their reported target, the positions at its start
    missed: list[int] = field(default_factory=list)
    half_moved: list[int] = field(default_factory=list)
    start_xy: np.ndarray | None = None
    held: list[int] = field(default_factory=list)  # idle: the emitter set cannot fix them
    live_alt_m: np.ndarray | None = None  # every vehicle's altitude above its start at the end
