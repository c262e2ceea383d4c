"""Perceive: bearings synthesised from known positions with a random body offset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.explore import predict_move, probe_problem
from companion.peje import desired_alpha
from companion.perceive import (
    Ambiguous,
    PerceptionError,
    alpha_from_reply,
    alphas,
    label,
    perceive,
)
from protocol.geometry import PAPER_FORMATION, bearing_angle, direction_rad, wrap_2pi
from protocol.messages import Bearing, BearingObservation, RoundAnnouncement

pytestmark = pytest.mark.unit
F = PAPER_FORMATION


def synth(
    rng: np.random.Generator,
    receiver: int,
    p_xy: np.ndarray,
    emitters: tuple[int, ...],
    hide: bool = False,
    rnd: int = 0,
    seq: int = 0,
) -> BearingObservation:
    offset = rng.uniform(0, 2 * math.pi)
    order = rng.permutation(len(emitters))
    bs = []
    for track, i in enumerate(order):
        e = emitters[i]
        b = float(wrap_2pi(direction_rad(p_xy, F.desired_xy(e)) - offset))
        bs.append(Bearing(track, None if hide and e > 1 else e, b))
    return BearingObservation(receiver, rnd, seq, 0.0, tuple(bs))


def ann(emitters: tuple[int, ...], receivers: tuple[int, ...], rnd: int = 0) -> RoundAnnouncement:
    return RoundAnnouncement("u", rnd, emitters, receivers, "predict", rnd, 5.0)


@pytest.mark.parametrize("emitters", [(0, 1, 5), (0, 1, 4, 7), (0, 1, 2, 6, 8), (0, 1)])
def test_angles_equal_the_geometric_bearing_angles(rng, emitters) -> None:
    for _ in range(20):
        k = int(rng.choice([x for x in range(2, 10) if x not in emitters]))
        p = F.desired_xy(k) + rng.uniform(-15, 15, 2)
        obs = synth(rng, k, p, emitters)
        lab = label(obs, ann(emitters, (k,)), k, F)
        want = [float(bearing_angle(p, F.desired_xy(0), F.desired_xy(e))) for e in lab.emitters]
        assert np.allclose(lab.alpha_rad, want, atol=1e-12)
        assert lab.emitters == tuple(sorted(e for e in emitters if e != 0))
        assert set(lab.labels.values()) == set(emitters)


@pytest.mark.parametrize("emitters", [(0, 1, 5), (0, 1, 4, 7), (0, 1, 3, 6, 8)])
def test_position_estimate_and_identification_of_withheld_ids(rng, emitters) -> None:
    ok = 0
    for _ in range(15):
        k = int(rng.choice([x for x in range(2, 10) if x not in emitters]))
        p = F.desired_xy(k) + rng.uniform(-10, 10, 2)
        obs = synth(rng, k, p, emitters, hide=True)
        truth = {b.track: e for b, e in zip(obs.bearings, _truth(obs, p), strict=True)}
        try:
            per = perceive(obs, ann(emitters, (k,)), k, F)
        except Ambiguous:
            continue  # allowed: it must never guess
        ok += 1
        assert per.labels == truth
        assert per.position_estimate_xy is not None
        assert np.hypot(*(np.array(per.position_estimate_xy) - p)) < 1e-6
        assert per.error_estimate_m == pytest.approx(np.hypot(*(p - F.desired_xy(k))), abs=1e-6)
    assert ok >= 10


def _truth(obs: BearingObservation, p: np.ndarray) -> list[int]:
    """The emitter of each bearing, found by matching directions (tests only)."""
    out = []
    b0 = next(b.bearing_rad for b in obs.bearings if b.emitter == 0)
    for b in obs.bearings:
        if b.emitter is not None:
            out.append(b.emitter)
            continue
        a = float(wrap_2pi(b.bearing_rad - b0))
        best = min(
            range(2, 10),
            key=lambda e: abs(
                float(wrap_2pi(a - bearing_angle(p, F.desired_xy(0), F.desired_xy(e)) + math.pi))
                - math.pi
            ),
        )
        out.append(best)
    return out


def test_one_angle_gives_no_fix_but_still_a_move(rng) -> None:
    p = F.desired_xy(4) + np.array([2.0, -1.0])
    obs = synth(rng, 4, p, (0, 1))
    per = perceive(obs, ann((0, 1), (4,)), 4, F)
    assert per.position_estimate_xy is None and per.alpha_rad.shape == (1,)
    move = predict_move((0.0, 0.0), per.alpha_rad, per.emitters, 4, F)
    assert all(math.isfinite(v) for v in move.target_local_xy)


def test_predict_move_reaches_the_desired_place_in_one_round(rng) -> None:
    for _ in range(10):
        k = int(rng.integers(2, 10))
        emitters = (0, 1, 5) if k != 5 else (0, 1, 6)
        origin = F.desired_xy(k) + rng.uniform(-10, 10, 2)
        local = rng.uniform(-3, 3, 2)
        obs = synth(rng, k, origin + local, emitters)
        per = perceive(obs, ann(emitters, (k,)), k, F)
        move = predict_move(tuple(local), per.alpha_rad, per.emitters, k, F)
        t = np.array(move.target_local_xy)
        assert np.all(t == t.astype(np.float32))  # float32-exact
        assert np.hypot(*(origin + t - F.desired_xy(k))) < 1e-4


def test_probe_problem_is_the_desired_geometry() -> None:
    des, w = probe_problem(3, (1, 4, 7), F)
    assert np.allclose(des, desired_alpha(3, (0, 1, 4, 7), F))
    assert list(w) == [2.0, 1.0, 1.0]


def test_alphas_cancel_the_body_offset(rng) -> None:
    b = {0: 1.0, 1: 2.5, 4: 0.25}
    a = alphas(b, (1, 4))
    shifted = {k: v + 3.0 for k, v in b.items()}
    assert np.allclose(alphas(shifted, (1, 4)), a)
    assert np.allclose(a, [1.5, wrap_2pi(-0.75)])


def test_probe_reply_matched_by_track(rng) -> None:
    p = F.desired_xy(3)
    obs = synth(rng, 3, p, (0, 1, 5, 7), hide=True)
    a = ann((0, 1, 5, 7), (3,))
    lab = label(obs, a, 3, F)
    q = p + np.array([1.0, 0.5])
    reply_bs = []
    offset = 0.7
    for b in obs.bearings:
        e = lab.labels[b.track]
        d = float(wrap_2pi(direction_rad(q, F.desired_xy(e)) - offset))
        reply_bs.append(Bearing(b.track, b.emitter, d))
    reply = BearingObservation(3, 0, 1, 0.0, tuple(reversed(reply_bs)))
    got = alpha_from_reply(reply, lab.labels, lab.emitters)
    want = [float(bearing_angle(q, F.desired_xy(0), F.desired_xy(e))) for e in lab.emitters]
    assert np.allclose(got, want, atol=1e-12)
    short = BearingObservation(3, 0, 1, 0.0, tuple(reply_bs[:2]))
    with pytest.raises(PerceptionError, match="lacks track"):
        alpha_from_reply(short, lab.labels, lab.emitters)


def test_observation_that_does_not_fit_the_round_is_refused(rng) -> None:
    p = F.desired_xy(3)
    obs = synth(rng, 3, p, (0, 1, 5))
    with pytest.raises(PerceptionError, match="does not emit"):
        label(obs, ann((0, 1, 6), (3,)), 3, F)
    with pytest.raises(PerceptionError, match="bearings for"):
        label(obs, ann((0, 1, 5, 7), (3,)), 3, F)
    no_fy01 = BearingObservation(
        3,
        0,
        0,
        0.0,
        tuple(
            Bearing(b.track, None if b.emitter == 1 else b.emitter, b.bearing_rad)
            for b in obs.bearings
        ),
    )
    with pytest.raises(PerceptionError, match="FY01"):
        label(no_fy01, ann((0, 1, 5), (3,)), 3, F)


def test_inconsistent_labels_are_ambiguous_not_guessed(rng) -> None:
    p = F.desired_xy(3) + np.array([1.0, 1.0])
    obs = synth(rng, 3, p, (0, 1, 5, 7), hide=True)
    bs = [
        Bearing(b.track, b.emitter, b.bearing_rad + (1.0 if b.emitter is None else 0.0))
        for b in obs.bearings
    ]
    with pytest.raises(Ambiguous):
        label(BearingObservation(3, 0, 0, 0.0, tuple(bs)), ann((0, 1, 5, 7), (3,)), 3, F)
