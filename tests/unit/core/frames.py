"""A test helper of the learning tests (importable as ``frames``: pytest puts this folder on sys.path)."""

from __future__ import annotations

import numpy as np


def flat_frame(value: int, size: int = 8) -> np.ndarray:
    """A size x size RGB frame of one value: which frame it is shows in any pixel."""
    return np.full((size, size, 3), value, np.uint8)
