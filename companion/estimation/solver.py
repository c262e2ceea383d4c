"""The one nonlinear least-squares problem behind every fix: Gauss-Newton on whitened residuals.

Unknowns ``theta = [x, h, psi]``:

* ``x = [o, d_j for j in offset_ids]``: the receiver's local origin (formation frame) and the
  offsets of the emitters whose position is uncertain, persistent between rounds while the
  emitter does not move. ``x`` has a Gaussian prior given as a square-root information matrix
  (rows ``S (x - mean)``), which may cover only part of ``x`` (a flat prior on ``o`` is a round's
  likelihood alone).
* ``h_j``: each emitter's hover offset in this round (``N(0, hover_std_m^2 I)``), if hover > 0.
* ``psi_s``: each snapshot's heading offset, flat prior (estimated, i.e. profiled out exactly: the
  model is linear in ``psi``, so this is the Schur complement of the heading nuisance).

Residual rows: ``wrap_pi(b_sj - direction(o + l_s -> e_j + d_j + h_j) + psi_s) / sigma`` for every
bearing, then the prior rows. The step is the least-squares solution of the linearised stack
(``numpy.linalg.lstsq``: SVD, so flat directions take a minimum-norm step), halved until the cost
falls. The covariance is the pseudo-inverse of ``J^T J`` at the solution.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.estimation.errors import DegenerateFix
from companion.estimation.model import Snapshot, direction_and_gradient
from protocol.geometry import wrap_pi

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MAX_ITERATIONS = 30
_STEP_TOL_M = 1e-11  # stop when every parameter step is below this (metres / radians)
_MAX_HALVINGS = 12


@dataclass(frozen=True, eq=False)
class Solution:
    """The minimiser and its statistics.

    ``x`` (2 + 2m,) and ``cov_x`` its covariance (marginal over hover and headings);
    ``heading_rad`` (K,) per snapshot; ``cost`` the minimum of the whitened sum of squares (a
    chi-square under the model); ``jtj`` the Gauss-Newton information of every parameter at the
    solution (:func:`origin_information` profiles it to ``o``); ``n_bearings`` and
    ``n_snapshots`` count what was used; ``iterations`` the Gauss-Newton steps taken.
    """

    x: FloatArray
    cov_x: FloatArray
    heading_rad: FloatArray
    cost: float
    jtj: FloatArray
    n_bearings: int
    n_snapshots: int
    iterations: int


@dataclass(frozen=True, eq=False)
class _Layout:
    snap: IntArray  # (M,) snapshot of each bearing
    emitter: IntArray  # (M,) emitter id of each bearing
    bearing: FloatArray  # (M,)
    local: FloatArray  # (M, 2)
    e_xy: FloatArray  # (M, 2) assumed emitter positions
    col_offset: IntArray  # (M,) first column of the emitter's offset in theta, or -1
    col_hover: IntArray  # (M,) first column of the emitter's hover offset, or -1
    n_x: int
    n_h: int
    n_psi: int

    @property
    def n_theta(self) -> int:
        return self.n_x + self.n_h + self.n_psi


def _layout(
    snapshots: Sequence[Snapshot],
    emitter_xy: Mapping[int, tuple[float, float]],
    offset_ids: tuple[int, ...],
    hover_ids: tuple[int, ...],
) -> _Layout:
    snap, em, bear, loc, exy = [], [], [], [], []
    for s, shot in enumerate(snapshots):
        for j, b in zip(shot.emitters, shot.bearings_rad, strict=True):
            snap.append(s)
            em.append(j)
            bear.append(b)
            loc.append(shot.local_xy)
            exy.append(emitter_xy[j])
    n_x = 2 + 2 * len(offset_ids)
    n_h = 2 * len(hover_ids)
    off_col = {j: 2 + 2 * i for i, j in enumerate(offset_ids)}
    hov_col = {j: n_x + 2 * i for i, j in enumerate(hover_ids)}
    return _Layout(
        snap=np.array(snap, dtype=np.int64),
        emitter=np.array(em, dtype=np.int64),
        bearing=np.array(bear, dtype=float),
        local=np.array(loc, dtype=float).reshape(-1, 2),
        e_xy=np.array(exy, dtype=float).reshape(-1, 2),
        col_offset=np.array([off_col.get(j, -1) for j in em], dtype=np.int64),
        col_hover=np.array([hov_col.get(j, -1) for j in em], dtype=np.int64),
        n_x=n_x,
        n_h=n_h,
        n_psi=len(snapshots),
    )


def _emitter_positions(lay: _Layout, theta: FloatArray) -> FloatArray:
    e = lay.e_xy.copy()
    for cols in (lay.col_offset, lay.col_hover):
        m = cols >= 0
        if np.any(m):
            c = cols[m]
            e[m, 0] += theta[c]
            e[m, 1] += theta[c + 1]
    return e


def _bearing_residuals(lay: _Layout, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unwhitened residuals (M,) and the direction gradients w.r.t. the receiver (M, 2)."""
    p = theta[:2][None, :] + lay.local
    direction, g = direction_and_gradient(p, _emitter_positions(lay, theta))
    psi = theta[lay.n_x + lay.n_h + lay.snap]
    return wrap_pi(lay.bearing - direction + psi), g


