"""Explore modes: the registry, each mode's live round against its simulated round, and a toy
third mode that the companion side and the planner pick up from one registry entry.

The live rounds run with :class:`GeometryIO`, a pure :class:`companion.explore.RoundIO` that
measures each candidate with exact geometry (the daemon's own RoundIO goes over MAVLink and
Zenoh; tests/integration/test_companion_daemon.py runs it).
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from companion import cli as companion_cli
from companion.daemon import CompanionConfig
from companion.explore import (
    DEFAULT_MISSION_EXPLORE,
    DEFAULT_PLAN_EXPLORE,
    EXPLORE_MODES,
    NO_ESTIMATE,
    Estimate,
    ExploreMode,
    LiveOutcome,
    LiveRound,
    ReceiverBatch,
    RoundIO,
    UnknownExploreMode,
    explore_mode_names,
    get_explore_mode,
    make_registry,
)
from companion.peje import SearchParams, measure_alpha
from companion.perceive import Labelled, label
from protocol.errors import ProtocolError
from protocol.geometry import PAPER_FORMATION, direction_rad, wrap_2pi
from protocol.messages import (
    Bearing,
    BearingObservation,
    RoundAnnouncement,
    check_explore_name,
)
from simhost import mission_cli
from simhost.planner import cli as plan_cli
from simhost.planner import plan, simulate_mission, table9_xy

pytestmark = pytest.mark.unit
F = PAPER_FORMATION
SMALL = SearchParams(n_inter=3, n_adj=4)


class HoldMode(ExploreMode):
    """A toy mode: never moves (live: the start point; simulated: where it is)."""

    name = "hold"
    default_resend_after_s = 2.5
    default_objective = "final"

    def live_round(self, rnd: LiveRound, io: RoundIO) -> LiveOutcome:
        return LiveOutcome(rnd.start_local_xy)

    def simulate_round(self, batch: ReceiverBatch) -> np.ndarray:
        return batch.local_xy.copy()


class GeometryIO:
    """RoundIO of one receiver whose vehicle sits exactly at each candidate; emitters fixed."""

    def __init__(self, origin_xy: np.ndarray, fy00_xy: np.ndarray, emitters_xy: np.ndarray):
        self.origin = origin_xy
        self.fy00 = fy00_xy
        self.emitters = emitters_xy
        self.visited: list[np.ndarray] = []
        self.progress_calls: list[tuple[str, Estimate]] = []

    def measure_at(self, candidates_local_xy: np.ndarray) -> np.ndarray:
        c = np.asarray(candidates_local_xy, dtype=float)
        self.visited.append(c.copy())
        return measure_alpha(self.origin + c, self.fy00, self.emitters)

    def progress(self, detail: str, estimate: Estimate) -> None:
        self.progress_calls.append((detail, estimate))


def observe(start: np.ndarray, k: int, emitters: tuple[int, ...], offset_rad: float) -> Labelled:
    """Receiver k's labelled observation of ``emitters`` at their positions in ``start``."""
    bs = tuple(
        Bearing(t, e, float(wrap_2pi(direction_rad(start[k], start[e]) - offset_rad)))
        for t, e in enumerate(emitters)
    )
    obs = BearingObservation(k, 0, 0, 0.0, bs)
    ann = RoundAnnouncement("u", 0, emitters, (k,), DEFAULT_MISSION_EXPLORE, 0, 5.0)
    return label(obs, ann, k, F)


def live_vs_simulated(mode: ExploreMode, k: int, emitters: tuple[int, ...]):
    start = table9_xy()
    lab = observe(start, k, emitters, offset_rad=1.234)
    rnd = LiveRound(k, 0, 0, (0.0, 0.0), lab, F, SMALL)
    io = GeometryIO(start[k], start[0], start[list(lab.emitters)])
    outcome = mode.live_round(rnd, io)
    traj = simulate_mission(start, [emitters], mode, SMALL, F, True)
    return start, rnd, io, outcome, traj


