"""Trilateration with three known emitters FY00, FY01, FY0X at their desired places (paper §4.1).

Symbols (paper Eq. 1-9, Tables 4-5), receiver K at polar ``(rho, theta)``:

* ``alpha1`` = bearing angle at K from line K-FY00 to line K-FY01, ``alpha2`` = from K-FY00 to
  K-FY0X (assumption 2, both in [0, 2*pi)).
* ``theta1``, ``theta2`` (Table 4): the interior angles of triangles FY00-K-FY01 and FY00-K-FY0X
  at K. Every row of Table 4 says the same thing without needing the receiver's heading, which it
  does not know: ``theta_i = alpha_i`` if ``alpha_i < pi`` else ``2*pi - alpha_i``.
* ``r1``, ``r2``: distances FY00-FY01 and FY00-FY0X (both the formation radius).
* ``beta1``, ``beta2``: the triangles' angles at FY01 and FY0X (sine law, Eq. 1-2).
* ``gamma = (X - 1) * 2*pi/n`` (Eq. 5), the central angle FY01-FY00-FY0X.

Eq. 3 (``theta1 + theta2 + beta1 + beta2 = gamma``) holds as printed only when K lies clockwise of
line FY00-FY01 and counter-clockwise of FY00-FY0X (``alpha1 > pi``, ``alpha2 < pi``; e.g. K = 7,
X = 5). With the signs ``s1 = +1 if alpha1 < pi else -1`` (same for ``s2``) and the signed angles
``b1 = s1*beta1``, ``b2 = s2*beta2`` the one relation valid in every case is

    b2 - b1 = Gamma := gamma + alpha1 - alpha2          (mod 2*pi)          [Eq. 3, signed]

(in the printed case ``Gamma = gamma - theta1 - theta2``). With ``u = sin(alpha1)/r1 =
s1*sin(theta1)/r1`` and ``v = sin(alpha2)/r2`` the sine laws give

    cot b1 = (v - u cos Gamma) / (u sin Gamma)                              [Eq. 6]
    cot b2 = (u - v cos Gamma) / (-v sin Gamma)                             [Eq. 7]
    rho    = |sin Gamma| / sqrt(u^2 + v^2 - 2 u v cos Gamma)                [Eq. 8]
    theta  = gamma + pi - alpha2 - b2                                       [Eq. 9, Table 5]

In the printed case these are exactly Eq. 6-8 (with "+" where the extraction lost the sign:
``cot beta1 = (r1 sin theta2 / (r2 sin theta1) + cos(gamma - theta1 - theta2)) /
sin(gamma - theta1 - theta2)``), and Eq. 9 / Table 5 is ``theta = pi + gamma -/+ (beta2 +
theta2)`` for ``alpha2 <> pi``, i.e. ``pi + gamma + sign(alpha2 - pi) * (beta2 + theta2)``.
The arccot of Eq. 6-7 is evaluated as an ``atan2`` so that the quadrant is right.

Conditioning. Near that circle the closed form loses digits faster than the problem itself
requires (e.g. 1e-6 m against 1e-10 m for ``Formation(250, 12)`` receivers 60 m off their place),
so by default (``polish=True``) the result gets Newton steps on the two angle equations
(:func:`companion.localization.locate.refine`); ``polish=False`` returns the bare Eq. 4-9 value.

The system is degenerate when ``sin Gamma = 0``: K on the circle through FY00, FY01, FY0X (the two
inscribed-angle circles coincide) or K at FY00. :class:`DegenerateGeometry` is raised there.

Other formations. Eq. 4-9 need the circle (``r1 = r2`` and Eq. 5's ``gamma``): they are the fast
path for :attr:`Formation.is_circle`. For any other formation :func:`trilaterate_many` solves the
same two-angle problem with the general solver (:func:`companion.localization.locate.solve_batch`:
the inversion closed form plus Levenberg-Marquardt, exact to rounding), same inputs and outputs.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.localization.errors import DegenerateGeometry
from companion.localization.validation import check_angle, check_angles, check_unknown_emitter
from protocol.geometry import (
    PAPER_FORMATION,
    TWO_PI,
    Formation,
    polar_to_xy,
    wrap_2pi,
    xy_to_polar,
)

FloatArray = NDArray[np.float64]

#: |sin Gamma| below this is treated as degenerate (K on the emitters' circle or at FY00).
DEGENERATE_SIN_GAMMA = 1e-12


def interior_angles(alpha_rad: ArrayLike) -> FloatArray:
    """Table 4: the interior angle ``theta_i`` at the receiver for a bearing angle ``alpha_i``."""
    a = np.asarray(alpha_rad, dtype=float)
    return np.where(a <= math.pi, a, TWO_PI - a)


def central_angle(emitter: ArrayLike, formation: Formation = PAPER_FORMATION) -> FloatArray:
    """Eq. 5: ``gamma = (X - 1) * 2*pi/n``, the central angle FY01-FY00-FY0X (circles only:
    :class:`protocol.geometry.NotACircle` otherwise)."""
    return (np.asarray(emitter, dtype=float) - 1.0) * formation.spacing_rad


def trilaterate_many(
    alpha1_rad: ArrayLike,
    alpha2_rad: ArrayLike,
    emitter: ArrayLike,
    formation: Formation = PAPER_FORMATION,
    polish: bool = True,
) -> tuple[FloatArray, FloatArray]:
    """Vectorised :func:`trilaterate`: broadcasts ``alpha1_rad``, ``alpha2_rad`` and ``emitter``.

    Returns ``(rho_m, theta_rad)`` arrays, theta in [0, 2*pi). Raises
    :class:`DegenerateGeometry` naming the first degenerate element. Eq. 4-9 on a circle, the
    general solver on any other formation (module docstring).
    """
    a1 = wrap_2pi(check_angles("alpha1_rad", alpha1_rad))
    a2 = wrap_2pi(check_angles("alpha2_rad", alpha2_rad))
    x = np.asarray(emitter)
    for k in np.unique(x):
        check_unknown_emitter(formation, int(k), None)
    a1, a2, x = np.broadcast_arrays(a1, a2, x)
    if not formation.is_circle:
        return _general(a1, a2, x, formation)
    r1 = r2 = formation.radius_m  # |FY00 FY01| and |FY00 FY0X| at desired places
    gamma = central_angle(x, formation)  # Eq. 5
    big_gamma = gamma + a1 - a2  # Eq. 3, signed form
    sin_g, cos_g = np.sin(big_gamma), np.cos(big_gamma)
    u = np.sin(a1) / r1
    v = np.sin(a2) / r2
    bad = np.abs(sin_g) < DEGENERATE_SIN_GAMMA
    if bad.any():
        i = tuple(int(j) for j in np.argwhere(bad)[0]) if bad.ndim else ()
        raise DegenerateGeometry(
            "receiver on the circle through FY00, FY01 and FY0X (or at FY00): "
            "the two inscribed-angle circles coincide",
            alpha1_rad=float(a1[i]),
            alpha2_rad=float(a2[i]),
            emitter=int(x[i]),
            sin_Gamma=float(sin_g[i]),
        )
    rho = np.abs(sin_g) / np.sqrt(u * u + v * v - 2.0 * u * v * cos_g)  # Eq. 8
    sgn = np.sign(sin_g)
    b2 = np.arctan2(v * np.abs(sin_g), -(u - v * cos_g) * sgn)  # Eq. 7 (signed beta2)
    theta = wrap_2pi(gamma + math.pi - a2 - b2)  # Eq. 9 / Table 5
    if polish:
        rho, theta = _polish(rho, theta, a1, a2, x, formation)
    return rho, theta


def _polish(
    rho: FloatArray,
    theta: FloatArray,
    a1: FloatArray,
    a2: FloatArray,
    x: NDArray[np.int_],
    formation: Formation,
) -> tuple[FloatArray, FloatArray]:
    from companion.localization.locate import refine  # local: locate imports nothing from here

    shape = rho.shape
    p0 = polar_to_xy(rho, theta).reshape(-1, 2)
    xs = x.reshape(-1)
    em = np.stack(
        [np.broadcast_to(formation.desired_xy(1), (len(xs), 2)), _circle_xy(xs, formation)],
        axis=1,
    )
    al = np.stack([a1.reshape(-1), a2.reshape(-1)], axis=-1)
    p, _ = refine(formation.desired_xy(0), em, al, p0, max_iter=4)
    r, t = xy_to_polar(p)
    return r.reshape(shape), t.reshape(shape)


def _general(
    a1: FloatArray, a2: FloatArray, x: NDArray[np.int_], formation: Formation
) -> tuple[FloatArray, FloatArray]:
    """The two-angle fix of any formation: :func:`solve_batch` with FY01 and FY0X."""
    from companion.localization.locate import solve_batch  # local: locate imports nothing here

    shape = a1.shape
    des = formation.all_desired_xy()
    xs = x.reshape(-1).astype(np.int64)
    em = np.stack([np.broadcast_to(des[1], (len(xs), 2)), des[xs]], axis=1)
    fix = solve_batch(des[0], em, np.stack([a1.reshape(-1), a2.reshape(-1)], axis=-1))
    if fix.degenerate.any():
        i = int(np.argmax(fix.degenerate))
        raise DegenerateGeometry(
            "the circles through FY00, FY01 and the receiver and through FY00, FY0X and the "
            "receiver coincide (receiver collinear or concyclic with them)",
            alpha1_rad=float(a1.reshape(-1)[i]),
            alpha2_rad=float(a2.reshape(-1)[i]),
            emitter=int(xs[i]),
        )
    r, t = xy_to_polar(fix.xy)
    return r.reshape(shape), t.reshape(shape)


def _circle_xy(ids: NDArray[np.int_], formation: Formation) -> FloatArray:
    return polar_to_xy(formation.radius_m, (ids.astype(float) - 1.0) * formation.spacing_rad)


def trilaterate(
    alpha1_rad: float,
    alpha2_rad: float,
    emitter: int,
    formation: Formation = PAPER_FORMATION,
    polish: bool = True,
) -> tuple[float, float]:
    """Paper Eq. 4-9: the receiver's polar ``(rho_m, theta_rad)`` from two bearing angles.

    ``alpha1_rad = bearing_angle(p, FY00, FY01)``, ``alpha2_rad = bearing_angle(p, FY00, FY0X)``
    with ``X = emitter`` (2..n), all emitters at their desired places. See the module docstring
    for the symbol-to-equation map (circles; any other formation uses the general solver).
    Raises :class:`InvalidAngle`, :class:`InvalidDroneId` / :class:`InvalidEmitter` or
    :class:`DegenerateGeometry`.
    """
    a1 = check_angle("alpha1_rad", alpha1_rad)
    a2 = check_angle("alpha2_rad", alpha2_rad)
    x = check_unknown_emitter(formation, emitter, None)
    rho, theta = trilaterate_many(a1, a2, x, formation, polish)
    return float(rho), float(theta)
