"""Schedules the estimation tests fly (kept here so the tests need no generated files)."""

from __future__ import annotations

#: The schedule of ``emcon-simhost plan --explore predict --seed 1 --float32`` (Table 9), the one
#: a default predict mission flies (``/work/golden/plan-predict-1.json``).
GOLDEN_PREDICT_SEED1: tuple[tuple[int, ...], ...] = (
    (0, 1, 2, 3), (0, 1, 2, 8), (0, 1, 6), (0, 1), (0, 1, 7), (0, 1, 4), (0, 1, 7), (0, 1, 9),
    (0, 1, 6, 8), (0, 1, 2, 9), (0, 1, 2), (0, 1, 3, 5), (0, 1, 5), (0, 1, 8, 9), (0, 1, 3, 6),
    (0, 1, 3, 5), (0, 1, 5), (0, 1, 8, 9), (0, 1, 5, 6), (0, 1, 7, 9), (0, 1, 2, 4),
    (0, 1, 4, 9), (0, 1, 2, 4), (0, 1, 3, 8), (0, 1, 7, 8), (0, 1, 2, 4), (0, 1, 4, 9),
    (0, 1, 6), (0, 1, 2, 5), (0, 1, 6),
)  # fmt: skip
