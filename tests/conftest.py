"""Shared fixtures and the suite's scheduling. Markers are registered strictly in pyproject.toml.

``make test`` runs on pytest-xdist workers (``-n 2 --dist loadgroup``); this file keeps that
correct and balanced:

* **Order**: the longest tests start first (``slow``), then ``simulation`` and ``integration``
  interleaved in proportion, then the rest, each in collection order: the short unit and
  contract tests fill the workers at the end instead of one worker finishing a live mission
  alone, and the integration tests, which mostly wait on simulated time and sockets (66 s of
  CPU in 292 s, measured), run beside the missions, which compute (905 s in 1805 s), instead of
  leaving a core idle for the last minutes of the run.
* **Shared fixtures stay shared**: a test that uses a module- (or wider) scoped fixture, e.g.
  a mission run once for several tests, is put in the ``xdist_group`` of that fixture, so the
  fixture runs once, on one worker. An explicit ``@pytest.mark.xdist_group(name)`` wins.
* **Exclusive tests**: ``@pytest.mark.exclusive`` is for tests that measure timing against a
  documented budget (silent missions at their minimum slot). As root the test runs at nice -10
  (its mission and companions inherit it) beside the others, which keeps the machine's CPU for
  it when it needs it, the way a drone's companion has a processor of its own, and never beside
  another exclusive test (a lock of their own). Otherwise it
  runs alone: no other test of the suite runs on another worker meanwhile (a shared/exclusive
  ``flock`` taken around each test's set-up, call and teardown), which cost the run 87 s of
  tests alone plus the wait for the other workers to drain before each (measured: about one
  core idle for the last four minutes). ``exclusive(alone=True)`` runs alone even as root (a
  probe slot just below the minimum erred at nice -10 beside the rest). Without xdist it does
  nothing.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from protocol.geometry import PAPER_FORMATION, Formation


@pytest.fixture
def formation() -> Formation:
    return PAPER_FORMATION


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20251106)


def _rank(item: pytest.Item) -> int:
    if item.get_closest_marker("slow"):
        return 0
    if item.get_closest_marker("simulation") or item.get_closest_marker("integration"):
        return 1
    return 2


def _order(items: list[pytest.Item]) -> list[pytest.Item]:
    """``_rank`` order; within rank 1 the simulation and integration tests interleaved, each
    kind at an even pace (its i-th of n at i / n), in collection order."""
    ranked = sorted(items, key=_rank)  # stable: collection order within each rank
    mid = [it for it in ranked if _rank(it) == 1]
    sim = [it for it in mid if it.get_closest_marker("simulation")]
    rest = [it for it in mid if not it.get_closest_marker("simulation")]
    paced = [((i + 0.5) / len(sim), 0, it) for i, it in enumerate(sim)]
    paced += [((i + 0.5) / len(rest), 1, it) for i, it in enumerate(rest)]
    mixed = [it for _, _, it in sorted(paced, key=lambda t: t[:2])]
    first = [it for it in ranked if _rank(it) == 0]
    return first + mixed + [it for it in ranked if _rank(it) == 2]


def _shared_fixture_group(item: pytest.Item) -> str | None:
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return None
    shared = []
    for name in info.names_closure:
        defs = info.name2fixturedefs.get(name)
        # the suite's own fixtures only (plugins' session fixtures such as tmp_path_factory
        # have no baseid)
        if defs and defs[-1].scope != "function" and defs[-1].baseid:
            shared.append(f"{defs[-1].baseid}::{name}")
    return min(shared) if shared else None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            group = _shared_fixture_group(item)
            if group is not None:
                item.add_marker(pytest.mark.xdist_group(group))
    items[:] = _order(items)


PRIORITY_NICE = -10  # an exclusive test's nice value as root


@contextlib.contextmanager
def _priority(nice: int) -> Iterator[None]:
    """This thread (the worker's main thread: the test and the processes it starts) at
    ``nice`` for the block, then back."""
    before = os.getpriority(os.PRIO_PROCESS, 0)
    os.setpriority(os.PRIO_PROCESS, 0, nice)
    try:
        yield
    finally:
        os.setpriority(os.PRIO_PROCESS, 0, before)


@contextlib.contextmanager
def _suite_lock(item: pytest.Item) -> Iterator[None]:
    """Shared for every test, exclusive for ``exclusive`` ones, across this run's workers.
    The gate (taken briefly by every test, held by an exclusive one while it waits) keeps a
    busy worker from starving an exclusive test."""
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        yield
        return
    base = Path(item.config._tmp_path_factory.getbasetemp()).parent  # type: ignore[attr-defined]
    marker = item.get_closest_marker("exclusive")
    exclusive = marker is not None
    alone = exclusive and bool(marker.kwargs.get("alone", False))
    if exclusive and os.geteuid() == 0 and not alone:
        # one timing test at a time (two at nice -10 starved each other: a silent probe mission
        # left its plan by 6.35 m beside the PX4 fleet), each ahead of the other tests
        with open(base / "suite.timing", "a+b") as timing:
            fcntl.flock(timing, fcntl.LOCK_EX)
            try:
                with _priority(PRIORITY_NICE):
                    yield
            finally:
                fcntl.flock(timing, fcntl.LOCK_UN)
        return
    with open(base / "suite.gate", "a+b") as gate, open(base / "suite.lock", "a+b") as lock:
        fcntl.flock(gate, fcntl.LOCK_EX)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        finally:
            fcntl.flock(gate, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@pytest.hookimpl(hookwrapper=True, tryfirst=True)  # outermost: waiting is not the test's time
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    with _suite_lock(item):
        yield
