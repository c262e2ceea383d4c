"""Fast paths give the same answers as the general forms they shortcut.

* ``companion.peje.predict_step`` for one receiver runs in Python floats (``_predict_one``); it
  must be bit-identical to the batched numpy form ``predict_targets_batch`` the planner uses, so
  that live predict-mode rounds stay equal to the plan.
"""

from __future__ import annotations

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
from protocol.geometry import PAPER_FORMATION, Formation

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
