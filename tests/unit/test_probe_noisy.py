"""Probe mode's noisy simulation: the sensor's own draws, and today's behaviour at sigma = 0."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.peje.params import SearchParams
from protocol.geometry import PAPER_FORMATION, wrap_2pi
from simhost.planner.encoding import gene_table
from simhost.planner.mission import simulate_codes
from simhost.planner.noisy import NoisyMissionConfig, simulate_noisy_mission
from simhost.planner.probe_noisy import ProbeNoise, probe_draws, simulate_noisy_probe
from simhost.planner.starts import table9_xy
from simhost.sensor import SensorModel
from tests.support.schedules import GOLDEN_PREDICT_SEED1

pytestmark = pytest.mark.unit

F = PAPER_FORMATION
SMALL = SearchParams(n_inter=3, n_adj=6)  # 3 x 25 probes a receiver-round
CODES = gene_table(F).codes(GOLDEN_PREDICT_SEED1[:6])


@pytest.mark.parametrize("float32", [False, True])
def test_noise_free_equals_the_noise_free_probe_simulation_bit_for_bit(float32: bool) -> None:
    start = table9_xy()
    ref = simulate_codes(start, CODES[None], "probe", SMALL, F, float32)[0]
    got = simulate_noisy_probe(start, CODES, SMALL, F, [3], ProbeNoise(), float32)[0]
    assert np.array_equal(ref, got)
    assert float(np.abs(got[-1] - start).max()) > 1.0  # it moved


def test_draws_are_the_sensor_models() -> None:
    """The angle noise added equals what SensorModel.observe puts into the bearings."""
    sigma = math.radians(0.7)
    noisy, exact = SensorModel(noise_std_rad=sigma, seed=5), SensorModel(seed=5)
    emitters = (0, 1, 4, 8)
    tracks = noisy.tracks(3, emitters)
    xy = {j: F.desired_xy(j) + np.array([0.5 * j, -1.0]) for j in emitters}
    here = np.array([20.0, -30.0])
    d, missed = probe_draws(ProbeNoise(sigma), 5, 3, 6, range(2, 5), len(emitters))
    assert not missed.any()
    for i, seq in enumerate(range(2, 5)):
        b = {
            tracks.emitters_by_track[x.track]: x.bearing_rad
            for x in noisy.observe(6, here, xy, tracks, seq=seq)
        }
        b0 = {
            tracks.emitters_by_track[x.track]: x.bearing_rad
            for x in exact.observe(6, here, xy, tracks, seq=seq)
        }
        for j in (1, 4, 8):
            added = float(wrap_2pi(b[j] - b[0]) - wrap_2pi(b0[j] - b0[0]))
            want = d[i, tracks.track_of(j)] - d[i, tracks.track_of(0)]
            assert added == pytest.approx(want, abs=1e-12)
            assert abs(want) > 1e-6


def test_misses_follow_the_sensor_and_a_missing_signal_holds_the_receiver() -> None:
    p = 0.3
    model = SensorModel(miss_probability=p, seed=2)
    tracks = model.tracks(0, (0, 1, 5))
    xy = {j: F.desired_xy(j) for j in (0, 1, 5)}
    _, missed = probe_draws(ProbeNoise(miss_probability=p), 2, 0, 3, range(0, 40), 3)
    for seq in range(40):
        got = {x.track for x in model.observe(3, F.desired_xy(3), xy, tracks, seq=seq)}
        assert got == {t for t in range(3) if not missed[seq, t]}
    # with 75 probes a round and p = 0.3, every receiver misses a signal: nobody ever moves
    start = table9_xy()
    out = simulate_noisy_probe(start, CODES, SMALL, F, [2], ProbeNoise(miss_probability=p))[0]
    assert np.array_equal(out[-1], start)


def test_seeded_noise_reproduces_and_differs_between_seeds() -> None:
    start = table9_xy()
    noise = ProbeNoise(math.radians(0.5))
    a = simulate_noisy_probe(start, CODES, SMALL, F, [7, 8], noise)
    b = simulate_noisy_probe(start, CODES, SMALL, F, [8], noise)
    assert np.allclose(a[1], b[0], rtol=0, atol=1e-9)  # batched over seeds or not
    assert not np.allclose(a[0], a[1])
    ref = simulate_codes(start, CODES[None], "probe", SMALL, F)[0]
    err = np.hypot(*(a[0, -1] - ref[-1]).T)
    assert 1e-3 < err.max() < 10.0  # noise moves it off the noise-free end, not wildly


def test_hover_is_drawn_as_the_noisy_mission_draws_it() -> None:
    start = table9_xy()
    hover = 0.2
    probe = simulate_noisy_probe(start, CODES[:2], SMALL, F, [4], ProbeNoise(hover_std_m=hover))
    mission = simulate_noisy_mission(
        start, GOLDEN_PREDICT_SEED1[:2], NoisyMissionConfig(hover_std_m=hover), 4
    )
    assert np.array_equal(probe[0, 0], mission.positions_xy[0])  # round 0: start + hover
    assert not np.array_equal(probe[0, 0], start)
