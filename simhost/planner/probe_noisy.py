"""Probe mode (the paper's ADNS) under noisy bearings: today's behaviour, measured (pure).

The live probe round (:class:`companion.explore.ProbeMode`) visits every ADNS candidate and asks
the sensor for a probe there: probe ``seq`` = 1, 2, ... in visiting order (refinement-major,
then grid order), each measured by :class:`simhost.sensor.SensorModel` with its generator seeded
``(seed, round, receiver, seq)``: a uniform heading offset (when ``random_heading``), then per
track (the round's shuffled signal slots, :meth:`SensorModel.tracks`) a Gaussian noise and, with
``miss_probability``, a miss draw. :func:`simulate_noisy_probe` draws exactly those numbers and
adds them to the exact angles of the noise-free simulation (``ProbeMode.simulate_round``): the
angle ``alpha_j`` between FY00 and emitter j is the difference of their bearings, so the heading
cancels and the measured angle is the exact one plus ``n_j - n_FY00`` (equal to what the live
sensor gives up to float rounding). With ``noise_std_rad = 0`` no draw is added and the result is
the noise-free simulation bit for bit (``tests/unit/test_probe_noisy.py``).

A receiver one of whose probes (or its round observation, seq 0) misses a signal fails its round
and holds at the round's start, as the companion does on a probe reply lacking a track. Hover
(``hover_std_m``): every vehicle sits at its target plus ``N(0, hover^2)`` per axis, drawn per
round from ``(seed, 0x484F, round)`` as :mod:`simhost.planner.noisy` does; a probing receiver's
hover is the round's one too.

Batched over sensor seeds: one mission per seed, the receivers of every seed's round moved at
once. Cost: one numpy generator per probe (250 a receiver-round with the paper's parameters):
~1 s per 30-round Table 9 mission on an idle core.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.peje import adns_round, float32_quantize
from companion.peje.params import SearchParams
from protocol.geometry import Formation
from simhost.planner.encoding import gene_table
from simhost.sensor import SensorModel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
_HOVER_STREAM = 0x484F  # simhost.planner.noisy's hover stream


@dataclass(frozen=True)
class ProbeNoise:
    """The sensor and vehicles of a noisy probe mission (module docstring)."""

    noise_std_rad: float = 0.0
    miss_probability: float = 0.0
    hover_std_m: float = 0.0
    random_heading: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise_std_rad) and self.noise_std_rad >= 0):
            raise ValueError(f"noise_std_rad must be finite and >= 0, got {self.noise_std_rad}")
        if not 0.0 <= self.miss_probability < 1.0:
            raise ValueError(f"miss_probability must be in [0, 1), got {self.miss_probability}")
        if not (math.isfinite(self.hover_std_m) and self.hover_std_m >= 0):
            raise ValueError(f"hover_std_m must be finite and >= 0, got {self.hover_std_m}")


def probe_draws(
    noise: ProbeNoise, seed: int, round_index: int, receiver: int, seqs: range, n_tracks: int
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """The sensor's noise (len(seqs), n_tracks) and misses of each probe, by track, drawn as
    :meth:`simhost.sensor.SensorModel.observe` draws them."""
    q = len(seqs)
    out = np.zeros((q, n_tracks))
    missed = np.zeros((q, n_tracks), dtype=bool)
    sigma, p = noise.noise_std_rad, noise.miss_probability
    for i, seq in enumerate(seqs):
        rng = np.random.default_rng([seed, int(round_index), int(receiver), int(seq)])
        if noise.random_heading:
            rng.random()  # the heading offset: cancels in every angle
        if p > 0:
            for t in range(n_tracks):
                if sigma > 0:
                    out[i, t] = rng.normal(0.0, sigma)
                missed[i, t] = float(rng.random()) < p
        elif sigma > 0:
            out[i] = rng.standard_normal(n_tracks) * sigma
    return out, missed


def _hovers(noise: ProbeNoise, seeds: Sequence[int], r: int, n: int) -> FloatArray | None:
    """Every vehicle's hover in round r (S, N, 2), drawn as simhost.planner.noisy draws it."""
    if noise.hover_std_m <= 0:
        return None
    return np.stack(
        [
            np.random.default_rng([s, _HOVER_STREAM, r]).normal(0.0, noise.hover_std_m, (n, 2))
            for s in seeds
        ]
    )


