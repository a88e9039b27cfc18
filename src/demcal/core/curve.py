"""A curve: x and y with their names (and units in the names), as a run's response."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Curve:
    x_name: str
    y_name: str
    x: tuple[float, ...]
    y: tuple[float, ...]

    @classmethod
    def of(cls, x_name: str, y_name: str, x, y) -> "Curve":
        return cls(x_name, y_name, tuple(float(v) for v in x), tuple(float(v) for v in y))

    def to_json(self) -> dict:
        return {"curve": True, "x_name": self.x_name, "y_name": self.y_name,
                "x": list(self.x), "y": list(self.y)}

    @classmethod
    def from_json(cls, data: dict) -> "Curve":
        return cls.of(data["x_name"], data["y_name"], data["x"], data["y"])

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.x), np.asarray(self.y)
