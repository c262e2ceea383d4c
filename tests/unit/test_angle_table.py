"""Tables 7 and 8 reproduced; overlap bands; the intervals really bound alpha2 on the disk."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.localization import angle_table, deviation_intervals
from protocol.geometry import PAPER_FORMATION, Formation, bearing_angle, wrap_pi

pytestmark = pytest.mark.unit

# The paper's Table 7 (degrees), rows X = 2..9, columns Y = 2..9 (None on the diagonal).
TABLE7 = [
    [None, 70, 50, 30, 10, 350, 330, 310],
    [290, None, 70, 50, 30, 10, 350, 330],
    [310, 290, None, 70, 50, 30, 10, 350],
    [330, 310, 290, None, 70, 50, 30, 10],
    [350, 330, 310, 290, None, 70, 50, 30],
    [10, 350, 330, 310, 290, None, 70, 50],
    [30, 10, 350, 330, 310, 290, None, 70],
    [50, 30, 10, 350, 330, 310, 290, None],
]
# The paper's Table 8 (degrees): nominal -> printed interval.
TABLE8 = {
    10: (5.05, 17.00),
    30: (24.48, 38.11),
    50: (42.59, 61.05),
    70: (55.92, 90.98),
    290: (269.02, 304.08),
    310: (298.95, 317.41),
    330: (321.89, 335.52),
    350: (343.00, 354.95),
}
OVERLAPS = [(55.92, 61.05), (298.95, 304.08)]


def test_table7_exact() -> None:
    table = angle_table(PAPER_FORMATION)
    assert table.ids == tuple(range(2, 10))
    for i, x in enumerate(table.ids):
        for j, y in enumerate(table.ids):
            if x == y:
                continue
            assert table.alpha2_turns(x, y) * 360 == TABLE7[i][j]  # exact Fraction
            geo = float(bearing_angle(*(PAPER_FORMATION.desired_xy(k) for k in (y, 0, x))))
            assert abs(float(wrap_pi(geo - table.alpha2_rad(x, y)))) < 1e-12
    assert len(table.entries) == 56


@pytest.mark.parametrize("n_circle", [4, 5, 7, 12])
def test_table7_any_formation_matches_geometry(n_circle: int) -> None:
    f = Formation(50.0, n_circle)
    table = angle_table(f)
    for e in table.entries:
        geo = float(bearing_angle(*(f.desired_xy(k) for k in (e.receiver, 0, e.emitter))))
        assert abs(float(wrap_pi(geo - e.alpha2_rad))) < 1e-12


def test_table8_within_one_degree() -> None:
    d = deviation_intervals(PAPER_FORMATION, 20.0)
    got = {round(math.degrees(iv.nominal_rad)): iv for iv in d.intervals}
    assert set(got) == set(TABLE8)
    for nominal, (lo, hi) in TABLE8.items():
        iv = got[nominal]
        assert abs(math.degrees(iv.lo_rad) - lo) < 1.0, (nominal, math.degrees(iv.lo_rad), lo)
        assert abs(math.degrees(iv.hi_rad) - hi) < 1.0, (nominal, math.degrees(iv.hi_rad), hi)


def test_overlap_bands() -> None:
    d = deviation_intervals(PAPER_FORMATION, 20.0)
    assert len(d.overlaps) == 2
    for band, (lo, hi) in zip(d.overlaps, OVERLAPS, strict=True):
        assert abs(math.degrees(band.lo_rad) - lo) < 1.0
        assert abs(math.degrees(band.hi_rad) - hi) < 1.0
    # 50/70 (X = Y-2, Y-1) and 290/310 (X = Y+1, Y+2): offsets 7/8 and 1/2.
    assert {b.offsets for b in d.overlaps} == {(7, 8), (1, 2)}


def test_intervals_bound_dense_disk_and_are_attained(rng: np.random.Generator) -> None:
    f = PAPER_FORMATION
    d = deviation_intervals(f, 20.0)
    for iv in d.intervals:
        emitter = np.array([100.0 * math.cos(iv.offset * f.spacing_rad), 0.0])
        emitter[1] = 100.0 * math.sin(iv.offset * f.spacing_rad)
        r = 20.0 * np.sqrt(rng.uniform(size=20000))
        t = rng.uniform(0, 2 * math.pi, size=20000)
        p = np.array([100.0, 0.0]) + np.stack([r * np.cos(t), r * np.sin(t)], -1)
        a = iv.nominal_rad + wrap_pi(bearing_angle(p, np.zeros(2), emitter) - iv.nominal_rad)
        assert a.min() >= iv.lo_rad - 1e-12
        assert a.max() <= iv.hi_rad + 1e-12
        # random sampling gets close to the bounds (they are attained on the boundary)
        assert a.min() - iv.lo_rad < math.radians(0.2)
        assert iv.hi_rad - a.max() < math.radians(0.2)


def test_deviation_zero_and_bad() -> None:
    d = deviation_intervals(PAPER_FORMATION, 0.0)
    assert all(iv.lo_rad == iv.hi_rad == iv.nominal_rad for iv in d.intervals)
    assert d.overlaps == ()
    for bad in (math.nan, -1.0, 70.0):
        with pytest.raises(ValueError, match="deviation_m"):
            deviation_intervals(PAPER_FORMATION, bad)
