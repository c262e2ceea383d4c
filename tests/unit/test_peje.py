"""companion.peje: Eq. 22, the ADNS grid and round, predict mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.peje import (
    InvalidSearchParams,
    SearchParams,
    adns_round,
    adns_round_steps,
    angle_emitters,
    desired_alpha,
    deviation_eval,
    eq22_weights,
    float32_quantize,
    grid_offsets,
    measure_alpha,
    predict_step,
    sequential_measure,
    wrap_angle_diff,
)
from protocol.geometry import PAPER_FORMATION, Formation

pytestmark = pytest.mark.unit

DES = PAPER_FORMATION.all_desired_xy()


def _setup(receiver: int, emitters: tuple[int, ...], offset_xy: tuple[float, float]):
    ids = angle_emitters(emitters, PAPER_FORMATION)
    origin = DES[receiver] + np.asarray(offset_xy)

    def measure(cand: np.ndarray) -> np.ndarray:
        return measure_alpha(origin + cand, DES[0], DES[list(ids)])

    return ids, origin, measure, desired_alpha(receiver, emitters, PAPER_FORMATION)


def test_eq22_weights_weight_fy01_by_n_and_use_one_when_n_is_zero() -> None:
    assert eq22_weights(2).tolist() == [2.0, 1.0, 1.0]
    assert eq22_weights(1).tolist() == [1.0, 1.0]
    w0 = eq22_weights(0)
    assert w0.tolist() == [1.0]
    # With n = 0 the function is not identically zero: it still sees the FY01 angle.
    assert deviation_eval([0.3], [0.1], w0) == pytest.approx(0.04)
    with pytest.raises(ValueError, match="-1"):
        eq22_weights(-1)


def test_deviation_eval_wraps_differences() -> None:
    a = math.radians(359.9)
    b = math.radians(0.1)
    assert deviation_eval([a], [b], [1.0]) == pytest.approx(math.radians(0.2) ** 2)
    d = wrap_angle_diff(np.array([math.pi, -math.pi, 3 * math.pi, 0.5]))
    assert np.allclose(d, [math.pi, math.pi, math.pi, 0.5])
    assert np.all(d > -math.pi) and np.all(d <= math.pi)


def test_deviation_eval_is_zero_at_desired_and_weighted() -> None:
    des = desired_alpha(4, (0, 1, 2, 7), PAPER_FORMATION)
    assert deviation_eval(des, des, eq22_weights(2)) == 0.0
    meas = des + np.array([0.01, 0.02, 0.0])
    assert deviation_eval(meas, des, eq22_weights(2)) == pytest.approx(2 * 1e-4 + 4e-4)


def test_desired_alpha_matches_table7_convention() -> None:
    # Table 7: receiver FY03, emitters FY00 and FY02 give 70 degrees.
    alpha = desired_alpha(3, (0, 1, 2), PAPER_FORMATION)
    assert angle_emitters((0, 1, 2), PAPER_FORMATION) == (1, 2)
    assert math.degrees(alpha[1]) == pytest.approx(70.0)


def test_grid_geometry_matches_section_4_3_2() -> None:
    p = SearchParams(w=4, h=6, step0_m=2.0, eta_inter=0.5, eta_outer=0.8)
    off = grid_offsets(p)
    assert off.shape == ((4 + 1) * (6 + 1), 2)
    assert off[0].tolist() == [-2.0, -3.0] and off[1].tolist() == [-1.0, -3.0]  # x fastest
    assert off[-1].tolist() == [2.0, 3.0]
    assert [0.0, 0.0] in off.tolist()  # current point is a candidate
    assert p.spacing_m(2, 3) == pytest.approx(2.0 * 0.5**2 * 0.8**3)
    # the candidates of refinement k sit at spacing ΔS0 η_inter^k η_outer^k_outer
    gen = adns_round_steps(np.zeros((1, 2)), [0.0], [1.0], 3, p)
    cand = next(gen)
    assert np.allclose(np.diff(np.unique(cand[0, :, 0])), p.spacing_m(0, 3))
    cand = gen.send(np.zeros((1, off.shape[0], 1)))
    assert np.allclose(np.diff(np.unique(cand[0, :, 1])), p.spacing_m(1, 3))


@pytest.mark.parametrize(
    ("field", "value"), [("w", 3), ("h", 0), ("n_inter", 0), ("eta_inter", 1.5), ("step0_m", -1)]
)
def test_search_params_validation_names_the_field(field: str, value: object) -> None:
    with pytest.raises(InvalidSearchParams, match=field):
        SearchParams(**{field: value})


def test_adns_converges_to_known_optimum() -> None:
    receiver, emitters = 5, (0, 1, 3, 8)
    _, origin, measure, des = _setup(receiver, emitters, (6.0, -4.5))
    p = SearchParams()
    local = np.zeros((1, 2))
    for k in range(p.n_adj):
        local, probes = adns_round(local, measure, des, eq22_weights(2), k, p)
        assert probes == p.probes_per_round
    err = np.hypot(*(origin + local[0] - DES[receiver]))
    assert err < p.spacing_m(p.n_inter - 1, p.n_adj - 1)


def test_adns_never_increases_eq22_within_a_round() -> None:
    _, _, measure, des = _setup(7, (0, 1, 4), (-3.0, 2.0))
    w = eq22_weights(1)
    p = SearchParams()
    before = deviation_eval(measure(np.zeros((1, 1, 2)))[0, 0], des, w)
    local, _ = adns_round(np.zeros((1, 2)), measure, des, w, 0, p)
    after = deviation_eval(measure(local[:, None, :])[0, 0], des, w)
    assert after <= before


def test_batch_equals_per_receiver_loop(rng: np.random.Generator) -> None:
    p = SearchParams(n_inter=4)
    cases = [(k, (0, 1, 2 + (k % 3) * 3), tuple(rng.normal(0, 3, 2))) for k in (3, 4, 6, 7)]
    cases = [(k, e if k not in e else (0, 1, 9), off) for k, e, off in cases]
    setups = [_setup(k, e, off) for k, e, off in cases]
    origins = np.stack([s[1] for s in setups])
    ems = np.stack([DES[list(s[0])] for s in setups])
    des = np.stack([s[3] for s in setups])
    w = np.tile(eq22_weights(1), (len(cases), 1))

    def batch_measure(cand: np.ndarray) -> np.ndarray:
        return measure_alpha(origins[:, None] + cand, DES[0], ems[:, None])

    centers = rng.normal(0, 1, (len(cases), 2))
    got, _ = adns_round(centers, batch_measure, des, w, 2, p, float32_quantize)
    for i, (_, _, measure, d) in enumerate(setups):
        one, _ = adns_round(centers[i : i + 1], measure, d, eq22_weights(1), 2, p, float32_quantize)
        assert np.array_equal(one[0], got[i])


def test_sequential_measure_gives_the_same_round_and_float32_targets() -> None:
    ids, origin, measure, des = _setup(2, (0, 1, 5, 6), (2.5, 1.5))
    p = SearchParams()
    visited: list[np.ndarray] = []

    def one(local_xy: np.ndarray) -> np.ndarray:
        visited.append(local_xy.copy())
        return measure_alpha(origin + local_xy, DES[0], DES[list(ids)])

    seq = sequential_measure(one, len(ids))
    a, n = adns_round(np.zeros((1, 2)), seq, des, eq22_weights(2), 1, p, float32_quantize)
    b, _ = adns_round(np.zeros((1, 2)), measure, des, eq22_weights(2), 1, p, float32_quantize)
    assert np.array_equal(a, b)
    assert len(visited) == n == p.probes_per_round
    for v in [*visited, a[0]]:
        assert np.array_equal(v.astype(np.float32).astype(np.float64), v)


def test_measure_shape_is_checked() -> None:
    p = SearchParams()
    with pytest.raises(ValueError, match="shape"):
        adns_round(np.zeros((1, 2)), lambda c: np.zeros((1, 3, 1)), [0.0], [1.0], 0, p)


@pytest.mark.parametrize("emitters", [(0, 1, 4), (0, 1, 4, 8)])
def test_predict_reaches_desired_when_emitters_are_nominal(emitters: tuple[int, ...]) -> None:
    receiver = 6
    ids = angle_emitters(emitters, PAPER_FORMATION)
    true = DES[receiver] + np.array([4.0, -7.0])
    meas = measure_alpha(true, DES[0], DES[list(ids)])
    start_local = np.array([1.5, 2.5])
    step = predict_step(start_local, meas, emitters, receiver, PAPER_FORMATION)
    assert np.allclose(step.position_estimate_xy, true, atol=1e-9)
    new_true = true + (step.target_local_xy - start_local)
    assert np.hypot(*(new_true - DES[receiver])) < 1e-9


def test_predict_with_only_fy00_fy01_moves_onto_the_desired_arc() -> None:
    receiver = 3
    true = DES[receiver] + np.array([3.0, 2.0])
    meas = measure_alpha(true, DES[0], DES[[1]])
    step = predict_step(np.zeros(2), meas, (0, 1), receiver, PAPER_FORMATION)
    new_true = true + step.target_local_xy
    got = measure_alpha(new_true, DES[0], DES[[1]])
    want = desired_alpha(receiver, (0, 1), PAPER_FORMATION)[0]
    # one linearised move: the FY01 angle error shrinks by far (exact only to first order)
    assert abs(got[0] - want) < 0.05 * abs(meas[0] - want)
    assert np.hypot(*(new_true - DES[receiver])) < np.hypot(3.0, 2.0)


def test_predict_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="angles"):
        predict_step(np.zeros(2), [0.1], (0, 1, 4), 3, PAPER_FORMATION)
    with pytest.raises(ValueError, match="finite"):
        predict_step(np.zeros(2), [math.nan, 0.1], (0, 1, 4), 3, PAPER_FORMATION)
    with pytest.raises(ValueError, match="FY00"):
        predict_step(np.zeros(2), [0.1], (1, 4), 3, PAPER_FORMATION)


def test_other_formation_sizes_work() -> None:
    f = Formation(radius_m=50.0, n_circle=6)
    des = f.all_desired_xy()
    true = des[3] + np.array([1.0, -2.0])
    meas = measure_alpha(true, des[0], des[[1, 5]])
    step = predict_step(np.zeros(2), meas, (0, 1, 5), 3, f)
    assert np.hypot(*(true + step.target_local_xy - des[3])) < 1e-9
