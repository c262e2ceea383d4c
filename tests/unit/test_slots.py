"""The pure slot logic of silent missions (companion/slots.py), mission files and the offset
clock: which slot is now, a drone's role in it, whether work or a move may still start."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from companion.clock import OffsetClock
from companion.mission_file import MissionFileError, brief_from_obj, load_mission
from companion.peje.params import InvalidSearchParams, SearchParams
from companion.round_logic import Role
from companion.slots import (
    DEFAULT_GUARD_S,
    DEFAULT_SETTLE_S,
    MAX_CLOCK_OFFSET_S,
    MoveModel,
    SlotExpired,
    SlotMission,
    SlotTiming,
    check_time,
    missed_slots,
    slot_minimum_s,
    work_estimate_s,
)
from protocol.errors import ProtocolError
from protocol.geometry import PAPER_FORMATION, Formation
from protocol.messages import MissionBrief, encode
from simhost.vehicle import SimVehicle

pytestmark = pytest.mark.unit

T0 = 1_731_000_000.0
SCHEDULE = ((0, 1), (0, 1, 2, 5), (0, 1, 8, 9), (0, 1, 3))


def mission(slot_s: float = 1.0, guard_s: float = DEFAULT_GUARD_S) -> SlotMission:
    return SlotMission(
        run="r",
        explore="predict",
        schedule=SCHEDULE,
        formation=PAPER_FORMATION,
        search=SearchParams(n_adj=len(SCHEDULE)),
        timing=SlotTiming(T0, slot_s, len(SCHEDULE), guard_s),
    )


def test_slot_boundaries_and_phase() -> None:
    t = SlotTiming(T0, 0.8, 30, 0.25)
    assert t.start_s(0) == T0 and t.start_s(3) == pytest.approx(T0 + 2.4)
    assert t.end_s(3) == pytest.approx(T0 + 3.2)
    assert t.deadline_s(3) == pytest.approx(T0 + 3.2 - 0.25)
    assert t.end_of_mission_s == pytest.approx(T0 + 24.0)
    assert t.slot_at(T0 - 0.001) == -1
    assert t.slot_at(T0) == 0
    assert t.slot_at(T0 + 0.7999) == 0
    assert t.slot_at(T0 + 0.8001) == 1
    assert t.slot_at(T0 + 24.0) == 30
    ph = t.phase(T0 + 2.5)
    assert ph.slot == 3 and ph.in_mission
    assert ph.since_start_s == pytest.approx(0.1)
    assert ph.to_deadline_s == pytest.approx(0.45)
    assert t.phase(T0 - 5).before_mission and t.phase(T0 + 30).after_mission
    assert t.phase(T0 + 3.0).to_deadline_s < 0  # past slot 3's deadline, before its end


@pytest.mark.parametrize(
    "kw",
    [
        {"slot_s": 0.0},
        {"slot_s": math.inf},
        {"guard_s": 0.5},  # not below half the slot
        {"guard_s": -0.1},
        {"n_slots": 0},
        {"n_slots": True},
        {"t0_unix_s": math.nan},
    ],
)
def test_slot_timing_rejects(kw: dict) -> None:
    args = {"t0_unix_s": T0, "slot_s": 1.0, "n_slots": 3, "guard_s": 0.25, **kw}
    with pytest.raises(ValueError):
        SlotTiming(**args)


@pytest.mark.parametrize("offset_s", [-0.25, -0.2, -0.05, 0.0, 0.1, 0.2, 0.25])
def test_a_clock_within_the_guard_settles_inside_the_true_slot(offset_s: float) -> None:
    """A companion whose clock reads ``offset_s`` off reaches its deadline (own time) at true
    time ``deadline - offset``: before the true slot ends, so before the next slot's sensor
    measures; and it cannot start before the true slot's observation exists."""
    t = SlotTiming(T0, 0.8, 10, DEFAULT_GUARD_S)
    for r in range(10):
        true_deadline = t.deadline_s(r) - offset_s
        assert true_deadline <= t.end_s(r) + 1e-6  # unix seconds near 1.7e9: 2e-7 s steps
        true_own_start = t.start_s(r) - offset_s
        begins = max(true_own_start, t.start_s(r))  # it waits for the slot's observation
        assert true_deadline - begins == pytest.approx(
            t.slot_s - t.guard_s - abs(offset_s) if offset_s > 0 else t.slot_s - t.guard_s
        )
        assert true_deadline - begins >= t.work_window_s(offset_s) - 1e-6


