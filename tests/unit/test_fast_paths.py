"""Fast paths give the same answers as the general forms they shortcut.

* ``companion.peje.predict_step`` for one receiver runs in Python floats (``_predict_one``); it
  must be bit-identical to the batched numpy form ``predict_targets_batch`` the planner uses, so
  that live predict-mode rounds stay equal to the plan.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.peje import (
    angle_emitters,
    eq22_weights,
    measure_alpha,
    predict_step,
    predict_targets_batch,
)
from companion.peje import predict as predict_mod
from companion.perceive import alphas
from protocol import messages
from protocol.errors import ProtocolError
from protocol.geometry import PAPER_FORMATION, TWO_PI, Formation, wrap_2pi
from protocol.messages import MAX_ABS_BEARING_RAD, Bearing, BearingObservation, decode, encode

pytestmark = pytest.mark.unit


def _batched(
    formation: Formation,
    current: np.ndarray,
    meas: np.ndarray,
    emitters: tuple[int, ...],
    receiver: int,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    des = formation.all_desired_xy()
    ids = angle_emitters(emitters, formation)
    w = eq22_weights(len(ids) - 1) if weights is None else weights
    des_alpha = measure_alpha(des[receiver], des[0], des[list(ids)])
    target, p_hat = predict_targets_batch(
        current[None],
        meas[None],
        des_alpha[None],
        w[None],
        des[0][None],
        des[list(ids)][None],
        des[receiver][None],
    )
    return target[0], p_hat[0], float(np.hypot(*(p_hat[0] - des[receiver])))


def _random_case(
    rng: np.random.Generator, formation: Formation
) -> tuple[np.ndarray, np.ndarray, tuple[int, ...], int]:
    n = formation.n_drones
    extra = rng.choice(np.arange(2, n), size=int(rng.integers(0, 4)), replace=False)
    emitters = (0, 1, *sorted(int(e) for e in extra))
    ids = angle_emitters(emitters, formation)
    receiver = int(rng.choice([k for k in range(1, n) if k not in ids]))
    scale = float(rng.choice([0.0, 1e-6, 1e-2, 1.0, 10.0, 30.0]))
    pos = formation.all_desired_xy() + rng.normal(scale=scale, size=(n, 2))
    meas = measure_alpha(pos[receiver], pos[0], pos[list(ids)])
    current = rng.normal(scale=5.0, size=2)
    return current, meas, emitters, receiver


@pytest.mark.parametrize("formation", [PAPER_FORMATION, Formation(radius_m=50.0, n_circle=6)])
def test_scalar_predict_step_is_bit_identical_to_the_batched_form(formation: Formation) -> None:
    rng = np.random.default_rng(20261212)
    for _ in range(1500):
        current, meas, emitters, receiver = _random_case(rng, formation)
        step = predict_step(current, meas, emitters, receiver, formation)
        want_t, want_p, want_e = _batched(formation, current, meas, emitters, receiver)
        assert step.target_local_xy.tolist() == want_t.tolist()
        assert step.position_estimate_xy.tolist() == want_p.tolist()
        assert step.error_estimate_m == want_e


def test_scalar_predict_step_with_given_weights_matches() -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        current, meas, emitters, receiver = _random_case(rng, PAPER_FORMATION)
        w = rng.uniform(0.5, 3.0, size=meas.shape[0])
        step = predict_step(current, meas, emitters, receiver, PAPER_FORMATION, weights=w)
        want_t, want_p, _ = _batched(PAPER_FORMATION, current, meas, emitters, receiver, w)
        assert step.target_local_xy.tolist() == want_t.tolist()
        assert step.position_estimate_xy.tolist() == want_p.tolist()


def test_degenerate_distances_fall_back_to_the_batched_form(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # a zero distance (receiver exactly on an emitter) is left to numpy's inf/nan semantics
    with pytest.raises(predict_mod._Degenerate):
        predict_mod._alpha_grad_1(0.0, 0.0, 0.0, 0.0, [100.0], [0.0])
    with pytest.raises(predict_mod._Degenerate):
        predict_mod._alpha_grad_1(100.0, 0.0, 0.0, 0.0, [100.0], [0.0])
    rng = np.random.default_rng(3)
    current, meas, emitters, receiver = _random_case(rng, PAPER_FORMATION)
    fast = predict_step(current, meas, emitters, receiver, PAPER_FORMATION)

    def degenerate(*_args: object, **_kw: object) -> None:
        raise predict_mod._Degenerate

    monkeypatch.setattr(predict_mod, "_predict_one", degenerate)
    slow = predict_step(current, meas, emitters, receiver, PAPER_FORMATION)
    assert slow.target_local_xy.tolist() == fast.target_local_xy.tolist()
    assert slow.position_estimate_xy.tolist() == fast.position_estimate_xy.tolist()


def _obs_payload(bearings: list[str]) -> bytes:
    return (
        '{"schema":1,"type":"BearingObservation","receiver":3,"round":2,"seq":1,"t_s":5.0,'
        f'"bearings":[{",".join(bearings)}]}}'
    ).encode()


def test_decoded_bearings_equal_constructed_ones() -> None:
    rng = np.random.default_rng(11)
    for _ in range(500):
        n = int(rng.integers(2, 8))
        tracks = rng.permutation(256)[:n]
        emitters = [0, 1, *rng.choice(np.arange(4, 255), size=n - 2, replace=False)]
        bearings = tuple(
            Bearing(
                int(t),
                None if (j > 1 and rng.random() < 0.5) else int(e),
                float(rng.uniform(-MAX_ABS_BEARING_RAD, MAX_ABS_BEARING_RAD)),
            )
            for j, (t, e) in enumerate(zip(tracks, emitters, strict=True))
        )
        obs = BearingObservation(3, 2, 1, float(rng.uniform(0, 1e9)), bearings)
        got = decode(encode(obs), BearingObservation)
        assert got == obs
        assert [type(b.track) for b in got.bearings] == [int] * n
        assert [type(b.bearing_rad) for b in got.bearings] == [float] * n


def test_bearings_the_fast_path_skips_get_the_general_checks() -> None:
    ok = '{"track":1,"emitter":1,"bearing_rad":0.5}'
    # an integer bearing is a valid JSON number: accepted, stored as a float
    got = decode(_obs_payload(['{"track":0,"emitter":0,"bearing_rad":2}', ok]), BearingObservation)
    assert got.bearings[0].bearing_rad == 2.0 and type(got.bearings[0].bearing_rad) is float
    bad = {
        '{"track":0,"emitter":0,"bearing_rad":13.0}': "bearings[0].bearing_rad",
        '{"track":0,"emitter":0,"bearing_rad":1e400}': "bearings[0].bearing_rad",
        '{"track":256,"emitter":0,"bearing_rad":0.1}': "bearings[0].track",
        '{"track":0,"emitter":255,"bearing_rad":0.1}': "bearings[0].emitter",
        '{"track":0,"emitter":true,"bearing_rad":0.1}': "bearings[0].emitter",
        '{"track":0.0,"emitter":0,"bearing_rad":0.1}': "bearings[0].track",
        '{"track":0,"emitter":0,"bearing_rad":"0.1"}': "bearings[0].bearing_rad",
        '{"track":0,"emitter":0}': "bearings[0].bearing_rad",
        '{"track":0,"emitter":0,"bearing_rad":0.1,"x":1}': "bearings[0].x",
        '{"track":0,"track":0,"emitter":0,"bearing_rad":0.1}': "track",
    }
    for raw, field in bad.items():
        with pytest.raises(ProtocolError) as info:
            decode(_obs_payload([raw, ok]), BearingObservation)
        assert info.value.field == field, raw


def test_unknown_and_duplicate_top_level_keys_are_still_named() -> None:
    good = _obs_payload(
        ['{"track":0,"emitter":0,"bearing_rad":0.1}', '{"track":1,"emitter":1,"bearing_rad":0.5}']
    )
    with pytest.raises(ProtocolError) as info:
        decode(good[:-1] + b',"extra":1}', BearingObservation)
    assert info.value.field == "extra"
    with pytest.raises(ProtocolError) as info:
        decode(good[:-1] + b',"seq":2}', BearingObservation)
    assert info.value.field == "seq" and "duplicate" in info.value.reason


def test_perceive_alphas_are_bit_identical_to_wrap_2pi() -> None:
    rng = np.random.default_rng(5)
    edge = [0.0, -0.0, 1e-300, -1e-300, -1e-17, TWO_PI, -TWO_PI, 2 * TWO_PI, math.pi, -math.pi]
    for trial in range(2000):
        n = int(rng.integers(1, 6))
        b = rng.uniform(-4 * math.pi, 4 * math.pi, size=n + 1).tolist()
        if trial % 4 == 0:  # differences that land on or next to a multiple of 2π
            b[1] = b[0] + edge[trial // 4 % len(edge)]
        by_emitter = {e: b[i] for i, e in enumerate(range(n + 1))}
        emitters = tuple(range(1, n + 1))
        want = wrap_2pi(np.array([by_emitter[j] - by_emitter[0] for j in emitters], dtype=float))
        got = alphas(by_emitter, emitters)
        assert got.view(np.int64).tolist() == want.view(np.int64).tolist()


def test_observation_encoding_is_byte_identical_to_the_generic_encoder() -> None:
    rng = np.random.default_rng(17)
    for i in range(1000):
        n = int(rng.integers(2, 17))
        tracks = rng.permutation(256)[:n]
        emitters = rng.permutation(255)[:n]
        receiver = int(rng.integers(0, 255))
        bearings = tuple(
            Bearing(
                int(t),
                None if (rng.random() < 0.3 or e == receiver) else int(e),
                float(rng.uniform(-MAX_ABS_BEARING_RAD, MAX_ABS_BEARING_RAD))
                if i % 3
                else int(rng.integers(-12, 13)),
            )
            for t, e in zip(tracks, emitters, strict=True)
        )
        t_s = float(rng.uniform(-1e12, 1e12)) if i % 2 else int(rng.integers(0, 10**6))
        obs = BearingObservation(receiver, int(rng.integers(0, 2**31)), i, t_s, bearings)
        assert encode(obs) == messages._ENCODER.encode(messages.to_obj(obs)).encode()
        assert decode(encode(obs), BearingObservation) == obs
