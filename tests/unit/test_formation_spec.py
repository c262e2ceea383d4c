"""protocol.formation_spec: circle:N:R, formation JSON, their errors and the canonical text."""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from protocol.formation_spec import (
    DEFAULT_FORMATION_SPEC,
    check_fixable,
    formation_from_record,
    formation_json,
    formation_record,
    formation_spec,
    parse_formation,
)
from protocol.geometry import PAPER_FORMATION, Formation, InvalidFormation
from protocol.ids import MAX_DRONES

pytestmark = pytest.mark.unit

DOCS = Path(__file__).resolve().parents[2] / "docs" / "formations"
SHIPPED = sorted(DOCS.glob("*.json"))
GOOD = [[0, 0], [20, 0], [40, 0], [10, 17.3], [30, 17.3]]


def _json(points: object, **extra: object) -> str:
    return json.dumps({"desired_xy": points, **extra})


def test_default_is_the_papers_circle() -> None:
    assert parse_formation(DEFAULT_FORMATION_SPEC) == PAPER_FORMATION
    assert parse_formation("circle:10:100") is not PAPER_FORMATION
    assert parse_formation("circle:10:100.0") == Formation(radius_m=100.0, n_circle=9)


@pytest.mark.parametrize(
    ("spec", "n", "r"),
    [("circle:5:1", 5, 1.0), ("circle:25:150", 25, 150.0), ("circle:250:2.5e3", 250, 2500.0)],
)
def test_circle_counts_every_drone(spec: str, n: int, r: float) -> None:
    f = parse_formation(spec)
    assert f.is_circle and f.n_drones == n and f.n_circle == n - 1 and f.radius_m == r
    np.testing.assert_allclose(np.hypot(*f.all_desired_xy()[1:].T), r)
    assert f.desired_xy(1).tolist() == [r, 0.0]


@pytest.mark.parametrize(
    ("spec", "entry"),
    [
        ("circle:4:100", "N"),  # FY00 and only 3 on the circle
        ("circle:251:100", "N"),  # more than MAX_DRONES
        ("circle:ten:100", "N"),
        ("circle:10.0:100", "N"),
        ("circle:-10:100", "N"),
        ("circle:10:", "R"),
        ("circle:10:abc", "R"),
        ("circle:10:0", "R"),
        ("circle:10:-5", "R"),
        ("circle:10:nan", "R"),
        ("circle:10:inf", "R"),
        ("circle:10", "spec"),
        ("circle:10:100:3", "spec"),
        ("square:10:100", "spec"),
        ("", "spec"),
    ],
)
def test_bad_circle_specs_name_the_part(spec: str, entry: str) -> None:
    with pytest.raises(InvalidFormation) as info:
        parse_formation(spec)
    assert info.value.entry == entry
    assert isinstance(info.value, ValueError)
    assert entry in str(info.value)


@pytest.mark.parametrize(
    ("text", "entry", "why"),
    [
        ('{"desired_xy": [[0, 0], [20, 0],', "JSON", "line 1 column"),
        ('{"desired_xy": ' + "[" * 100_000 + "]" * 100_000 + "}", "JSON", "nested too deeply"),
        ("[[0, 0], [20, 0], [40, 0], [10, 17]]", "(top level)", "object"),
        ('"circle"', "(top level)", "object"),
        (_json(GOOD, desired=[]), "desired", "unknown key"),
        (_json(GOOD, name=3), "name", "string"),
        ('{"name": "x"}', "desired_xy", "missing"),
        ('{"desired_xy": {"0": [0, 0]}}', "desired_xy", "list"),
        ('{"desired_xy": "0,0 20,0"}', "desired_xy", "list"),
        (_json(GOOD[:3]), "desired_xy", "at least 4"),
        (
            _json([[0, 0], [20, 0]] + [[30 * i, 10] for i in range(MAX_DRONES)]),
            "desired_xy",
            "at most",
        ),
        (_json([*GOOD[:3], [10]]), "desired_xy[3]", "two numbers"),
        (_json([*GOOD[:3], [10, 17, 3]]), "desired_xy[3]", "two numbers"),
        (_json([*GOOD[:3], "10,17"]), "desired_xy[3]", "point"),
        (_json([*GOOD[:3], [10, "17"]]), "desired_xy[3]", "number"),
        (_json([*GOOD[:3], [10, True]]), "desired_xy[3]", "number"),
        (_json([*GOOD[:3], [10, None]]), "desired_xy[3]", "number"),
        ('{"desired_xy": [[0, 0], [20, 0], [40, 0], [10, NaN]]}', "JSON", "NaN"),
        ('{"desired_xy": [[0, 0], [20, 0], [40, 0], [10, Infinity]]}', "JSON", "Infinity"),
        ('{"desired_xy": [[0, 0], [20, 0], [40, 0], [10, 1e999]]}', "desired_xy[3]", "finite"),
        (
            '{"desired_xy": [[0, 0], [20, 0], [40, 0], [10, 1' + 400 * "0" + "]]}",
            "desired_xy[3]",
            "finite",
        ),
        (_json([[1, 0], *GOOD[1:]]), "desired_xy[0]", "FY00"),
        (_json([[0, 0.5], *GOOD[1:]]), "desired_xy[0]", "FY00"),
        (_json([GOOD[0], [20, 1e-9], *GOOD[2:]]), "desired_xy[1]", "FY01"),
        (_json([GOOD[0], [-20, 0], *GOOD[2:]]), "desired_xy[1]", "FY01"),
        (_json([GOOD[0], [0, 0], *GOOD[2:]]), "desired_xy[1]", "FY01"),
        (_json([*GOOD, [40, 0]]), "desired_xy[5]", "duplicates desired_xy[2]"),
        (_json([*GOOD, [10.001, 17.3]]), "desired_xy[5]", "m from desired_xy[3]"),
        (_json([[0, 0], [20, 0], [40, 0], [60, 0], [-20, 0]]), "desired_xy[2]", "cannot be fixed"),
    ],
)
def test_bad_formation_json_names_the_entry(
    tmp_path: Path, text: str, entry: str, why: str
) -> None:
    f = tmp_path / "bad.json"
    f.write_text(text)
    with pytest.raises(InvalidFormation) as info:
        parse_formation(str(f))
    assert info.value.entry == entry
    assert why in info.value.reason
    assert str(f) in str(info.value) and entry in str(info.value)
    # the same JSON inline gives the same entry (inline specs start with "{")
    if text.startswith("{"):
        with pytest.raises(InvalidFormation) as inline:
            parse_formation(text)
        assert inline.value.entry == entry and "inline" in str(inline.value)