def test_roles_receivers_and_the_slot_description() -> None:
    m = mission()
    assert m.n_slots == 4
    assert m.role(0, 2) is Role.EMITTER and m.role(8, 2) is Role.EMITTER
    assert m.role(3, 2) is Role.RECEIVER
    assert m.role(3, -1) is Role.IDLE and m.role(3, 4) is Role.IDLE
    assert m.receivers(1) == (3, 4, 6, 7, 8, 9)
    assert set(m.receivers(0)) | set(m.emitters(0)) == set(range(10))
    ann = m.announcement(2)
    assert ann.round == 2 and ann.k_outer == 2 and ann.emitters == (0, 1, 8, 9)
    assert ann.receivers == m.receivers(2) and ann.hidden_emitters == 0
    assert ann.explore == "predict" and ann.deadline_s == 1.0


def test_mission_rejects_bad_schedules() -> None:
    m = mission()
    with pytest.raises(ValueError, match="slots"):
        SlotMission("r", "predict", SCHEDULE[:3], m.formation, m.search, m.timing)
    with pytest.raises(ValueError, match="FY00 and FY01"):
        SlotMission("r", "predict", ((0, 2),) * 4, m.formation, m.search, m.timing)
    with pytest.raises(ValueError, match="outside"):
        SlotMission("r", "predict", ((0, 1, 10),) * 4, m.formation, m.search, m.timing)


def test_brief_round_trip() -> None:
    m = mission(0.8)
    brief = m.to_brief()
    assert isinstance(brief, MissionBrief) and brief.n_drones == 10
    back = SlotMission.from_brief(brief)
    assert back.schedule == m.schedule and back.formation == m.formation
    assert back.search == m.search and back.timing == m.timing
    bad = MissionBrief(**{**vars(brief), "grid_w": 3})  # odd grid: no search
    with pytest.raises(InvalidSearchParams):
        SlotMission.from_brief(bad)


def test_move_model_bounds_the_simulated_flight() -> None:
    """The kinematic estimate (with its margin) is never shorter than what the SITL vehicle
    (10 m/s, 5 m/s², 20 ms steps) takes, from 1 cm to 40 m."""
    model = MoveModel()
    for d in (0.01, 0.3, 1.0, 4.0, 12.8, 20.0, 40.0):
        v = SimVehicle(3, (0.0, 0.0), dynamics="kinematic", altitude_m=10.0)
        v.set_mode(4)
        v.arm()
        v.apply_target(1, 0x0DF8, (d, 0.0, -10.0))
        steps = 0
        while not v.wait_for_target((d, 0.0, -10.0), 0.0):
            v.tick(0.02)
            steps += 1
            assert steps < 10_000
        flown = steps * 0.02
        assert flown <= model.margin * model.flight_s(d) + 0.02, (d, flown)
        assert model.flight_s(d) <= 1.2 * flown + 0.05, (d, flown)  # not wildly pessimistic
    assert MoveModel(kind="instant").flight_s(12.0) == 0.0
    assert MoveModel(kind="instant").move_s(12.0) == DEFAULT_SETTLE_S
    # trapezoid beyond v²/a = 20 m: cruising at 10 m/s
    assert model.flight_s(40.0) == pytest.approx(40.0 / 10.0 + 10.0 / 5.0)
    assert model.flight_s(5.0) == pytest.approx(2 * math.sqrt(1.0))
    for kw in ({"kind": "teleport"}, {"max_speed_mps": 0.0}, {"margin": 0.9}, {"settle_s": -1}):
        with pytest.raises(ValueError):
            MoveModel(**kw)  # type: ignore[arg-type]


def test_check_time_holds_when_too_little_is_left() -> None:
    check_time(4, "a move", now_s=10.0, deadline_s=10.5, needed_s=0.5)  # exactly enough
    with pytest.raises(SlotExpired) as info:
        check_time(4, "a move of 3 m", now_s=10.0, deadline_s=10.4, needed_s=0.5)
    e = info.value
    assert e.slot == 4 and e.needed_s == 0.5 and e.left_s == pytest.approx(0.4)
    assert "slot 4" in str(e) and "a move of 3 m" in str(e) and "holding" in str(e)
    with pytest.raises(SlotExpired) as info:  # past the deadline: nothing left
        check_time(4, "a probe", now_s=11.0, deadline_s=10.4, needed_s=0.0)
    assert info.value.left_s < 0 and "0.000 s left" in str(info.value)
    with pytest.raises(SlotExpired):
        check_time(0, "x", 0.0, 1.0, math.nan)  # an unknown need never passes


