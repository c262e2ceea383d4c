"""Settings that follow the formation: the refusal gate (one value for the companion and the
planner), receivers held for a degenerate emitter set, the shared ``--formation`` option, and
the limits and timeouts that grow with the number of drones."""

from __future__ import annotations

import argparse
import resource
from pathlib import Path

import numpy as np
import pytest

from companion.daemon import CompanionConfig
from companion.explore import ReceiverBatch, get_explore_mode
from companion.peje import SearchParams
from companion.round_logic import DEFAULT_MAX_OFFSET_M, default_max_offset_m
from protocol.formation_cli import add_formation_arguments, formation_from_args
from protocol.formation_spec import parse_formation
from protocol.geometry import PAPER_FORMATION
from protocol.ids import MAX_DRONES
from simhost.conductor import held_receivers, round_plans
from simhost.mission import resources
from simhost.planner.encoding import gene_table

pytestmark = pytest.mark.unit

DOCS = Path(__file__).resolve().parents[2] / "docs" / "formations"


@pytest.mark.parametrize(
    ("spec", "want_m"),
    [
        ("circle:10:100", 40.0),  # the paper's: unchanged
        ("circle:50:200", 80.0),
        ("circle:200:400", 160.0),
        ("circle:6:20", 40.0),  # small formations keep the 40 m floor
        (str(DOCS / "triangle15.json"), 40.0),
    ],
)
def test_max_offset_default_scales_with_the_baseline(spec: str, want_m: float) -> None:
    f = parse_formation(spec)
    assert default_max_offset_m(f) == want_m == max(DEFAULT_MAX_OFFSET_M, 0.4 * f.baseline_m)
    cfg = CompanionConfig(uav=2, mavlink_url="tcp:h:1", zenoh_connect=("tcp/h:1",), run="r",
                          formation=f)  # fmt: skip
    assert cfg.max_offset_m == want_m
    explicit = CompanionConfig(uav=2, mavlink_url="tcp:h:1", zenoh_connect=("tcp/h:1",), run="r",
                               formation=f, max_offset_m=12.5)  # fmt: skip
    assert explicit.max_offset_m == 12.5


def test_planner_gate_is_the_companion_default() -> None:
    # A predict target 60 m from the start: refused (held) on the paper's circle (40 m),
    # taken on circle:50:200 (80 m). The planner's simulate_round decides as the companion.
    mode = get_explore_mode("predict")
    for spec, moves in (("circle:10:100", False), ("circle:50:200", True)):
        f = parse_formation(spec)
        table = gene_table(f)
        code = table.code_of((0, 1))
        des = f.all_desired_xy()
        k = 5
        start = des[k] + np.array([60.0, 0.0])  # its fix sends it 60 m back to des[k]
        batch = ReceiverBatch(
            local_xy=np.zeros((1, 2)),
            origin_xy=start[None],
            fy00_xy=des[0][None],
            emitters_xy=des[table.slot_emitter[code]][None],
            receivers=np.array([k]),
            emitters=table.slot_emitter[code][None],
            desired_alpha_rad=table.desired_alpha[[k]][:, table.slot_emitter[code]],
            weights=table.slot_weight[[code]],
            k_outer=0,
            search=SearchParams(),
            formation=f,
            float32_transport=False,
        )
        new = mode.simulate_round(batch)
        moved = float(np.hypot(*new[0]))
        assert (moved > 50.0) is moves, (spec, moved)


def test_round_plans_leave_out_the_planners_held_receivers() -> None:
    f = parse_formation(str(DOCS / "grid3x4.json"))
    # FY02 is on the line FY00-FY01-FY03: FY03 as the only other emitter cannot fix it.
    assert 2 in held_receivers((0, 1, 3), f)
    plans = round_plans([(3,), (4, 6)], f.n_drones, formation=f)
    table = gene_table(f)
    for p in plans:
        want = np.nonzero(table.receivers([table.code_of(p.emitters)])[0])[0].tolist()
        assert list(p.receivers) == want
        assert set(p.held).isdisjoint(p.receivers) and set(p.held).isdisjoint(p.emitters)
        assert sorted((*p.receivers, *p.held, *p.emitters)) == list(range(f.n_drones))
    assert 2 in plans[0].held
    # without a formation (or on the paper's circle) nobody is held
    assert all(p.held == () for p in round_plans([(3,)], f.n_drones))
    assert all(p.held == () for p in round_plans([(2, 5), (7,)], 10, formation=PAPER_FORMATION))


def _parser(**kw: tuple[str, ...]) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    add_formation_arguments(p, **kw)
    return p


def test_one_formation_option_with_each_tools_circle_aliases() -> None:
    p = _parser()
    assert formation_from_args(p.parse_args([])) == PAPER_FORMATION
    assert formation_from_args(p.parse_args(["--formation", "circle:20:150"])) == parse_formation(
        "circle:20:150"
    )
    assert formation_from_args(p.parse_args(["--radius", "150", "--n-circle", "24"])) == (
        parse_formation("circle:25:150")
    )
    q = _parser(radius_flags=("--radius-m",))
    assert formation_from_args(q.parse_args(["--radius-m", "80"])) == parse_formation(
        "circle:10:80"
    )
    with pytest.raises(ValueError, match="not both"):
        formation_from_args(p.parse_args(["--formation", "circle:10:100", "--radius", "100"]))
    with pytest.raises(ValueError, match="N"):
        formation_from_args(p.parse_args(["--formation", f"circle:{MAX_DRONES + 1}:100"]))


def test_limits_and_timeouts_grow_with_n() -> None:
    assert resources.default_companion_timeout_s(10) == 30.0  # as always
    assert resources.default_companion_timeout_s(250) == pytest.approx(150.0)
    assert resources.vehicle_step_timeout_s(10) == 10.0
    assert resources.vehicle_step_timeout_s(250) == pytest.approx(50.0)
    assert resources.files_needed(250) > 1024  # more than the common soft limit
    soft, hard = resources.raise_open_files_limit(MAX_DRONES)
    assert soft == resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    assert soft >= min(resources.files_needed(MAX_DRONES), hard)


def test_companions_file_of_a_no_spawn_mission(tmp_path: Path) -> None:
    import json

    from protocol.formation_spec import formation_spec
    from simhost.mission.launcher import companion_command
    from simhost.mission.lifecycle import write_companion_args

    f = parse_formation(str(DOCS / "triangle15.json"))

    def command(k: int) -> list[str]:
        return companion_command(
            k,
            run="field1",
            mavlink_url=f"tcp:0.0.0.0:{5760 + 10 * k}",
            zenoh_connect="tcp/0.0.0.0:7447",
            signing_key_file=None,
            formation=f,
        )

    path = tmp_path / "companions.json"
    write_companion_args(path, command, f.n_drones)
    comps = json.loads(path.read_text())["companions"]
    assert sorted(comps, key=int) == [str(k) for k in range(15)]
    c = comps["14"]
    assert c["mavlink"] == "tcp:0.0.0.0:5900" and c["zenoh_connect"] == "tcp/0.0.0.0:7447"
    assert "--mavlink" not in c["args"] and "--zenoh-connect" not in c["args"]
    assert c["args"][c["args"].index("--uav") + 1] == "14"
    assert parse_formation(c["args"][c["args"].index("--formation") + 1]) == f
    assert c["args"][c["args"].index("--formation") + 1] == formation_spec(f)
    assert not (tmp_path / "companions.tmp").exists()
