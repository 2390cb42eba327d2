"""An analytic road shape of the quarter-car validation tests (a terrain: ``height`` and
``friction``, no soil)."""

from __future__ import annotations

import numpy as np


class BumpRoad:
    """A single cosine bump of height h over [x0, x0 + length]."""

    def __init__(self, x0: float, length: float, h: float):
        self.x0, self.length, self.h = x0, length, h

    def height(self, x, y):
        u = (np.asarray(x, dtype=float) - self.x0) / self.length
        return np.where((u > 0) & (u < 1), 0.5 * self.h * (1 - np.cos(2 * np.pi * u)), 0.0) + 0.0 * np.asarray(y)

    def friction(self, x, y):
        return np.full(np.shape(x), 0.8)

    soil = None