def test_work_estimate_is_the_recent_median() -> None:
    assert work_estimate_s([]) == 0.0
    assert work_estimate_s([0.3]) == 0.3
    assert work_estimate_s([1.0, 1.2, 9.0]) == 1.2  # one slow round does not hold the next
    assert work_estimate_s([1.0, 1.2, 1.4, 9.0]) == pytest.approx(1.3)
    assert work_estimate_s([5.0] * 10 + [1.0] * 5) == 1.0  # only the last five count


def test_missed_slots() -> None:
    assert list(missed_slots(None, 0, 30)) == []
    assert list(missed_slots(None, 5, 30)) == [0, 1, 2, 3, 4]  # started late
    assert list(missed_slots(7, 8, 30)) == []  # the next slot
    assert list(missed_slots(7, 10, 30)) == [8, 9]  # stalled through 8 and 9
    assert list(missed_slots(28, 40, 30)) == [29]  # the mission ended meanwhile
    assert list(missed_slots(None, -3, 30)) == []


def test_slot_minimum() -> None:
    instant = MoveModel(kind="instant")
    d = slot_minimum_s(0.2, instant.move_s(12.0))
    assert d == pytest.approx(0.8)  # 0.25 guard + 0.2 offset + 0.2 work + 0.15 settling
    assert slot_minimum_s(0.2, 0.15) == slot_minimum_s(0.2, 0.15, DEFAULT_GUARD_S)
    assert slot_minimum_s(2.4, 0.15) == pytest.approx(3.0)
    raw = DEFAULT_GUARD_S + MAX_CLOCK_OFFSET_S + 0.123 + 0.15
    assert raw <= slot_minimum_s(0.123, 0.15) < raw + 0.05  # rounded up to 50 ms
    # a slot at the minimum leaves the work and the move in the worst clock's window
    t = SlotTiming(T0, d, 30)
    assert t.work_window_s(MAX_CLOCK_OFFSET_S) >= 0.2 + instant.move_s(12.0) - 1e-9


def _plan_json(explore: str = "predict") -> dict:
    """What ``emcon-simhost plan --json`` writes (a round-robin plan: no GA, fast)."""
    from simhost.planner import plan, start_positions

    res = plan(
        start_positions("table9", PAPER_FORMATION),
        algorithm="round-robin",
        explore=explore,
        params=SearchParams(n_adj=6),
        float32_transport=True,
    )
    return json.loads(json.dumps(res.to_json_dict()))


def test_a_plan_file_is_a_mission(tmp_path: Path) -> None:
    d = _plan_json("probe")
    brief = brief_from_obj(d, run="field1", t0_unix_s=T0, slot_s=3.0)
    assert brief.run == "field1" and brief.explore == "probe"
    assert [list(r) for r in brief.schedule] == d["schedule"]
    assert (brief.grid_w, brief.step0_m, brief.n_inter) == (4, 4.0, 10)
    assert brief.guard_s == DEFAULT_GUARD_S and brief.t0_unix_s == T0
    m = SlotMission.from_brief(brief)
    assert m.n_slots == 6 and m.timing.slot_s == 3.0
    # the file's own timing block, and the command line over it
    d["timing"] = {"t0_unix_s": T0 + 5, "slot_s": 2.0, "guard_s": 0.3}
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(d))
    b2 = load_mission(path, run="field1")
    assert (b2.t0_unix_s, b2.slot_s, b2.guard_s) == (T0 + 5, 2.0, 0.3)
    b3 = load_mission(path, run="field1", slot_s=4.0)
    assert b3.slot_s == 4.0 and b3.t0_unix_s == T0 + 5
    # a MissionBrief file is decoded strictly and keeps its run
    path.write_bytes(encode(brief))
    assert load_mission(path, run="other") == brief
    assert load_mission(path, slot_s=5.0).slot_s == 5.0


def test_a_minimal_subset_file(tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"explore": "predict", "schedule": [[5], [0, 1, 2]]}))
    b = load_mission(path, run="r", t0_unix_s=T0, slot_s=1.0, formation=Formation(100.0, 9))
    assert b.schedule == ((0, 1, 5), (0, 1, 2))  # FY00 and FY01 added, as for --schedule
    assert (b.grid_w, b.eta_outer) == (SearchParams().w, SearchParams().eta_outer)