# ------------------------------------------------------------------------------ registry


def test_registry_names_defaults_and_lookup() -> None:
    assert explore_mode_names() == ("probe", "predict")
    assert DEFAULT_PLAN_EXPLORE == "probe" and DEFAULT_MISSION_EXPLORE == "predict"
    probe, predict = EXPLORE_MODES["probe"], EXPLORE_MODES["predict"]
    assert (probe.default_resend_after_s, predict.default_resend_after_s) == (5.0, 1.0)
    assert (probe.default_objective, predict.default_objective) == ("final", "trajectory")
    assert probe.uses_search_step and not predict.uses_search_step
    for name, mode in EXPLORE_MODES.items():
        assert mode.name == name and check_explore_name(name) == name
        assert get_explore_mode(name) is mode and get_explore_mode(mode) is mode
    with pytest.raises(UnknownExploreMode) as info:
        get_explore_mode("hold")
    assert isinstance(info.value, ValueError)
    assert "'hold'" in str(info.value) and "probe, predict" in str(info.value)
    assert info.value.known == ("probe", "predict")


def test_make_registry_rejects_bad_names_duplicates_and_defaults() -> None:
    class Bad(HoldMode):
        name = "Hold!"

    class Slow(HoldMode):
        name = "slow"
        default_resend_after_s = math.nan

    with pytest.raises(ValueError, match="lowercase identifier"):
        make_registry([Bad()])
    with pytest.raises(ValueError, match="twice"):
        make_registry([HoldMode(), HoldMode()])
    with pytest.raises(ValueError, match="default_resend_after_s"):
        make_registry([Slow()])
    with pytest.raises(ProtocolError):
        check_explore_name("hold still")


def test_slot_work_is_measured_or_none() -> None:
    """A mode's round work in a silent slot: measured for the built-in modes, None (an explicit
    --slot-s needed) for a mode that never was; a bad figure is refused."""
    assert EXPLORE_MODES["predict"].slot_work_s == 0.4
    assert EXPLORE_MODES["probe"].slot_work_s == 3.4
    assert HoldMode.slot_work_s is None and make_registry([HoldMode()])["hold"] is not None

    class Unmeasurable(HoldMode):
        name = "unmeasurable"
        slot_work_s = -1.0

    with pytest.raises(ValueError, match="slot_work_s"):
        make_registry([Unmeasurable()])


# ------------------------------------------------------------------------------ the two modes


@pytest.mark.parametrize(("k", "emitters"), [(4, (0, 1, 3, 7)), (8, (0, 1, 2)), (5, (0, 1))])
def test_live_probe_round_equals_the_simulated_one(k: int, emitters: tuple[int, ...]) -> None:
    start, rnd, io, outcome, traj = live_vs_simulated(EXPLORE_MODES["probe"], k, emitters)
    m = (SMALL.w + 1) * (SMALL.h + 1)
    assert outcome.probes == SMALL.n_inter * m
    assert [v.shape for v in io.visited] == [(m, 2)] * SMALL.n_inter
    assert len(io.progress_calls) == 1 and io.progress_calls[0][0] == "probing"
    assert io.progress_calls[0][1] == outcome.estimate
    assert (outcome.estimate.position_xy is None) == (len(emitters) == 2)
    t = np.array(outcome.target_local_xy)
    assert np.array_equal(t.astype(np.float32).astype(float), t)  # float32-exact
    assert np.allclose(start[k] + t, traj[1, k], atol=1e-12, rtol=0)
    assert np.hypot(*t) > 0  # it moved
    assert EXPLORE_MODES["probe"].estimate_after_send(rnd, outcome) == outcome.estimate


