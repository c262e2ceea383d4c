"""Fisher information of a receiver's position from one round, batched (pure numpy).

Linearised model of one snapshot: bearing ``b_j = direction(p -> e_j + d_j) - psi + n_j`` with
``n_j ~ N(0, sigma^2)``, ``psi`` a free heading offset and ``d_j ~ N(0, Sigma_j)`` the emitter's
unknown offset, common to the round's K snapshots (emitters stay put during a round). The
information on ``p`` is the Schur complement over ``psi`` and the ``d_j``:

    F = K / sigma^2 * H^T Pi H,      H = [-G, diag(G)],   Pi = I - 1 1^T / E   (psi profiled)
    I_p = F_pp - F_pd Sigma (F_dd Sigma + I)^-1 F_dp                              (d profiled)

(``G`` the direction gradients ``(d_y, -d_x)/|d|^2``). The Sigma form needs no inverse of Sigma,
so exact emitters (``Sigma_j = 0``, FY00 and FY01) are handled as they are. With every
``Sigma_j = 0`` this is the Cramer-Rao information of the issue's bound.

:func:`round_information_full` is ``F`` itself (on ``[p, d_1..d_E]``, optionally with a per-round
hover profiled), :func:`round_information` its Schur complement onto ``p``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def direction_gradients(receiver_xy: ArrayLike, emitter_xy: ArrayLike) -> FloatArray:
    """``(d_y, -d_x)/|d|^2``, d = e - p: receiver (..., 2), emitters (..., E, 2) -> (..., E, 2)."""
    p = np.asarray(receiver_xy, dtype=float)[..., None, :]
    d = np.asarray(emitter_xy, dtype=float) - p
    n2 = d[..., 0] ** 2 + d[..., 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([d[..., 1] / n2, -d[..., 0] / n2], axis=-1)


def round_information_full(
    receiver_xy: ArrayLike,
    emitter_xy: ArrayLike,
    noise_std_rad: float,
    snapshots: int = 1,
    mask: ArrayLike | None = None,
    hover_std_m: float = 0.0,
) -> FloatArray:
    """Information (..., 2 + 2E, 2 + 2E) on ``[p, d_1..d_E]`` (receiver position, emitter
    offsets) from one round of ``snapshots`` identical snapshots, headings profiled and, with
    ``hover_std_m`` > 0, each emitter's per-round hover ``N(0, hover^2 I)`` too.

    ``receiver_xy`` (..., 2); ``emitter_xy`` (..., E, 2); ``mask`` (..., E) which emitters are
    heard (default all; unheard rows and columns are zero).
    """
    g = direction_gradients(receiver_xy, emitter_xy)
    shape = g.shape[:-1]  # (..., E)
    m = np.ones(shape, dtype=bool) if mask is None else np.broadcast_to(np.asarray(mask), shape)
    mf = m.astype(float)
    g = np.where(m[..., None], g, 0.0)
    n_heard = np.sum(mf, axis=-1)
    w = snapshots / noise_std_rad**2
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_n = np.where(n_heard > 0, 1.0 / n_heard, 0.0)
    e = shape[-1]
    # Pi = diag(m) - m m^T / n: the heading profiled out
    pi = mf[..., :, None] * np.eye(e) - mf[..., :, None] * mf[..., None, :] * inv_n[..., None, None]
    pg = np.einsum("...ij,...jb->...ijb", pi, g)  # Pi_ij g_jb
    lead = shape[:-1]
    f = np.zeros((*lead, 2 + 2 * e, 2 + 2 * e))
    # H = [-G, blockdiag(g_j)]: F_pp = G^T Pi G, F_pd = -g_i Pi_ij g_j, F_dd = g_i Pi_ij g_j
    f[..., :2, :2] = w * np.einsum("...ia,...ijb->...ab", g, pg)
    f_pd = -w * np.einsum("...ia,...ijb->...ajb", g, pg).reshape(*lead, 2, 2 * e)
    f[..., :2, 2:] = f_pd
    f[..., 2:, :2] = np.swapaxes(f_pd, -1, -2)
    f_dd = w * np.einsum("...ia,...ijb->...iajb", g, pg).reshape(*lead, 2 * e, 2 * e)
    f[..., 2:, 2:] = f_dd
    if hover_std_m > 0:
        # the hover h_j has the columns of d_j: profile it with its prior hover^-2 I
        f_xh = f[..., :, 2:]
        a = f_dd + np.eye(2 * e) / hover_std_m**2
        f = f - f_xh @ np.linalg.solve(a, np.swapaxes(f_xh, -1, -2))
    return 0.5 * (f + np.swapaxes(f, -1, -2))


def round_information(
    receiver_xy: ArrayLike,
    emitter_xy: ArrayLike,
    noise_std_rad: float,
    snapshots: int = 1,
    emitter_cov_m2: ArrayLike | None = None,
    mask: ArrayLike | None = None,
    hover_std_m: float = 0.0,
) -> FloatArray:
    """Information (..., 2, 2) on the receiver's position from one round (module docstring):
    :func:`round_information_full` with the emitter offsets profiled under their priors
    ``emitter_cov_m2`` (..., E, 2, 2) (None: exact emitters)."""
    f = round_information_full(receiver_xy, emitter_xy, noise_std_rad, snapshots, mask, hover_std_m)
    f_pp = f[..., :2, :2]
    if emitter_cov_m2 is None:
        return f_pp.copy()
    e = (f.shape[-1] - 2) // 2
    shape = (*f.shape[:-2], e)
    cov = np.broadcast_to(np.asarray(emitter_cov_m2, dtype=float), (*shape, 2, 2))
    sig = np.zeros((*shape[:-1], 2 * e, 2 * e))
    for j in range(e):
        sig[..., 2 * j : 2 * j + 2, 2 * j : 2 * j + 2] = cov[..., j, :, :]
    f_pd = f[..., :2, 2:]
    a = f[..., 2:, 2:] @ sig + np.eye(2 * e)
    # Sigma (F_dd Sigma + I)^-1 = (Sigma^-1 + F_dd)^-1 without inverting Sigma
    x = np.swapaxes(np.linalg.solve(np.swapaxes(a, -1, -2), np.swapaxes(sig, -1, -2)), -1, -2)
    info = f_pp - f_pd @ x @ np.swapaxes(f_pd, -1, -2)
    return 0.5 * (info + np.swapaxes(info, -1, -2))


def linearisation_variance_m2(
    receiver_trace_m2: ArrayLike, emitter_trace_m2: ArrayLike, distance_m: ArrayLike, factor: float
) -> FloatArray:
    """Extra variance (m^2, per axis) of an emitter's offset that covers the linearisation error.

    A bearing is linearised where receiver and emitter are believed to be; they are off by
    errors of variance ``receiver_trace_m2 + emitter_trace_m2`` (traces of their covariances),
    which changes the direction by a second-order term ~ ``trace / (2 rho^2)`` and the Jacobian by
    a relative ``sqrt(trace) / rho``. Both are covered by an isotropic offset of std
    ``factor * trace / rho``: negligible once the drones are within a metre (1e-4 m at 1 m,
    100 m), dominant in the first rounds when the start errors are metres and sigma is small,
    which keeps a small-noise fused estimate from trusting its first, linearisation-biased
    rounds (``docs/noise.md``)."""
    t = np.asarray(receiver_trace_m2, dtype=float) + np.asarray(emitter_trace_m2, dtype=float)
    rho = np.asarray(distance_m, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = (factor * t / rho) ** 2
    return np.where(np.isfinite(v), v, 0.0)


def rms_from_information(info: ArrayLike) -> FloatArray:
    """``sqrt(trace(info^-1))`` per (..., 2, 2) matrix; ``inf`` where it is singular."""
    i = np.asarray(info, dtype=float)
    det = i[..., 0, 0] * i[..., 1, 1] - i[..., 0, 1] * i[..., 1, 0]
    tr = i[..., 0, 0] + i[..., 1, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.sqrt(tr / det)
    ok = (det > 1e-12 * tr * tr) & np.isfinite(out)
    return np.where(ok, out, np.inf)


def inv2(a: ArrayLike) -> FloatArray:
    """Inverse of (..., 2, 2) matrices in closed form."""
    m = np.asarray(a, dtype=float)
    det = m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0]
    out = np.empty_like(m)
    out[..., 0, 0] = m[..., 1, 1]
    out[..., 1, 1] = m[..., 0, 0]
    out[..., 0, 1] = -m[..., 0, 1]
    out[..., 1, 0] = -m[..., 1, 0]
    return out / det[..., None, None]
