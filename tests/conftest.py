"""Shared fixtures. Markers are registered strictly in pyproject.toml."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.geometry import PAPER_FORMATION, Formation


@pytest.fixture
def formation() -> Formation:
    return PAPER_FORMATION


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20251106)
