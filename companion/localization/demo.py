"""Printed localization results: Tables 7 and 8, a worked trilateration and identification.

Run: ``.venv/bin/python -m companion.localization.demo``. Degrees appear here only (the edge).
"""

from __future__ import annotations

import math

import numpy as np

from companion.localization.angle_table import angle_table, deviation_intervals
from companion.localization.consistency import identify_by_consistency
from companion.localization.hierarchical import identify
from companion.localization.trilateration import trilaterate
from protocol.geometry import (
    PAPER_FORMATION,
    Formation,
    bearing_angle,
    direction_rad,
    polar_to_xy,
    xy_to_polar,
)

DIAGONAL = "     \\"


def format_table7(formation: Formation = PAPER_FORMATION) -> str:
    t = angle_table(formation)
    head = "X\\Y " + "".join(f"{y:>6d}" for y in t.ids)
    lines = ["Table 7: alpha2 (deg) at receiver FY0Y for unknown emitter FY0X, no deviation", head]
    for x in t.ids:
        cells = "".join(
            DIAGONAL if x == y else f"{float(t.alpha2_turns(x, y) * 360):>6g}" for y in t.ids
        )
        lines.append(f"{x:>3d} " + cells)
    return "\n".join(lines)


def format_table8(formation: Formation = PAPER_FORMATION, deviation_m: float = 20.0) -> str:
    d = deviation_intervals(formation, deviation_m)
    lines = [f"Table 8: alpha2 range (deg) with the receiver anywhere within {deviation_m:g} m"]
    lines.append("  nominal   interval            (X - Y) mod n")
    for iv in sorted(d.intervals, key=lambda iv: iv.nominal_rad):
        lines.append(
            f"  {math.degrees(iv.nominal_rad):7.2f}   [{math.degrees(iv.lo_rad):7.2f}, "
            f"{math.degrees(iv.hi_rad):7.2f}]   {iv.offset}"
        )
    for b in d.overlaps:
        lines.append(
            f"  overlap band [{math.degrees(b.lo_rad):.2f}, {math.degrees(b.hi_rad):.2f}] deg "
            f"fits offsets {b.offsets} (two candidate emitters)"
        )
    return "\n".join(lines)


def worked_trilateration(formation: Formation = PAPER_FORMATION) -> str:
    truth = polar_to_xy(112.0, math.radians(199.96))  # FY06's start in Table 9
    o, a, x = formation.desired_xy(0), formation.desired_xy(1), 4
    a1 = float(bearing_angle(truth, o, a))
    a2 = float(bearing_angle(truth, o, formation.desired_xy(x)))
    rho, theta = trilaterate(a1, a2, x, formation)
    err = math.dist(polar_to_xy(rho, theta), truth)
    r0, t0 = xy_to_polar(truth)
    return (
        "Trilateration (Eq. 4-9): receiver FY06 at (112 m, 199.96 deg), "
        f"emitters FY00, FY01, FY0{x}\n"
        f"  alpha1 = {math.degrees(a1):.6f} deg, alpha2 = {math.degrees(a2):.6f} deg\n"
        f"  true   rho = {float(r0):.12f} m, theta = {math.degrees(float(t0)):.12f} deg\n"
        f"  solved rho = {rho:.12f} m, theta = {math.degrees(theta):.12f} deg, error {err:.1e} m"
    )


def worked_identification(formation: Formation = PAPER_FORMATION) -> str:
    y = 7  # Fig. 6: FY07 at W, the point of its 20 m circle where FY05 is seen at the largest angle
    t = np.linspace(0, 2 * math.pi, 7200, endpoint=False)
    ring = formation.desired_xy(y) + 19.99 * np.stack([np.cos(t), np.sin(t)], -1)
    w = ring[int(np.argmax(bearing_angle(ring, formation.desired_xy(0), formation.desired_xy(5))))]
    heading = 1.234  # unknown to the receiver; bearings are body-frame

    def b(k: int) -> float:
        return float(direction_rad(w, formation.desired_xy(k))) - heading

    seen_deg = math.degrees(
        float(bearing_angle(w, formation.desired_xy(0), formation.desired_xy(5)))
    )
    lines = [
        f"Identification: FY07 at ({w[0]:.3f}, {w[1]:.3f}) m, emitters FY00, FY01 and hidden "
        "FY05 on track 0, FY03 on track 1",
        f"  alpha to track 0 = {seen_deg:.2f} deg (inside the 50/70 overlap band)",
    ]
    one = identify(y, b(0), b(1), {0: b(5)}, formation)
    lines.append(f"  hierarchical, track 0 only: {one.status} -- {one.reason}")
    for c in one.candidates:
        lines.append(f"    candidate {dict(c.labels)} -> fix {c.position_xy}")
    two = identify(y, b(0), b(1), {0: b(5), 1: b(3)}, formation)
    lines.append(f"  hierarchical, tracks 0 and 1: {two.status} {dict(two.labels)} -- {two.reason}")
    lines.append(
        f"    fix {two.position_xy}, error {math.dist(two.position_xy, w):.1e} m"
        if two.position_xy
        else "    no fix"
    )
    ours = identify_by_consistency(y, b(0), b(1), {0: b(5)}, formation)
    lines.append(f"  all-angles method, track 0 only: {ours.status} {dict(ours.labels)}")
    return "\n".join(lines)


def main() -> None:
    print(format_table7())
    print()
    print(format_table8())
    print()
    print(worked_trilateration())
    print()
    print(worked_identification())


if __name__ == "__main__":
    main()