def simulate_noisy_probe(
    start_xy: ArrayLike,
    codes: ArrayLike,
    params: SearchParams,
    formation: Formation,
    seeds: Sequence[int],
    noise: ProbeNoise,
    float32_transport: bool = False,
) -> FloatArray:
    """Fly the gene codes (R,) in probe mode once per sensor seed; true positions
    (S, R+1, N, 2) during each round and at the end (hover included; index 0 = start)."""
    table = gene_table(formation)
    start = np.asarray(start_xy, dtype=float)
    n = formation.n_drones
    if start.shape != (n, 2) or not np.all(np.isfinite(start)):
        raise ValueError(f"start_xy must be finite with shape {(n, 2)}, got {start.shape}")
    codes = np.asarray(codes, dtype=np.int64).reshape(-1)
    seeds = [int(s) for s in seeds]
    n_s = len(seeds)
    models = [SensorModel(seed=s) for s in seeds]  # only its track shuffle is used
    local = np.zeros((n_s, n, 2))
    out = np.zeros((n_s, codes.size + 1, n, 2))
    m_grid = (params.w + 1) * (params.h + 1)
    n_probes = params.n_inter * m_grid
    quantize = float32_quantize if float32_transport else None
    for r, code in enumerate(codes.tolist()):
        hov = _hovers(noise, seeds, r, n)
        pos = start[None] + local if hov is None else start[None] + local + hov
        out[:, r] = pos
        emitters = table.emitters(code)
        ki_one = np.nonzero(table.receivers([code])[0])[0]
        if ki_one.size == 0:
            continue
        si = np.repeat(np.arange(n_s), ki_one.size)
        ki = np.tile(ki_one, n_s)
        slots = np.broadcast_to(table.slot_emitter[code], (si.size, 3))
        # a probe at candidate c puts the receiver at start + c (+ its hover this round)
        origin = start[ki] if hov is None else start[ki] + hov[si, ki]
        fy00 = pos[si, 0]
        em = pos[si[:, None], slots]
        # per row: the noise of every probe on each angle slot, and whether the round fails
        alpha_noise = np.zeros((si.size, n_probes, 3))
        failed = np.zeros(si.size, dtype=bool)
        if noise.noise_std_rad > 0 or noise.miss_probability > 0:
            for b, (s_i, k) in enumerate(zip(si.tolist(), ki.tolist(), strict=True)):
                tracks = models[s_i].tracks(r, emitters)
                track = [tracks.track_of(int(j)) for j in table.slot_emitter[code]]
                d, miss = probe_draws(noise, seeds[s_i], r, k, range(n_probes + 1), len(emitters))
                t0 = tracks.track_of(0)
                alpha_noise[b] = d[1:, track] - d[1:, t0, None]
                failed[b] = bool(np.any(miss))
        new = _adns(
            local[si, ki],
            origin,
            fy00,
            em,
            table.desired_alpha[ki[:, None], slots],
            table.slot_weight[np.full(si.size, code)],
            r,
            params,
            quantize,
            alpha_noise if noise.noise_std_rad > 0 else None,
            m_grid,
        )
        new[failed] = local[si[failed], ki[failed]]
        local = local.copy()
        local[si, ki] = new
    hov = _hovers(noise, seeds, codes.size, n)
    out[:, codes.size] = start[None] + local if hov is None else start[None] + local + hov
    return out


def _adns(
    local_xy: FloatArray,
    origin_xy: FloatArray,
    fy00_xy: FloatArray,
    emitters_xy: FloatArray,
    desired_alpha_rad: FloatArray,
    weights: FloatArray,
    k_outer: int,
    params: SearchParams,
    quantize: object,
    alpha_noise: FloatArray | None,
    m_grid: int,
) -> FloatArray:
    """``ProbeMode.simulate_round``'s ADNS with the probes' noise added to the exact angles
    (the same arithmetic, so that no noise gives the same result bit for bit)."""
    f0x = fy00_xy[:, 0:1]
    f0y = fy00_xy[:, 1:2]
    emx = np.ascontiguousarray(emitters_xy[:, :, 0].T)[:, :, None]
    emy = np.ascontiguousarray(emitters_xy[:, :, 1].T)[:, :, None]
    ox = origin_xy[:, 0:1]
    oy = origin_xy[:, 1:2]
    calls = [0]

    def measure(cand: FloatArray) -> FloatArray:
        px = ox + cand[..., 0]
        py = oy + cand[..., 1]
        ux = f0x - px
        uy = f0y - py
        vx = emx - px
        vy = emy - py
        alpha = np.arctan2(ux * vy - uy * vx, ux * vx + uy * vy)
        alpha = np.moveaxis(alpha, 0, -1)
        if alpha_noise is not None:
            i = calls[0]
            alpha = alpha + alpha_noise[:, i * m_grid : (i + 1) * m_grid]
        calls[0] += 1
        return alpha

    new, _ = adns_round(
        local_xy,
        measure,
        desired_alpha_rad,
        weights,
        k_outer,
        params,
        quantize,  # type: ignore[arg-type]
    )
    return new