def initial_headings(lay: _Layout, theta: FloatArray) -> FloatArray:
    """Per-snapshot circular mean of ``direction - bearing`` at ``theta`` (headings ignored)."""
    p = theta[:2][None, :] + lay.local
    direction, _ = direction_and_gradient(p, _emitter_positions(lay, theta))
    d = direction - lay.bearing
    c = np.bincount(lay.snap, weights=np.cos(d), minlength=lay.n_psi)
    s = np.bincount(lay.snap, weights=np.sin(d), minlength=lay.n_psi)
    return np.arctan2(s, c)


def solve(
    snapshots: Sequence[Snapshot],
    emitter_xy: Mapping[int, tuple[float, float]],
    sigma_rad: float,
    x0: FloatArray,
    prior_mean: FloatArray,
    prior_sqrt_info: FloatArray,
    *,
    offset_ids: tuple[int, ...] = (),
    hover_ids: tuple[int, ...] = (),
    hover_std_m: float = 0.0,
    max_iterations: int = MAX_ITERATIONS,
) -> Solution:
    """Minimise the whitened cost (module docstring) from ``x0``.

    ``prior_sqrt_info`` (rows, 2 + 2m) and ``prior_mean`` (2 + 2m,) give the prior rows
    ``S (x - mean)``; ``sigma_rad`` > 0. Raises :class:`DegenerateFix` when a receiver meets an
    emitter or the solution is not finite.
    """
    if not (math.isfinite(sigma_rad) and sigma_rad > 0):
        raise ValueError(f"sigma_rad must be finite and > 0, got {sigma_rad!r}")
    lay = _layout(snapshots, emitter_xy, offset_ids, hover_ids if hover_std_m > 0 else ())
    m = lay.bearing.shape[0]
    n = lay.n_theta
    theta = np.zeros(n)
    theta[: lay.n_x] = x0
    theta[lay.n_x + lay.n_h :] = initial_headings(lay, theta)
    s_prior = np.asarray(prior_sqrt_info, dtype=float)
    mu = np.asarray(prior_mean, dtype=float)
    inv_sigma = 1.0 / sigma_rad
    inv_hover = 1.0 / hover_std_m if lay.n_h else 0.0
    rows = np.arange(m)
    psi_cols = lay.n_x + lay.n_h + lay.snap

    def residual(th: FloatArray) -> tuple[FloatArray, FloatArray]:
        r_b, g = _bearing_residuals(lay, th)
        parts = [r_b * inv_sigma, s_prior @ (th[: lay.n_x] - mu)]
        if lay.n_h:
            parts.append(th[lay.n_x : lay.n_x + lay.n_h] * inv_hover)
        return np.concatenate(parts), g

    def jacobian(g: FloatArray) -> FloatArray:
        n_rows = m + s_prior.shape[0] + lay.n_h
        jac = np.zeros((n_rows, n))
        gs = g * inv_sigma
        jac[:m, 0] = -gs[:, 0]
        jac[:m, 1] = -gs[:, 1]
        for cols in (lay.col_offset, lay.col_hover):
            sel = cols >= 0
            if np.any(sel):
                jac[rows[sel], cols[sel]] = gs[sel, 0]
                jac[rows[sel], cols[sel] + 1] = gs[sel, 1]
        jac[rows, psi_cols] = inv_sigma
        jac[m : m + s_prior.shape[0], : lay.n_x] = s_prior
        if lay.n_h:
            jac[m + s_prior.shape[0] :, lay.n_x : lay.n_x + lay.n_h] = np.eye(lay.n_h) * inv_hover
        return jac

    r, g = residual(theta)
    if not np.all(np.isfinite(g)):
        raise DegenerateFix("a snapshot was taken on an emitter's assumed position")
    cost = float(r @ r)
    it = 0
    for it in range(1, max_iterations + 1):
        jac = jacobian(g)
        step = np.linalg.lstsq(jac, -r, rcond=None)[0]
        if not np.all(np.isfinite(step)):
            raise DegenerateFix("Gauss-Newton step is not finite", iteration=it)
        t = 1.0
        accepted = False
        for _ in range(_MAX_HALVINGS):
            cand = theta + t * step
            r_c, g_c = residual(cand)
            c_c = float(r_c @ r_c)
            if np.all(np.isfinite(g_c)) and c_c <= cost:
                accepted = True
                break
            t *= 0.5
        if not accepted:
            break
        small = float(np.max(np.abs(t * step))) <= _STEP_TOL_M
        theta, r, g, cost = cand, r_c, g_c, c_c
        if small:
            break
    jac = jacobian(g)
    if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(jac))):
        raise DegenerateFix("the solution is not finite", theta=theta.tolist())
    jtj = jac.T @ jac
    cov = _pinv_psd_from_jacobian(jac)
    return Solution(
        x=theta[: lay.n_x].copy(),
        cov_x=cov[: lay.n_x, : lay.n_x],
        heading_rad=theta[lay.n_x + lay.n_h :].copy(),
        cost=cost,
        jtj=jtj[: lay.n_x + lay.n_h + lay.n_psi, : lay.n_x + lay.n_h + lay.n_psi],
        n_bearings=m,
        n_snapshots=lay.n_psi,
        iterations=it,
    )


