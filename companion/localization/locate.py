"""General bearing-only localization: any known emitter positions, two or more angles.

Model. The receiver p measures, for each emitter ``e_j``, the bearing angle
``alpha_j = bearing_angle(p, ref, e_j)``: the angle turned counter-clockwise at p from the line to
the reference emitter ``ref`` (FY00 in the paper) to the line to ``e_j``. Each angle puts p on an
arc of a circle through ``ref`` and ``e_j`` (the inscribed-angle construction of §4.1, Fig. 2).

Closed form (exact with two angles). Write points as complex numbers relative to ``ref`` and invert
about it: ``w = 1/(p - ref)``, ``A_j = e_j - ref``. Then
``(A_j - (p-ref)) / (-(p-ref)) = 1 - A_j w`` has argument ``alpha_j``, i.e.
``Im((1 - A_j w) exp(-i alpha_j)) = 0``: every circle through ``ref`` becomes a straight line in w
and the circle intersection of Fig. 2 becomes one 2x2 *linear* system (``>2`` angles: linear least
squares). ``p = ref + 1/w``.

Refinement. From that start, Gauss-Newton / Levenberg-Marquardt on the wrapped angle residuals
``wrap_pi(bearing_angle(p, ref, e_j) - alpha_j)`` (one or two Newton steps polish the exact case to
rounding; with more angles it is the least-squares fit in angle space, residual returned).

Degenerate: the linear system is singular when the circles coincide (p on one circle with ``ref``
and every emitter, e.g. collinear emitters with p on their line), or ``w = 0`` (p "at infinity":
on a line through all emitters). :class:`DegenerateGeometry` is raised there.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.localization.errors import DegenerateGeometry, DuplicateEmitter, InvalidAngle
from companion.localization.validation import check_angles
from protocol.geometry import PAPER_FORMATION, Formation, wrap_2pi, wrap_pi

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Singular-value ratio of the (row-normalised) linear system below which the circles coincide.
DEGENERATE_SINGULAR_RATIO = 1e-9


@dataclass(frozen=True)
class LocateResult:
    """A position fix. ``residual_rad`` is the RMS wrapped angle residual (0 for two angles).

    ``residuals_rad`` are the per-angle residuals ``model - measured``; ``condition`` is the
    Jacobian's singular-value ratio max/min (large = ill-conditioned); ``position_std_per_rad_m``
    is the 1-sigma position error (largest axis) per radian of bearing noise.
    """

    xy: tuple[float, float]
    residual_rad: float
    n_angles: int
    residuals_rad: tuple[float, ...]
    condition: float
    position_std_per_rad_m: float

    @property
    def xy_array(self) -> FloatArray:
        return np.array(self.xy)


@dataclass(frozen=True)
class BatchFix:
    """Vectorised fixes for ``B`` problems (internal use by identification and benchmarks)."""

    xy: FloatArray  # (B, 2), NaN where degenerate
    residuals_rad: FloatArray  # (B, m)
    degenerate: BoolArray  # (B,)
    position_std_per_rad_m: FloatArray  # (B,)
    condition: FloatArray  # (B,)


def _predicted(p: FloatArray, ref: FloatArray, em: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Model angles (B, m) and Jacobian (B, m, 2) at points p (B, 2) (inf/NaN at an emitter)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _predicted_raw(p, ref, em)


def _predicted_raw(p: FloatArray, ref: FloatArray, em: FloatArray) -> tuple[FloatArray, FloatArray]:
    d = em - p[:, None, :]
    d0 = ref - p
    phi = np.arctan2(d[..., 1], d[..., 0])
    phi0 = np.arctan2(d0[..., 1], d0[..., 0])
    n2 = d[..., 0] ** 2 + d[..., 1] ** 2
    n20 = d0[..., 0] ** 2 + d0[..., 1] ** 2
    grad = np.stack([d[..., 1] / n2, -d[..., 0] / n2], axis=-1)
    grad0 = np.stack([d0[..., 1] / n20, -d0[..., 0] / n20], axis=-1)
    return phi - phi0[:, None], grad - grad0[:, None, :]


def _solve2(n: FloatArray, g: FloatArray) -> FloatArray:
    """Solve batched 2x2 symmetric systems ``n x = g``."""
    det = n[:, 0, 0] * n[:, 1, 1] - n[:, 0, 1] * n[:, 1, 0]
    x0 = (n[:, 1, 1] * g[:, 0] - n[:, 0, 1] * g[:, 1]) / det
    x1 = (n[:, 0, 0] * g[:, 1] - n[:, 1, 0] * g[:, 0]) / det
    return np.stack([x0, x1], axis=-1)


def _singular_ratio(n: FloatArray) -> FloatArray:
    """sqrt(lambda_min / lambda_max) of batched 2x2 symmetric PSD matrices."""
    tr = n[:, 0, 0] + n[:, 1, 1]
    det = n[:, 0, 0] * n[:, 1, 1] - n[:, 0, 1] ** 2
    disc = np.sqrt(np.maximum(tr * tr / 4.0 - det, 0.0))
    lmax = tr / 2.0 + disc
    lmin = np.maximum(det / np.where(lmax > 0, lmax, 1.0), 0.0)
    return np.sqrt(lmin / np.where(lmax > 0, lmax, 1.0))


def linear_start(
    ref: FloatArray, em: FloatArray, alphas: FloatArray
) -> tuple[FloatArray, BoolArray]:
    """The inversion closed form: exact for two angles, linear least squares for more.

    ``ref`` (2,), ``em`` (B, m, 2), ``alphas`` (B, m). Returns points (B, 2) and a degenerate mask.
    """
    a = em - ref
    scale = np.hypot(a[..., 0], a[..., 1])
    c_re, c_im = np.cos(alphas), -np.sin(alphas)
    g_re = a[..., 0] * c_re - a[..., 1] * c_im
    g_im = a[..., 0] * c_im + a[..., 1] * c_re
    # Row j: Im(g_j w) = g_im * w_re + g_re * w_im = Im(exp(-i alpha_j)). The unknown is w * s with
    # s a length of the problem, so rows and unknown are O(1).
    s = scale.mean(axis=-1)
    rows = np.stack([g_im, g_re], axis=-1) / s[:, None, None]
    rhs = c_im
    nmat = np.einsum("bmi,bmj->bij", rows, rows)
    g = np.einsum("bmi,bm->bi", rows, rhs)
    ratio = _singular_ratio(nmat)
    degenerate = ratio < DEGENERATE_SINGULAR_RATIO
    with np.errstate(divide="ignore", invalid="ignore"):
        wvec = _solve2(np.where(degenerate[:, None, None], np.eye(2), nmat), g)
        w = (wvec[:, 0] + 1j * wvec[:, 1]) / s
        tiny = np.abs(w) * s < 1e-12
        z = 1.0 / np.where(tiny, 1.0, w)
    degenerate = degenerate | tiny
    p = ref + np.stack([z.real, z.imag], axis=-1)
    p[degenerate] = np.nan
    return p, degenerate


def refine(
    ref: FloatArray, em: FloatArray, alphas: FloatArray, p0: FloatArray, max_iter: int = 30
) -> tuple[FloatArray, FloatArray]:
    """Levenberg-Marquardt on wrapped angle residuals from starts p0 (B, 2).

    Returns the points (B, 2) and their residuals (B, m).
    """
    p = p0.copy()
    pred, jac = _predicted(p, ref, em)
    r = wrap_pi(pred - alphas)
    cost = np.einsum("bm,bm->b", r, r)
    lam = np.zeros(len(p))
    scale = np.hypot(*(em - ref).reshape(-1, 2).T).max() if em.size else 1.0
    active = np.isfinite(cost)
    for _ in range(max_iter):
        if not active.any():
            break
        jtj = np.einsum("bmi,bmj->bij", jac, jac)
        jtr = np.einsum("bmi,bm->bi", jac, r)
        damp = jtj + (lam * (jtj[:, 0, 0] + jtj[:, 1, 1]))[:, None, None] * np.eye(2)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = -_solve2(damp, jtr)
        step[~active] = 0.0
        step[~np.isfinite(step).all(axis=1)] = 0.0
        p_new = p + step
        pred_n, jac_n = _predicted(p_new, ref, em)
        r_n = wrap_pi(pred_n - alphas)
        cost_n = np.einsum("bm,bm->b", r_n, r_n)
        better = (cost_n <= cost) & active
        p[better] = p_new[better]
        r[better] = r_n[better]
        jac[better] = jac_n[better]
        step_len = np.hypot(step[:, 0], step[:, 1])
        converged = better & ((step_len < 1e-15 * scale) | (cost_n == 0.0))
        converged |= better & (cost - cost_n <= 1e-30)
        cost = np.where(better, cost_n, cost)
        lam = np.where(better, lam * 0.1, np.maximum(lam * 10.0, 1e-9))
        stuck = ~better & (lam > 1e8)
        active &= ~(converged | stuck)
    return p, r


def solve_batch(
    reference_xy: ArrayLike, emitter_xys: ArrayLike, alphas_rad: ArrayLike, max_iter: int = 30
) -> BatchFix:
    """Vectorised locate for B problems sharing ``reference_xy``: ``emitter_xys`` (B, m, 2) and
    ``alphas_rad`` (B, m). No validation beyond shapes; degenerate rows come back NaN."""
    ref = np.asarray(reference_xy, dtype=float)
    em = np.asarray(emitter_xys, dtype=float)
    al = wrap_2pi(np.asarray(alphas_rad, dtype=float))
    p0, degenerate = linear_start(ref, em, al)
    p = p0.copy()
    ok = ~degenerate
    res = np.full(al.shape, np.nan)
    if ok.any():
        p[ok], res[ok] = refine(ref, em[ok], al[ok], p0[ok], max_iter)
    _, jac = _predicted(np.where(ok[:, None], p, 0.0 * ref + 1.0), ref, em)
    jtj = np.einsum("bmi,bmj->bij", jac, jac)
    ratio = _singular_ratio(jtj)
    tr = jtj[:, 0, 0] + jtj[:, 1, 1]
    det = jtj[:, 0, 0] * jtj[:, 1, 1] - jtj[:, 0, 1] ** 2
    lmin = tr / 2.0 - np.sqrt(np.maximum(tr * tr / 4.0 - det, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        std = np.where(lmin > 0, 1.0 / np.sqrt(np.abs(lmin)), np.inf)
        cond = np.where(ratio > 0, 1.0 / ratio, np.inf)
    std[degenerate] = np.nan
    cond[degenerate] = np.inf
    return BatchFix(p, res, degenerate, std, cond)


def _as_points(name: str, value: ArrayLike, count: int | None = None) -> FloatArray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of (x, y) points, got {value!r}") from exc
    if a.ndim == 1 and count is None:
        if a.shape != (2,):
            raise ValueError(f"{name} must be an (x, y) point, got shape {a.shape}")
    elif a.ndim != 2 or a.shape[1] != 2 or (count is not None and a.shape[0] != count):
        want = f"({count}, 2)" if count is not None else "(m, 2)"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite, got {a.tolist()!r}")
    return a


def locate(
    reference_xy: ArrayLike,
    emitter_xys: ArrayLike,
    alphas_rad: ArrayLike,
    initial_xy: ArrayLike | None = None,
) -> LocateResult:
    """Fix the receiver from ``m >= 2`` bearing angles to emitters at known positions.

    ``alphas_rad[j] = bearing_angle(p, reference_xy, emitter_xys[j])`` (counter-clockwise from the
    line to the reference emitter to the line to emitter j, any real value, wrapped internally).
    Exact with two angles, least squares with more. ``initial_xy`` (optional) is tried as a second
    start; the better fit wins. Raises :class:`InvalidAngle`, ``ValueError`` for bad points,
    :class:`DuplicateEmitter` and :class:`DegenerateGeometry`.
    """
    ref = _as_points("reference_xy", reference_xy)
    em = _as_points("emitter_xys", emitter_xys)
    al = check_angles("alphas_rad", alphas_rad)
    if al.ndim != 1 or al.shape[0] != em.shape[0]:
        raise ValueError(
            f"alphas_rad must have one angle per emitter ({em.shape[0]}), got shape {al.shape}"
        )
    if em.shape[0] < 2:
        raise DegenerateGeometry(
            "need at least two angles (three emitters with the reference)", n_angles=em.shape[0]
        )
    scale = float(np.abs(em - ref).max())
    for j in range(em.shape[0]):
        if np.hypot(*(em[j] - ref)) <= 1e-12 * max(scale, 1.0):
            raise DuplicateEmitter(em[j].tolist(), "coincides with the reference emitter")
        for k in range(j):
            if np.hypot(*(em[j] - em[k])) <= 1e-12 * max(scale, 1.0):
                raise DuplicateEmitter(em[j].tolist(), f"given twice (entries {k} and {j})")
    fix = solve_batch(ref, em[None], al[None])
    if fix.degenerate[0]:
        raise DegenerateGeometry(
            "the angles do not fix a point (coincident circles or receiver collinear with "
            "the emitters)",
            reference_xy=ref.tolist(),
            emitter_xys=em.tolist(),
            alphas_rad=al.tolist(),
        )
    xy, res = fix.xy[0], fix.residuals_rad[0]
    if initial_xy is not None:
        p1 = _as_points("initial_xy", initial_xy)
        p_alt, r_alt = refine(ref, em[None], wrap_2pi(al)[None], p1[None])
        if float(np.sum(r_alt[0] ** 2)) < float(np.sum(res**2)):
            xy, res = p_alt[0], r_alt[0]
    return LocateResult(
        xy=(float(xy[0]), float(xy[1])),
        residual_rad=float(np.sqrt(np.mean(res**2))),
        n_angles=int(em.shape[0]),
        residuals_rad=tuple(float(x) for x in res),
        condition=float(fix.condition[0]),
        position_std_per_rad_m=float(fix.position_std_per_rad_m[0]),
    )


def alphas_from_bearings(reference_bearing_rad: float, bearings_rad: ArrayLike) -> FloatArray:
    """Body-frame bearings (unknown common heading offset) to bearing angles from the reference.

    Bearings are directions counter-clockwise (the formation's handedness) in the body frame:
    ``alpha_j = wrap_2pi(bearing_j - bearing_ref)``; the offset cancels.
    """
    b0 = check_angles("reference_bearing_rad", reference_bearing_rad)
    b = check_angles("bearings_rad", bearings_rad)
    return wrap_2pi(b - b0)


def locate_from_bearings(
    reference_xy: ArrayLike,
    reference_bearing_rad: float,
    emitter_xys: ArrayLike,
    bearings_rad: ArrayLike,
    initial_xy: ArrayLike | None = None,
) -> LocateResult:
    """:func:`locate` from raw body-frame bearings (only differences count)."""
    return locate(
        reference_xy,
        emitter_xys,
        alphas_from_bearings(reference_bearing_rad, bearings_rad),
        initial_xy,
    )


def locate_in_formation(
    bearings_by_emitter: Mapping[int, float],
    formation: Formation = PAPER_FORMATION,
    receiver: int | None = None,
    emitter_xys: Mapping[int, Sequence[float]] | None = None,
    initial_xy: ArrayLike | None = None,
) -> LocateResult:
    """Fix from one observation whose emitter numbers are known: ``{emitter id: bearing_rad}``.

    FY00 is the reference and must be present, plus at least two other emitters. Emitters sit at
    their desired places unless ``emitter_xys`` gives a position for them. ``receiver`` (optional)
    is checked not to be among the emitters. The result is in the formation frame.
    """
    ids = [formation.check_id(k) for k in bearings_by_emitter]
    if 0 not in ids:
        raise DegenerateGeometry("FY00 (the reference emitter) is not among the bearings", ids=ids)
    if receiver is not None:
        rid = formation.check_id(receiver)
        if rid in ids:
            from companion.localization.errors import InvalidEmitter

            raise InvalidEmitter(rid, formation.n_drones, "the receiver cannot be an emitter")
    for k, b in bearings_by_emitter.items():
        if isinstance(b, bool) or not isinstance(b, int | float) or not math.isfinite(float(b)):
            raise InvalidAngle(f"bearing of emitter {k}", b)
    others = sorted(k for k in ids if k != 0)

    def pos(k: int) -> FloatArray:
        if emitter_xys is not None and k in emitter_xys:
            return _as_points(f"emitter_xys[{k}]", emitter_xys[k])
        return formation.desired_xy(k)

    return locate_from_bearings(
        pos(0),
        float(bearings_by_emitter[0]),
        np.stack([pos(k) for k in others]),
        [float(bearings_by_emitter[k]) for k in others],
        initial_xy,
    )
