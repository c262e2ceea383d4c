"""The companion's fused estimator (``companion.fused``) runs what the planner simulates.

Driving one :class:`FusedNavigator` per drone with the sensor's very snapshots
(:func:`simhost.sensor.observe_snapshots`, labelled as a companion labels them) reproduces
:func:`simhost.planner.noisy.simulate_noisy_mission` estimate for estimate and target for
target; the companion's configuration is the simulation's; hover and odometry draws are seeded.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation.receiver import NoiseModel
from companion.fused import FusedNavigator, labelled_snapshots
from protocol.geometry import PAPER_FORMATION
from protocol.messages import Bearing
from simhost.hover import hover_offsets, odometry_offsets
from simhost.planner import table9_xy
from simhost.planner.noisy import NoisyMissionConfig, simulate_noisy_mission
from simhost.sensor import SensorModel, observe_snapshots
from simhost.sensor_service import to_bearings

pytestmark = pytest.mark.unit

SCHEDULE = ((0, 1, 2, 6), (0, 1, 4), (0, 1, 3, 7), (0, 1), (0, 1, 5, 9), (0, 1, 8))


@pytest.mark.parametrize(
    ("sigma_deg", "k", "hover"), [(0.1, 1, 0.0), (0.5, 3, 0.05), (1.0, 2, 0.0)]
)
def test_navigators_reproduce_the_noisy_simulation(sigma_deg: float, k: int, hover: float) -> None:
    f, seed = PAPER_FORMATION, 7
    cfg = NoisyMissionConfig(noise_std_rad=math.radians(sigma_deg), snapshots=k, hover_std_m=hover)
    sim = simulate_noisy_mission(table9_xy(), SCHEDULE, cfg, seed)
    noise = NoiseModel(math.radians(sigma_deg), snapshots=k, hover_std_m=hover)
    assert noise.network_model(f) == cfg.network_model()
    assert noise.estimator_config() == cfg.estimator_config()
    navs = {j: FusedNavigator(noise, f, j) for j in f.non_reference_ids}
    model = SensorModel(noise_std_rad=math.radians(sigma_deg), seed=seed)
    start = table9_xy()
    target = np.zeros((f.n_drones, 2))
    for r, emitters in enumerate(SCHEDULE):
        local = target + hover_offsets(seed, r, f.n_drones, hover)
        pos = start + local
        tracks = model.tracks(r, emitters)
        labels = {t: e for t, e in enumerate(tracks.emitters_by_track)}
        for nav in navs.values():
            nav.note_round(r, emitters)
        moves = {}
        for j in f.non_reference_ids:
            if j in emitters:
                continue
            snaps = observe_snapshots(model, j, pos[j], {e: pos[e] for e in emitters}, tracks, k)
            wire: list[tuple[Bearing, ...]] = [to_bearings(s) for s in snaps]
            step = navs[j].receive(r, labelled_snapshots(wire, labels), local[j], target[j])
            assert np.array_equal(step.estimate_xy, sim.estimate_xy[r, j])
            assert np.array_equal(step.cov_m2, sim.estimate_cov_m2[r, j])
            assert step.decision.moved == sim.moved[r, j]
            if step.decision.moved:
                moves[j] = step.decision.target_local_xy
        for j, t in moves.items():
            target[j] = t
    assert np.array_equal(start + target + hover_offsets(seed, 6, 10, hover), sim.positions_xy[-1])


def test_navigator_advances_the_model_for_rounds_it_did_not_receive_in() -> None:
    noise = NoiseModel(math.radians(0.5))
    nav = FusedNavigator(noise, PAPER_FORMATION, 3)
    nav.note_round(0, (0, 1, 3))
    nav.note_round(1, (0, 1, 4))
    nav.note_round(1, (0, 1))  # a smaller set (the announcement without hidden ids) is ignored
    nav.catch_up(2)
    assert nav.network.rounds == 2
    nav.catch_up(2)
    assert nav.network.rounds == 2  # each round once
    nav.note_round(0, (0, 1, 5))  # too late: the model has moved past round 0
    nav.catch_up(5)
    assert nav.network.rounds == 2


def test_hover_and_odometry_draws_are_seeded_and_shaped() -> None:
    a = hover_offsets(3, 4, 10, 0.05)
    assert a.shape == (10, 2) and np.array_equal(a, hover_offsets(3, 4, 10, 0.05))
    assert not np.array_equal(a, hover_offsets(3, 5, 10, 0.05))
    assert 0.01 < float(np.std(hover_offsets(3, 1, 400, 0.05))) < 0.1
    assert not hover_offsets(3, 4, 10, 0.0).any()
    assert not odometry_offsets(3, 0, 10, 0.1).any()  # no drift before the first round
    d1, d2 = odometry_offsets(3, 1, 10, 0.1), odometry_offsets(3, 2, 10, 0.1)
    assert d1.any() and np.allclose(d2 - d1, odometry_offsets(3, 2, 10, 0.1) - d1)
    with pytest.raises(ValueError):
        hover_offsets(0, 0, 10, -1.0)


def test_noise_model_rejects_what_the_estimator_cannot_take() -> None:
    for kw in ({"noise_std_rad": 0.0}, {"noise_std_rad": 0.01, "snapshots": 0}):
        with pytest.raises(ValueError):
            NoiseModel(**kw)  # type: ignore[arg-type]