# The live angles carry a body offset, the simulation's are exact: they differ by up to 9e-16 rad
# here. With one angle the fix is ill-conditioned: that difference moves the target by 5e-5 m.
@pytest.mark.parametrize(
    ("k", "emitters", "atol_m"),
    [(4, (0, 1, 3, 7), 1e-5), (8, (0, 1, 2), 1e-5), (5, (0, 1), 1e-3)],
)
def test_live_predict_round_equals_the_simulated_one(
    k: int, emitters: tuple[int, ...], atol_m: float
) -> None:
    mode = EXPLORE_MODES["predict"]
    start, rnd, io, outcome, traj = live_vs_simulated(mode, k, emitters)
    assert outcome.probes == 0 and io.visited == [] and io.progress_calls == []
    t = np.array(outcome.target_local_xy)
    assert np.array_equal(t.astype(np.float32).astype(float), t)
    assert np.hypot(*t) > 1e-2  # it moved
    assert np.allclose(start[k] + t, traj[1, k], atol=atol_m, rtol=0)
    assert outcome.estimate.position_xy is not None
    after = mode.estimate_after_send(rnd, outcome)
    if len(emitters) == 2:  # one angle: no fix, the move's own estimate stays
        assert after == outcome.estimate
    else:
        assert after.position_xy is not None and after.error_m is not None
        assert after.error_m == pytest.approx(
            math.dist(after.position_xy, F.desired_xy(k)), abs=1e-9
        )


# ------------------------------------------------------------------------------ a third mode


def test_a_third_mode_in_a_registry_copy_is_picked_up_live_and_simulated() -> None:
    modes = {**EXPLORE_MODES, **make_registry([HoldMode()])}
    assert explore_mode_names(modes) == ("probe", "predict", "hold")
    assert "hold" not in EXPLORE_MODES  # the copy, not the registry
    hold = get_explore_mode("hold", modes)
    # companion side: the live round the daemon hands Explore/Judge to
    start = table9_xy()
    lab = observe(start, 6, (0, 1, 4), offset_rad=0.5)
    io = GeometryIO(start[6], start[0], start[list(lab.emitters)])
    rnd = LiveRound(6, 0, 0, (1.5, -0.25), lab, F, SMALL)
    out = hold.live_round(rnd, io)
    assert out == LiveOutcome((1.5, -0.25), 0, NO_ESTIMATE) and io.visited == []
    assert hold.estimate_after_send(rnd, out) == NO_ESTIMATE
    # planner side: every drone stays where it started
    traj = simulate_mission(start, [(0, 1, 4), (0, 1)], hold, SMALL, F, True)
    assert traj.shape == (3, 10, 2) and np.array_equal(traj, np.stack([start] * 3))


def test_one_registry_entry_reaches_config_clis_and_planner(monkeypatch) -> None:
    with pytest.raises(UnknownExploreMode):
        CompanionConfig(3, "tcp:127.0.0.1:1", ("tcp/127.0.0.1:2",), "r", explore="hold")
    monkeypatch.setitem(EXPLORE_MODES, "hold", HoldMode())
    assert explore_mode_names() == ("probe", "predict", "hold")
    cfg = CompanionConfig(3, "tcp:127.0.0.1:1", ("tcp/127.0.0.1:2",), "r", explore="hold")
    assert get_explore_mode(cfg.explore).default_resend_after_s == 2.5  # the mission's default
    a = companion_cli.build_parser().parse_args(
        ["--uav", "3", "--mavlink", "tcp:h:1", "--run", "r", "--explore", "hold"]
    )
    assert a.explore == "hold"
    for add in (plan_cli.add_arguments, mission_cli.add_arguments):
        p = argparse.ArgumentParser()
        add(p)
        assert p.parse_args(["--explore", "hold"]).explore == "hold"
    res = plan(table9_xy(), algorithm="round-robin", explore="hold", params=SMALL)
    assert res.explore == "hold" and res.config["objective"] == "final"
    assert np.array_equal(res.final_xy, table9_xy())
    with pytest.raises(ValueError, match="ADNS step"):
        plan(table9_xy(), algorithm="ga", explore="hold", params=SMALL)
