"""The bearing sensor: synthesised readings against the formation's geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.geometry import PAPER_FORMATION, bearing_angle, wrap_pi
from simhost.sensor import (
    KNOWN_EMITTERS,
    SensorError,
    SensorModel,
    bearing_between,
)

pytestmark = pytest.mark.unit


def _circ_diff(a: float, b: float) -> float:
    return abs(float(wrap_pi(a - b)))


def _positions(rng: np.random.Generator) -> dict[int, np.ndarray]:
    desired = PAPER_FORMATION.all_desired_xy()
    return {k: desired[k] + rng.uniform(-15, 15, size=2) * (k >= 2) for k in range(10)}


def test_table7_angle_from_readings() -> None:
    # Table 7: receiver FY03 with emitters FY00 and FY02 measures 70 degrees.
    model = SensorModel(seed=3)
    tracks = model.tracks(0, (0, 1, 2))
    pos = {k: PAPER_FORMATION.desired_xy(k) for k in range(10)}
    readings = model.observe(3, pos[3], pos, tracks)
    angle = bearing_between(readings, tracks.track_of(0), tracks.track_of(2))
    assert math.degrees(angle) == pytest.approx(70.0, abs=1e-9)


def test_differences_equal_geometry(rng: np.random.Generator) -> None:
    for round_index in range(40):
        pos = _positions(rng)
        extra = rng.choice(np.arange(2, 10), size=int(rng.integers(0, 3)), replace=False)
        emitters = (0, 1, *sorted(int(e) for e in extra))
        receiver = int(rng.choice([k for k in range(2, 10) if k not in emitters]))
        model = SensorModel(seed=int(rng.integers(0, 2**31)))
        tracks = model.tracks(round_index, emitters)
        readings = model.observe(receiver, pos[receiver], pos, tracks)
        assert len(readings) == len(emitters)
        for i, lo in enumerate(emitters):
            for hi in emitters[i + 1 :]:
                got = bearing_between(readings, tracks.track_of(lo), tracks.track_of(hi))
                want = float(bearing_angle(pos[receiver], pos[lo], pos[hi]))
                assert _circ_diff(got, want) < 1e-12


def test_heading_offset_changes_per_observation_but_not_differences() -> None:
    model = SensorModel(seed=11)
    tracks = model.tracks(5, (0, 1, 4))
    pos = {k: PAPER_FORMATION.desired_xy(k) for k in range(10)}
    a = model.observe(7, pos[7], pos, tracks, seq=0)
    b = model.observe(7, pos[7], pos, tracks, seq=1)
    assert _circ_diff(a[0].bearing_rad, b[0].bearing_rad) > 1e-3  # a different unknown heading
    for lo, hi in ((0, 1), (0, 2), (1, 2)):
        assert _circ_diff(bearing_between(a, lo, hi), bearing_between(b, lo, hi)) < 1e-12
    assert model.observe(7, pos[7], pos, tracks, seq=0) == a  # reproducible


def test_tracks_shuffled_per_round_and_seeded() -> None:
    model = SensorModel(seed=1)
    orders = {model.tracks(r, (0, 1, 2, 5)).emitters_by_track for r in range(30)}
    assert len(orders) > 5
    assert model.tracks(4, (0, 1, 2, 5)) == SensorModel(seed=1).tracks(4, (0, 1, 2, 5))
    assert all(sorted(o) == [0, 1, 2, 5] for o in orders)


def test_hidden_ids_keep_only_known_emitters() -> None:
    model = SensorModel(seed=2, hide_emitter_ids=True)
    pos = {k: PAPER_FORMATION.desired_xy(k) for k in range(10)}
    tracks = model.tracks(0, (0, 1, 3, 8))
    readings = model.observe(5, pos[5], pos, tracks)
    shown = {r.track: r.emitter for r in readings}
    for track, emitter in enumerate(tracks.emitters_by_track):
        assert shown[track] == (emitter if emitter in KNOWN_EMITTERS else None)
    assert sum(e is None for e in shown.values()) == 2


def test_noise_statistics() -> None:
    sigma = math.radians(0.5)
    model = SensorModel(seed=9, noise_std_rad=sigma)
    pos = {k: PAPER_FORMATION.desired_xy(k) for k in range(10)}
    tracks = model.tracks(0, (0, 1))
    want = float(bearing_angle(pos[4], pos[0], pos[1]))
    lo, hi = tracks.track_of(0), tracks.track_of(1)
    errors = np.array(
        [
            float(
                wrap_pi(
                    bearing_between(model.observe(4, pos[4], pos, tracks, seq=s), lo, hi) - want
                )
            )
            for s in range(4000)
        ]
    )
    # The difference of two independent N(0, sigma) bearings has std sigma*sqrt(2).
    assert abs(errors.mean()) < 4 * sigma * math.sqrt(2) / math.sqrt(len(errors))
    assert errors.std() == pytest.approx(sigma * math.sqrt(2), rel=0.06)


def test_missed_detections_frequency() -> None:
    model = SensorModel(seed=4, miss_probability=0.2)
    pos = {k: PAPER_FORMATION.desired_xy(k) for k in range(10)}
    tracks = model.tracks(0, (0, 1, 2))
    counts = [len(model.observe(6, pos[6], pos, tracks, seq=s)) for s in range(3000)]
    missed_fraction = 1 - np.mean(counts) / 3
    assert missed_fraction == pytest.approx(0.2, abs=0.02)
    assert min(counts) < 3


def test_errors_name_the_bad_input() -> None:
    model = SensorModel()
    pos = {k: PAPER_FORMATION.desired_xy(k) for k in range(10)}
    tracks = model.tracks(0, (0, 1, 2))
    with pytest.raises(SensorError, match="receiver 2 emits"):
        model.observe(2, pos[2], pos, tracks)
    with pytest.raises(SensorError, match="finite"):
        model.observe(3, (float("nan"), 0.0), pos, tracks)
    with pytest.raises(SensorError, match="no position for emitter 2"):
        model.observe(3, pos[3], {0: pos[0], 1: pos[1]}, tracks)
    with pytest.raises(SensorError, match="does not transmit"):
        tracks.track_of(7)
    with pytest.raises(ValueError, match="miss_probability"):
        SensorModel(miss_probability=1.0)
    with pytest.raises(ValueError, match="noise_std_rad"):
        SensorModel(noise_std_rad=-1.0)