def test_missing_and_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(InvalidFormation, match="not circle:N:R, inline JSON or an existing file"):
        parse_formation(str(tmp_path / "nope.json"))
    with pytest.raises(InvalidFormation) as info:
        parse_formation(str(tmp_path))  # a directory
    assert info.value.entry == "file"
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InvalidFormation) as info:
        parse_formation(str(tmp_path / "bin.json"))
    assert info.value.entry == "file"


def test_every_drone_on_one_circle_through_fy00_is_unfixable() -> None:
    # FY00 on the circle with everyone: every angle set's circles coincide.
    pts = [[0.0, 0.0], [100.0, 0.0]] + [
        [50.0 * (1 - math.cos(t)), 50.0 * math.sin(t)] for t in np.radians([60, 120, 240, 300])
    ]
    with pytest.raises(InvalidFormation, match="cannot be fixed") as info:
        parse_formation(_json(pts))
    assert info.value.entry == "desired_xy[2]"
    check_fixable(Formation.from_points(GOOD))  # a usable one passes


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_formations_parse_and_round_trip(path: Path) -> None:
    f = parse_formation(str(path))
    data = json.loads(path.read_text())
    assert f.n_drones == len(data["desired_xy"]) and not f.is_circle
    assert np.array_equal(f.all_desired_xy(), np.array(data["desired_xy"], dtype=float))
    assert parse_formation(formation_spec(f)) == f
    assert parse_formation(formation_json(f)) == f
    assert formation_from_record(json.loads(json.dumps(formation_record(f)))) == f


def test_shipped_formations_are_the_three_of_the_issue() -> None:
    sizes = {p.stem: parse_formation(str(p)).n_drones for p in SHIPPED}
    assert sizes == {"triangle15": 15, "grid3x4": 12, "v11": 11}


@pytest.mark.parametrize(
    "formation",
    [PAPER_FORMATION, Formation(0.1, 4), Formation(123.456789, 60), Formation(1e4 / 3, 249)],
    ids=repr,
)
def test_circles_round_trip_exactly(formation: Formation) -> None:
    spec = formation_spec(formation)
    assert spec.startswith("circle:") and parse_formation(spec) == formation
    # a circle's exact places, written as a file, are that circle again
    again = parse_formation(formation_json(formation))
    assert again == formation and again.is_circle
    assert Formation.from_points(formation.all_desired_xy()) == formation
    assert formation_record(formation) == {
        "radius_m": formation.radius_m,
        "n_circle": formation.n_circle,
    }
    assert formation_from_record(formation_record(formation)) == formation
    assert pickle.loads(pickle.dumps(formation)) == formation


def test_paper_spec_text() -> None:
    assert formation_spec(PAPER_FORMATION) == "circle:10:100"
    assert formation_spec(Formation(radius_m=2.5, n_circle=6)) == "circle:7:2.5"


def test_points_round_trip_bit_exactly(rng: np.random.Generator) -> None:
    pts = np.vstack([[0.0, 0.0], [rng.uniform(1, 500), 0.0], rng.uniform(-500, 500, (30, 2))])
    f = Formation.from_points(pts)
    for text in (formation_spec(f), formation_json(f, name="random")):
        g = parse_formation(text)
        assert g == f and np.array_equal(g.all_desired_xy(), pts)
    assert pickle.loads(pickle.dumps(f)) == f and hash(pickle.loads(pickle.dumps(f))) == hash(f)


def test_record_defaults_and_spec_key() -> None:
    assert formation_from_record({}) == PAPER_FORMATION  # plans made before formations
    assert formation_from_record({"spec": "circle:7:50"}) == Formation(50.0, 6)
    with pytest.raises(InvalidFormation):
        formation_from_record({"radius_m": "wide"})
    with pytest.raises(InvalidFormation):
        formation_from_record([1, 2])
