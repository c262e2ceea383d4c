"""How uncertain is each emitter, and how is its error tied to mine? A covariance model of the
whole formation's estimation errors, computed from the schedule alone.

Why. A receiver assumes an emitter sits at its desired place, but the emitter is converging too:
before it has received it is where it started (Table 9: up to 12 m off), afterwards it is off by
its own estimation error ``e_j`` (it flew to ``desired - o_hat_j``, so its true place is
``desired_j - e_j``). Worse, ``e_j`` is built from bearings to drones that were themselves off,
among them, often, the receiver: ``e_j`` and the receiver's own error ``e_k`` are correlated.
Treating them as independent makes every receiver over-confident: measured on Table 9 at
0.1 degrees (10 seeds, ``benchmarks/noise_accuracy.py --ablations``), mean NEES 3.33 and 76 %
inside the 2-sigma ellipse with independent emitter errors, 1.69 and 90 % with this model.

What. In the linearised model at the desired geometry the errors of all the drones' estimates
are linear in the start offsets, the bearing noise and the hover, and their joint covariance
``Sigma`` (2(N-2) x 2(N-2), FY00 and FY01 exact) evolves deterministically with the schedule:
every companion sees the announcements and computes the same ``Sigma``. Round r:

* every drone's origin drifts: ``Sigma += odometry_drift_m^2 I``;
* receiver k's prior on ``x = [o_k, d_J]`` (its origin, the offsets of the emitters J it hears)
  has error ``eps = [e_k, e_J - h_J]`` (``h`` the emitters' hover this round, ``N(0, hover^2)``,
  common to every receiver) with covariance ``Pi_k = T_k Sigma_aug T_k^T``;
* it fuses the round's information ``F_k``
  (:func:`companion.estimation.information.round_information_full`): posterior
  ``P_k = (I + Pi_k F_k)^-1 Pi_k``, error ``eps' = (I + Pi_k F_k)^-1 eps + P_k H^T W n``;
* so ``e_k' = L_k T_k [e; h] + nu_k`` with ``L_k`` the first two rows of ``(I + Pi_k F_k)^-1``
  and ``cov(nu_k) = (P_k F_k P_k)[o, o]``, independent between receivers, and
  ``Sigma' = M Sigma_aug M^T + blockdiag(cov nu_k)``.

The companion's estimator (:func:`companion.estimation.fuse_round`) uses ``Pi_k``
(:meth:`NetworkState.joint_prior`) as the prior of its MAP, so its gains are the model's and its
errors follow the model: the model is the covariance of what the estimators actually do. Only the
means (``o_hat_k``) depend on data, and each drone keeps its own.

:func:`advance_covariances` is the same update batched over C schedules, which makes the
noise-aware schedule fitness (``simhost.planner.noise_fitness``) cheap.

Not modelled: a drone that holds instead of moving (the control deadband), or rejects a round; a
drone's estimator widens its own prior when its own covariance says it knows less than the model
(a rejected round, a reset). A drone that held an ambiguous identification (withheld emitter
numbers) can be left out of a round (:func:`advance_network` ``receivers``); the companions do
not (measured in docs/noise.md, "Running it in a companion": with the fused-prior resolution
three in four such rounds are identified, and counting every drone converges better).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.estimation.information import direction_gradients, linearisation_variance_m2
from companion.estimation.model import NEVER_MOVED, EmitterBelief, JointPrior
from protocol.geometry import Formation

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class NetworkModel:
    """Parameters of the formation covariance model (module docstring). ``miss_probability``:
    the chance a bearing is missed (the model cannot know which, so it counts the expected
    information; the receiver itself fuses what it heard)."""

    formation: Formation
    noise_std_rad: float
    snapshots: int = 1
    start_std_m: float = 10.0
    hover_std_m: float = 0.0
    odometry_drift_m: float = 0.0
    min_noise_std_rad: float = 1e-9
    linearisation_factor: float = 1.0
    miss_probability: float = 0.0

    def __post_init__(self) -> None:
        for name in ("noise_std_rad", "hover_std_m", "odometry_drift_m", "linearisation_factor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if not 0.0 <= self.miss_probability < 1.0:
            raise ValueError(f"miss_probability must be in [0, 1), got {self.miss_probability}")
        if not (math.isfinite(self.start_std_m) and self.start_std_m > 0):
            raise ValueError(f"start_std_m must be finite and > 0, got {self.start_std_m!r}")
        if self.snapshots < 1:
            raise ValueError(f"snapshots must be >= 1, got {self.snapshots}")

    @property
    def sigma_rad(self) -> float:
        """The bearing noise the model updates with: the configured one (floored), widened by
        ``1/sqrt(1 - miss_probability)`` so a round carries its expected information."""
        return max(self.noise_std_rad, self.min_noise_std_rad) / math.sqrt(
            1.0 - self.miss_probability
        )

    @property
    def circle(self) -> tuple[int, ...]:
        """The drones whose errors the model carries (all but FY00 and FY01)."""
        return tuple(self.formation.non_reference_ids)

    def index(self, drone: int) -> int | None:
        """Row block of ``drone`` in ``Sigma`` (None for FY00 and FY01)."""
        k = self.formation.check_id(drone)
        return None if self.formation.is_reference(k) else k - len(self.formation.references)

    def initial_covariance(self) -> FloatArray:
        m = 2 * len(self.circle)
        return np.eye(m) * self.start_std_m**2


@dataclass(frozen=True, eq=False)
class NetworkState:
    """``cov`` (2M, 2M): joint covariance of the M circle drones' origin errors (in
    :attr:`NetworkModel.circle` order); ``epochs`` (N,) the round of each drone's last move
    (:data:`NEVER_MOVED` before the first); ``rounds`` advanced."""

    model: NetworkModel
    cov: FloatArray
    epochs: tuple[int, ...]
    rounds: int = 0

    def own_cov(self, drone: int) -> FloatArray:
        """(2, 2) modelled error covariance of ``drone``'s origin (0 for FY00 and FY01)."""
        i = self.model.index(drone)
        if i is None:
            return np.zeros((2, 2))
        return self.cov[2 * i : 2 * i + 2, 2 * i : 2 * i + 2].copy()

    def belief(self, drone: int) -> EmitterBelief:
        """``drone`` as an emitter: at its desired place, covariance from the model."""
        f = self.model.formation
        return EmitterBelief(tuple(f.desired_xy(drone)), self.own_cov(drone), self.epochs[drone])

    def beliefs(self, emitters: Iterable[int]) -> dict[int, EmitterBelief]:
        return {int(j): self.belief(int(j)) for j in emitters}

    def joint_prior(self, receiver: int, emitters: Iterable[int]) -> JointPrior:
        """Receiver's prior covariance of ``[o_k, d_j...]`` errors for this round's emitters:
        every circle emitter, and FY00/FY01 too when the model has hover (their offset is then
        the hover alone). The linearisation term is not included: the estimator adds it for the
        geometry it solves at (:func:`linearisation_variance_m2`)."""
        m = self.model
        k = m.index(receiver)
        if k is None:
            raise ValueError(f"FY0{receiver} never receives")
        hover2 = m.hover_std_m**2
        ids = tuple(
            int(j)
            for j in sorted(set(emitters))
            if j != receiver and (m.index(j) is not None or hover2 > 0)
        )
        blocks = [k] + [m.index(j) for j in ids]
        n = 2 + 2 * len(ids)
        cov = np.zeros((n, n))
        for a, ia in enumerate(blocks):
            for b, ib in enumerate(blocks):
                if ia is not None and ib is not None:
                    cov[2 * a : 2 * a + 2, 2 * b : 2 * b + 2] = self.cov[
                        2 * ia : 2 * ia + 2, 2 * ib : 2 * ib + 2
                    ]
        cov[2:, 2:] += np.eye(n - 2) * hover2
        return JointPrior(offset_ids=ids, cov=0.5 * (cov + cov.T))