@pytest.mark.parametrize(
    "content, overrides, match",
    [
        ("{", {}, "cannot read"),
        ("[1]", {}, "JSON object"),
        ('{"explore": "predict"}', {"run": "r"}, "schedule"),
        ('{"explore": "predict", "schedule": [[2]]}', {"run": "r", "slot_s": 1.0}, "t0_unix_s"),
        ('{"explore": "predict", "schedule": [[2]]}', {"run": "r", "t0_unix_s": 1.0}, "slot_s"),
        ('{"explore": "predict", "schedule": [[2]]}', {"t0_unix_s": 1.0, "slot_s": 1.0}, "run"),
        ('{"explore": "predict", "schedule": [["x"]]}', {"run": "r"}, "schedule"),
        ('{"explore": "predict", "schedule": [[2]], "timing": 3}', {"run": "r"}, "timing"),
        (
            '{"explore": "Predict", "schedule": [[2]]}',
            {"run": "r", "t0_unix_s": 1.0, "slot_s": 1.0},
            "explore",
        ),
        ('{"explore": "predict", "schedule": [[2]], "x": NaN}', {"run": "r"}, "NaN"),
        ('{"type": "MissionBrief", "run": "r"}', {}, "missing"),
        (
            '{"explore": "predict", "schedule": [[2]], "formation": {"desired_xy": []}}',
            {},
            "desired_xy",
        ),
    ],
)
def test_bad_mission_files_are_named(
    tmp_path: Path, content: str, overrides: dict, match: str
) -> None:
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(MissionFileError, match=match) as info:
        load_mission(path, **overrides)
    assert str(path) in str(info.value)
    assert isinstance(info.value, ValueError)


def test_brief_errors_name_the_field() -> None:
    with pytest.raises(ProtocolError) as info:
        brief_from_obj(
            {"explore": "predict", "schedule": [[2]]}, run="r", t0_unix_s=1.0, slot_s=0.1
        )
    assert info.value.field == "guard_s"  # 0.25 s is not below half of 0.1 s


class _Fixed:
    def monotonic(self) -> float:
        return 5.0

    def wall(self) -> float:
        return 100.0


def test_offset_clock() -> None:
    c = OffsetClock(-0.2, _Fixed())
    assert c.wall() == pytest.approx(99.8) and c.monotonic() == 5.0 and c.offset_s == -0.2
    real = OffsetClock(0.2)
    assert abs(real.wall() - 0.2 - OffsetClock(0.0).wall()) < 0.05
    assert np.isfinite(real.monotonic())


def _companion_args(*extra: str) -> list[str]:
    return ["--uav", "3", "--mavlink", "tcp:127.0.0.1:1", "--zenoh-connect", "tcp/x:1", *extra]


def test_the_companion_cli_takes_a_plan_file_as_its_mission(tmp_path: Path) -> None:
    from companion.cli import build_parser, config_from_args

    path = tmp_path / "plan.json"
    path.write_text(json.dumps(_plan_json("predict")))
    a = build_parser().parse_args(
        _companion_args(
            "--run",
            "field1",
            "--timing",
            "slotted",
            "--mission",
            str(path),
            "--t0-unix-s",
            str(T0),
            "--slot-s",
            "1.0",
            "--move-model",
            "instant",
        )
    )
    cfg = config_from_args(a)
    assert cfg.timing == "slotted" and cfg.mission is not None
    assert cfg.mission.run == "field1" and cfg.mission.slot_s == 1.0
    assert cfg.move_model.kind == "instant"
    # without a file the companion waits for the brief; timing flags alone make no mission
    a = build_parser().parse_args(_companion_args("--run", "r", "--timing", "slotted"))
    assert config_from_args(a).mission is None
    for extra, match in (
        (("--run", "r", "--slot-s", "1.0"), "need --timing slotted"),
        (("--run", "r", "--timing", "slotted", "--slot-s", "1.0"), "complete a --mission"),
        (("--run", "r", "--timing", "slotted", "--clock-offset-s", "nan"), "clock-offset"),
    ):
        with pytest.raises(ValueError, match=match):
            config_from_args(build_parser().parse_args(_companion_args(*extra)))
    brief = brief_from_obj(_plan_json(), run="other", t0_unix_s=T0, slot_s=1.0)
    path.write_bytes(encode(brief))
    a = build_parser().parse_args(
        _companion_args("--run", "r", "--timing", "slotted", "--mission", str(path))
    )
    with pytest.raises(ValueError, match="for run 'other'"):
        config_from_args(a)  # a brief names its run: a companion of another refuses it
    path.write_bytes(encode(replace(brief, run="r", formation="circle:9:100", schedule=((0, 1),))))
    with pytest.raises(ValueError, match="formation"):
        config_from_args(a)  # nor one of another formation