def _pinv_psd_from_jacobian(jac: FloatArray) -> FloatArray:
    """``pinv(J^T J)`` through the SVD of J (columns scaled first, so metres and radians mix)."""
    scale = np.sqrt(np.sum(jac * jac, axis=0))
    scale = np.where(scale > 0, scale, 1.0)
    js = jac / scale
    _, s, vt = np.linalg.svd(js, full_matrices=False)
    keep = s > s[0] * 1e-13 if s.size else s > 0
    inv = (vt[keep].T / s[keep] ** 2) @ vt[keep]
    return inv / scale[:, None] / scale[None, :]


def origin_information(jtj: FloatArray) -> FloatArray:
    """Information on ``o`` (the first two parameters) with every other parameter profiled out:
    the Schur complement ``A_oo - A_or pinv(A_rr) A_ro`` of ``J^T J``."""
    a_oo = jtj[:2, :2]
    a_or = jtj[:2, 2:]
    a_rr = jtj[2:, 2:]
    if a_rr.size == 0:
        return a_oo.copy()
    scale = np.sqrt(np.diag(a_rr))
    scale = np.where(scale > 0, scale, 1.0)
    rr = a_rr / scale[:, None] / scale[None, :]
    inv = np.linalg.pinv(rr, rcond=1e-13, hermitian=True) / scale[:, None] / scale[None, :]
    info = a_oo - a_or @ inv @ a_or.T
    return 0.5 * (info + info.T)