def initial_network_state(model: NetworkModel) -> NetworkState:
    n = model.formation.n_drones
    return NetworkState(model, model.initial_covariance(), (NEVER_MOVED,) * n, 0)


def emitter_arrays(
    schedule_rounds: Sequence[Sequence[int]], n_drones: int
) -> tuple[IntArray, BoolArray]:
    """Pad each round's emitters to a common width: ``(idx (R, E), mask (R, E))``."""
    width = max((len(e) for e in schedule_rounds), default=0)
    idx = np.zeros((len(schedule_rounds), width), dtype=np.int64)
    mask = np.zeros((len(schedule_rounds), width), dtype=bool)
    for r, em in enumerate(schedule_rounds):
        ids = sorted({int(j) for j in em})
        if any(not 0 <= j < n_drones for j in ids):
            raise ValueError(f"round {r}: emitters {ids} outside 0..{n_drones - 1}")
        idx[r, : len(ids)] = ids
        mask[r, : len(ids)] = True
    return idx, mask


def advance_covariances(
    cov: FloatArray,
    emitter_idx: IntArray,
    emitter_mask: BoolArray,
    model: NetworkModel,
    desired_xy: FloatArray | None = None,
    receiver_mask: BoolArray | None = None,
) -> tuple[FloatArray, BoolArray]:
    """One round for C schedules at once (module docstring).

    ``cov`` (C, 2M, 2M) before the round; ``emitter_idx``/``emitter_mask`` (C, E) the round's
    emitters of each schedule. Returns ``(cov after (C, 2M, 2M), receivers (C, N))``: the
    receivers are the circle drones that do not emit, in rounds with at least two emitters,
    and, with ``receiver_mask`` (C, N), only those it marks (the others are modelled as holding:
    their errors unchanged; see :func:`advance_network`).
    """
    f = model.formation
    des = f.all_desired_xy() if desired_xy is None else desired_xy
    n = f.n_drones
    c, m2 = cov.shape[:2]
    e = emitter_idx.shape[1]
    n_ref = len(f.references)
    out = cov.copy()
    if model.odometry_drift_m > 0:
        out = out + np.eye(m2) * model.odometry_drift_m**2
    emits = np.zeros((c, n), dtype=bool)
    rows = np.repeat(np.arange(c)[:, None], e, axis=1)
    emits[rows[emitter_mask], emitter_idx[emitter_mask]] = True
    recv = ~emits & (np.sum(emitter_mask, axis=1) >= 2)[:, None]
    recv[:, :n_ref] = False
    if receiver_mask is not None:
        recv &= np.asarray(receiver_mask, dtype=bool)
    if not np.any(recv):
        return out, recv
    # augmented error vector z = [e (2M), h (2E)]; T_k maps z to eps_k = [e_k, e_J - h_J]
    hover2 = model.hover_std_m**2
    mz = m2 + 2 * e
    sig_aug = np.zeros((c, mz, mz))
    sig_aug[:, :m2, :m2] = out
    sig_aug[:, m2:, m2:] = np.eye(2 * e) * hover2
    recv_ids = list(f.non_reference_ids)
    r_n = len(recv_ids)
    t = np.zeros((c, r_n, 2 + 2 * e, mz))
    for a, k in enumerate(recv_ids):
        i = k - n_ref
        t[:, a, 0, 2 * i] = 1.0
        t[:, a, 1, 2 * i + 1] = 1.0
    em_block = emitter_idx - n_ref  # (C, E), negative for references
    for s in range(e):
        ok = emitter_mask[:, s] & (em_block[:, s] >= 0)
        cs = np.nonzero(ok)[0]
        for b in range(2):
            t[cs, :, 2 + 2 * s + b, 2 * em_block[cs, s] + b] = 1.0
            t[:, :, 2 + 2 * s + b, m2 + 2 * s + b] = -emitter_mask[:, s, None].astype(float)
    pi = t @ sig_aug[:, None] @ np.swapaxes(t, -1, -2)  # (C, R, 2+2E, 2+2E)
    lam = np.zeros((c, r_n, e))
    if model.linearisation_factor > 0:
        tr = np.trace(pi.reshape(c, r_n, 1 + e, 2, 1 + e, 2), axis1=3, axis2=5)  # (C, R, 1+E, 1+E)
        diag = np.diagonal(tr, axis1=2, axis2=3)  # (C, R, 1+E)
        rho = np.hypot(
            *np.moveaxis(des[emitter_idx][:, None] - des[recv_ids][None, :, None], -1, 0)
        )
        lam = linearisation_variance_m2(
            diag[..., :1], diag[..., 1:], rho, model.linearisation_factor
        )
        lam = np.where(emitter_mask[:, None, :], lam, 0.0)
        for s_ in range(e):
            for b in range(2):
                pi[..., 2 + 2 * s_ + b, 2 + 2 * s_ + b] += lam[..., s_]
    h, r_cov = difference_model(
        des[recv_ids][None, :, :],
        des[emitter_idx][:, None, :, :],
        emitter_mask[:, None, :],
        model.sigma_rad,
        model.snapshots,
    )  # (C, R, E-1, 2+2E), (C, R, E-1, E-1)
    # Kalman form (well conditioned however small sigma is): G = Pi H^T S^-1, L = I - G H
    ph = pi @ np.swapaxes(h, -1, -2)
    s_mat = h @ ph + r_cov
    g = np.swapaxes(np.linalg.solve(s_mat, np.swapaxes(ph, -1, -2)), -1, -2)
    lmat = np.eye(2 + 2 * e) - g @ h
    noise = (g @ r_cov @ np.swapaxes(g, -1, -2))[..., :2, :2]  # (C, R, 2, 2)
    # the linearisation term enters like an independent per-receiver offset error
    ld = lmat[..., :2, 2:]
    noise = noise + (ld * np.repeat(lam, 2, axis=-1)[..., None, :]) @ np.swapaxes(ld, -1, -2)
    gain_rows = lmat[..., :2, :] @ t  # (C, R, 2, mz)
    mrow = np.zeros((c, m2, mz))
    mrow[:, :, :m2] = np.eye(m2)
    nu = np.zeros((c, m2, m2))
    recv_c = recv[:, recv_ids]  # (C, R)
    for a, k in enumerate(recv_ids):
        i = k - n_ref
        sel = recv_c[:, a]
        mrow[sel, 2 * i : 2 * i + 2, :] = gain_rows[sel, a]
        nu[sel, 2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = noise[sel, a]
    new = mrow @ sig_aug @ np.swapaxes(mrow, -1, -2) + nu
    return 0.5 * (new + np.swapaxes(new, -1, -2)), recv


def difference_model(
    receiver_xy: ArrayLike,
    emitter_xy: ArrayLike,
    mask: ArrayLike,
    noise_std_rad: float,
    snapshots: int,
) -> tuple[FloatArray, FloatArray]:
    """The round as ``E - 1`` bearing differences to the first emitter (the heading cancels):
    Jacobian ``H`` (..., E-1, 2 + 2E) on ``[p, d_1..d_E]`` and noise covariance
    ``sigma^2 / K (I + 1 1^T)`` (..., E-1, E-1). Unheard (masked) emitters get zero rows and unit
    noise, so they carry nothing. The first emitter must be heard."""
    g = direction_gradients(receiver_xy, emitter_xy)  # (..., E, 2)
    m = np.asarray(mask, dtype=bool)
    m = np.broadcast_to(m, g.shape[:-1])
    e = g.shape[-2]
    lead = g.shape[:-2]
    g = np.where(m[..., None], g, 0.0)
    # bearing rows: d b_j / d p = -g_j, d b_j / d d_j = g_j
    hb = np.zeros((*lead, e, 2 + 2 * e))
    hb[..., :, 0:2] = -g
    for j in range(e):
        hb[..., j, 2 + 2 * j : 4 + 2 * j] = g[..., j, :]
    h = hb[..., 1:, :] - hb[..., :1, :] * m[..., 1:, None]
    var = noise_std_rad**2 / snapshots
    mk = m[..., 1:].astype(float)
    r_cov = var * (np.eye(e - 1) + mk[..., :, None] * mk[..., None, :])
    r_cov = np.where(np.eye(e - 1, dtype=bool) & ~m[..., 1:, None], 1.0, r_cov)
    return h, r_cov


def advance_network(
    state: NetworkState,
    emitters: Iterable[int],
    round_index: int,
    receivers: Iterable[int] | None = None,
) -> NetworkState:
    """The model after round ``round_index`` with ``emitters``: every other drone receives, or,
    with ``receivers``, only those (the others held: a drone whose identification was
    ambiguous fuses nothing and stays where it was, so its error is unchanged; with withheld
    emitter numbers a companion knows only that it fused itself, docs/noise.md "Live
    missions")."""
    model = state.model
    n = model.formation.n_drones
    idx, mask = emitter_arrays([list(emitters)], n)
    rmask = None
    if receivers is not None:
        rmask = np.zeros((1, n), dtype=bool)
        rmask[0, [int(k) for k in receivers]] = True
    cov, recv = advance_covariances(state.cov[None], idx, mask, model, receiver_mask=rmask)
    epochs = tuple(int(round_index) if recv[0, k] else ep for k, ep in enumerate(state.epochs))
    return NetworkState(model, cov[0], epochs, state.rounds + 1)


def own_covariances(model: NetworkModel, cov: ArrayLike) -> FloatArray:
    """(..., N, 2, 2) per-drone blocks of ``cov`` (..., 2M, 2M); zeros for FY00 and FY01."""
    c = np.asarray(cov, dtype=float)
    n = model.formation.n_drones
    n_ref = len(model.formation.references)
    out = np.zeros((*c.shape[:-2], n, 2, 2))
    for k in model.circle:
        i = k - n_ref
        out[..., k, :, :] = c[..., 2 * i : 2 * i + 2, 2 * i : 2 * i + 2]
    return out


def schedule_covariances(model: NetworkModel, schedule: Sequence[Sequence[int]]) -> FloatArray:
    """Every drone's modelled origin error covariance before every round and after the last:
    (R+1, N, 2, 2)."""
    state = initial_network_state(model)
    out = [own_covariances(model, state.cov)]
    for r, em in enumerate(schedule):
        state = advance_network(state, em, r)
        out.append(own_covariances(model, state.cov))
    return np.stack(out)


def expected_rms_m(cov_m2: ArrayLike) -> FloatArray:
    """``sqrt(trace(cov))`` per (..., 2, 2)."""
    c = np.asarray(cov_m2, dtype=float)
    return np.sqrt(np.maximum(c[..., 0, 0] + c[..., 1, 1], 0.0))
