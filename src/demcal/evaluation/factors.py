"""A parameter's range in coded units (-1 = low, +1 = high; log10-linear for a log range): the unit in
which designs, sensitivities and refits move parameters, so that one number means the same for all."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class DesignError(ValueError):
    pass


@dataclass(frozen=True)
class Factor:
    """A factor between low and high (actual units); log = coded linearly in log10 of the value."""

    name: str
    low: float
    high: float
    log: bool = False
    unit: str = ""

    def __post_init__(self):
        if not self.low < self.high:
            raise DesignError(f"factor {self.name}: low ({self.low:g}) must be below high ({self.high:g})")
        if self.log and self.low <= 0:
            raise DesignError(f"factor {self.name}: a log-scaled factor needs low > 0")

    def _ends(self) -> tuple[float, float]:
        return (math.log10(self.low), math.log10(self.high)) if self.log else (self.low, self.high)

    def to_actual(self, coded):
        lo, hi = self._ends()
        value = (lo + hi) / 2 + np.asarray(coded, dtype=float) * (hi - lo) / 2
        return 10.0**value if self.log else value

    def to_coded(self, actual):
        lo, hi = self._ends()
        value = np.log10(np.asarray(actual, dtype=float)) if self.log else np.asarray(actual, dtype=float)
        return (value - (lo + hi) / 2) / ((hi - lo) / 2)

    @property
    def centre(self) -> float:
        return float(self.to_actual(0.0))
