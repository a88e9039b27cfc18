"""Steepest ascent/descent toward a target ("climbing"), from a first-order screening model.

Direction: the negative gradient, at the design centre, of the weighted squared distance to the
targets, D(x) = sum_i w_i ((y_i(x) - t_i) / s_i)^2 with each y_i linear in the coded factors; for a
single target that is the fitted coefficients with the sign that moves the response toward the
target (standard RSM). Step: the factor with the largest component moves `step` coded units per
step, the others in proportion (the base-step rule of Myers & Montgomery).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Path:
    factors: list[str]
    direction: np.ndarray  # coded units per step
    points: list[np.ndarray]  # coded points, k = 0 (centre), 1, 2, ...

    def point(self, k: int) -> np.ndarray:
        return k * self.direction


def direction(coefficients: list[dict[str, float]], intercepts: list[float], targets: list[float],
              scales: list[float], factors: list[str], step: float) -> np.ndarray:
    gradient = np.zeros(len(factors))
    for coefs, b0, t, s in zip(coefficients, intercepts, targets, scales):
        b = np.array([coefs.get(f, 0.0) for f in factors])
        gradient += 2.0 * (b0 - t) / s**2 * b
    if not np.any(gradient):
        return gradient
    d = -gradient
    return step * d / np.abs(d).max()


def relative_error(values: list[float], targets: list[float]) -> float:
    """Root mean square of the relative errors (the papers' ΔE for one target)."""
    errs = [(v - t) / t for v, t in zip(values, targets)]
    return float(np.sqrt(np.mean(np.square(errs))))


def reach(start: np.ndarray, step: np.ndarray, admissible, halvings: int = 20) -> float:
    """The largest of 1, 1/2, 1/4, ... such that start + fraction * step is admissible (0 if none is)."""
    for i in range(halvings):
        if admissible(start + 0.5**i * step):
            return 0.5**i
    return 0.0


def bracket(path_points: list[np.ndarray], best: int, step_vector: np.ndarray,
            admissible=lambda x: True) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Coded low/high around the best point: its neighbours on the path; past an end of the path, one
    step beyond it, halved until the point is admissible (a design must not reach a restitution of 0).
    Also returns the fractions of a step used before and after the best point."""
    def neighbour(sign: int) -> tuple[np.ndarray, float]:
        if 0 <= best + sign < len(path_points):
            return path_points[best + sign], 1.0
        fraction = reach(path_points[best], sign * step_vector, admissible)
        return path_points[best] + sign * fraction * step_vector, fraction

    (before, f_before), (after, f_after) = neighbour(-1), neighbour(+1)
    return np.minimum(before, after), np.maximum(before, after), f_before, f_after
