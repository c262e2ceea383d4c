"""Adaptive discrete neighbourhood search, probe mode (paper §4.3.2, Steps 2-4).

One call of :func:`adns_round` is one round (fixed k_outer) of one or many receivers: N_inter
refinements, each measuring a (w+1) x (h+1) grid centred on the current point and moving to the
point of least Eq. 22. The same function runs in the live companion (B = 1; ``measure`` visits
each candidate over MAVLink and takes a fresh measurement) and in the planner (B = receivers x
chromosomes; ``measure`` is exact geometry).

Grid order (tie-breaking): candidate m = j*(w+1) + i has offset ((i - w/2) s, (j - h/2) s) for
i = 0..w (east), j = 0..h (north); x varies fastest. Among equal values of Eq. 22 the first in
this order wins (``numpy.argmin``).
"""

from __future__ import annotations

from collections.abc import Callable, Generator

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.peje.evaluation import deviation_eval
from companion.peje.params import SearchParams

FloatArray = NDArray[np.float64]
MeasureFn = Callable[[FloatArray], ArrayLike]
QuantizeFn = Callable[[FloatArray], FloatArray]


class MeasurementShapeError(ValueError):
    """The measure callback returned an array of the wrong shape or with non-finite angles."""


def grid_offsets(params: SearchParams) -> FloatArray:
    """Unit grid offsets, shape ((w+1)(h+1), 2), in the documented grid order."""
    i = np.arange(params.w + 1) - params.w // 2
    j = np.arange(params.h + 1) - params.h // 2
    gx, gy = np.meshgrid(i, j, indexing="xy")  # gx[j, i] = i offset
    return np.stack([gx.ravel(), gy.ravel()], axis=-1).astype(float)


def float32_quantize(local_xy: FloatArray) -> FloatArray:
    """What a MAVLink float32 target carries: each component rounded to float32, as float64."""
    return np.asarray(local_xy, dtype=np.float32).astype(np.float64)


def adns_round_steps(
    center_local_xy: ArrayLike,
    desired_alpha_rad: ArrayLike,
    weights: ArrayLike,
    k_outer: int,
    params: SearchParams,
    quantize: QuantizeFn | None = None,
) -> Generator[FloatArray, ArrayLike, FloatArray]:
    """Generator form of :func:`adns_round` for callers that measure asynchronously.

    Yields the candidates of each refinement, shape (B, M, 2) local xy (already quantized);
    expects ``send(alpha_rad)`` with shape (B, M, E); returns (StopIteration.value) the new
    local xy (B, 2). Exactly N_inter yields.
    """
    center = np.array(center_local_xy, dtype=float, copy=True)
    if center.ndim != 2 or center.shape[-1] != 2:
        raise ValueError(f"center_local_xy must have shape (B, 2), got {center.shape}")
    if quantize is not None:
        center = quantize(center)
    b = center.shape[0]
    des = np.asarray(desired_alpha_rad, dtype=float)
    wts = np.asarray(weights, dtype=float)
    if des.ndim == 1:
        des = np.broadcast_to(des, (b, des.shape[0]))
    if wts.ndim == 1:
        wts = np.broadcast_to(wts, (b, wts.shape[0]))
    if des.shape != wts.shape or des.shape[0] != b:
        raise ValueError(
            f"desired_alpha_rad {des.shape} and weights {wts.shape} must be (B, E) with B = {b}"
        )
    des3 = des[:, None, :]
    wts3 = wts[:, None, :]
    unit = grid_offsets(params)
    m = unit.shape[0]
    rows = np.arange(b)
    for k_inter in range(params.n_inter):
        s = params.spacing_m(k_inter, k_outer)
        cand = center[:, None, :] + unit[None, :, :] * s
        if quantize is not None:
            cand = quantize(cand)
        alpha = np.asarray((yield cand), dtype=float)
        if alpha.shape != (b, m, des.shape[1]):
            raise MeasurementShapeError(
                f"measure returned shape {alpha.shape}, expected {(b, m, des.shape[1])}"
            )
        if not np.all(np.isfinite(alpha)):
            raise MeasurementShapeError("measure returned non-finite angles")
        score = deviation_eval(alpha, des3, wts3)
        best = np.argmin(score, axis=1)
        center = cand[rows, best]
    return center


def adns_round(
    center_local_xy: ArrayLike,
    measure: MeasureFn,
    desired_alpha_rad: ArrayLike,
    weights: ArrayLike,
    k_outer: int,
    params: SearchParams,
    quantize: QuantizeFn | None = None,
) -> tuple[FloatArray, int]:
    """One ADNS round (Steps 2-4 at fixed k_outer) for B receivers.

    * ``center_local_xy`` (B, 2): current vehicle-local xy (east, north) of each receiver.
    * ``measure(candidates_local_xy)``: candidates (B, M, 2), M = (w+1)(h+1), returns the angles
      (B, M, E) measured at each candidate, in :func:`companion.peje.order.angle_emitters`
      order. It may visit and measure the M points one after the other (the live companion does);
      the candidates of one call are all given up front and the result is read only after it
      returns. See :func:`sequential_measure`.
    * ``desired_alpha_rad``, ``weights``: (B, E) or (E,); weights from
      :func:`companion.peje.evaluation.eq22_weights`.
    * ``quantize``: maps local xy to what the transport carries (e.g. :func:`float32_quantize`),
      applied to the centre and every candidate before measuring; the result is a quantized
      candidate, so it is exactly a target the vehicle can hold.

    Returns the new local xy (B, 2) and the number of probes per receiver (N_inter · M).
    """
    gen = adns_round_steps(center_local_xy, desired_alpha_rad, weights, k_outer, params, quantize)
    probes = 0
    try:
        cand = next(gen)
        while True:
            alpha = measure(cand)
            probes += cand.shape[1]
            cand = gen.send(alpha)
    except StopIteration as stop:
        return stop.value, probes


def sequential_measure(measure_one: Callable[[FloatArray], ArrayLike], n_angles: int) -> MeasureFn:
    """Wrap a one-point callback ``measure_one(local_xy (2,)) -> alpha (E,)`` into the batched
    contract of :func:`adns_round`; it is called once per candidate, in grid order (receiver-major).
    """

    def measure(candidates: FloatArray) -> FloatArray:
        b, m, _ = candidates.shape
        out = np.empty((b, m, n_angles))
        for bi in range(b):
            for mi in range(m):
                out[bi, mi] = measure_one(candidates[bi, mi])
        return out

    return measure
