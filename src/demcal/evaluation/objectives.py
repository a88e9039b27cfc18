"""Objectives: how far a simulated response is from its measurement. Each is documented with its formula.

- relative_error:   |s - m| / |m|, the papers' ΔE.
- scaled_error:     (s - m) / σ, σ = the measurement's uncertainty (z without the simulation scatter).
- curve_rmse:       sqrt(mean_i (s(x_i) - y_i)^2) over the measured abscissae x_i inside the simulated
                    curve's range (the simulated curve interpolated linearly onto the measured x).
- thesis_deviation: the cemented-sand thesis, Deviation = w1 · d_scaled + w2 · RMSE, where d_scaled is
                    the Euclidean distance between the simulated and measured peak points with x and y
                    each divided by their range over both curves, and RMSE is taken after interpolating
                    the *measured* curve onto the *simulated* abscissae (the thesis's code; w1 300, w2 10).

Combining targets of different units: each component is divided by a scale in its own units — a scalar
by its measurement std, a curve RMSE by the curve's std, a thesis deviation by w2 · the curve's std
(what a whole-curve shift of one std costs) — and the objective is the sum of the squared scaled
components. Every component is reported per trial.
"""
from __future__ import annotations

import math

import numpy as np

THESIS_WEIGHTS = (300.0, 10.0)


def relative_error(simulated: float, measured: float) -> float:
    return abs(simulated - measured) / abs(measured)


def scaled_error(simulated: float, measured: float, std: float) -> float:
    return (simulated - measured) / std


def _sorted(x, y) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(x, float), np.asarray(y, float)
    order = np.argsort(x)
    return x[order], y[order]


def curve_rmse(sim_x, sim_y, meas_x, meas_y) -> float:
    sx, sy = _sorted(sim_x, sim_y)
    mx, my = np.asarray(meas_x, float), np.asarray(meas_y, float)
    inside = (mx >= sx[0]) & (mx <= sx[-1])
    if not inside.any():
        return math.inf
    return float(np.sqrt(np.mean((np.interp(mx[inside], sx, sy) - my[inside]) ** 2)))


def thesis_deviation(sim_x, sim_y, meas_x, meas_y, weights: tuple[float, float] = THESIS_WEIGHTS) -> dict:
    """Components and total of the thesis objective."""
    sx, sy = _sorted(sim_x, sim_y)
    mx, my = _sorted(meas_x, meas_y)
    x_range = max(sx.max(), mx.max()) - min(sx.min(), mx.min())
    y_range = max(sy.max(), my.max()) - min(sy.min(), my.min())
    i, j = int(np.argmax(sy)), int(np.argmax(my))
    d_scaled = math.hypot((sx[i] - mx[j]) / x_range, (sy[i] - my[j]) / y_range)
    inside = (sx >= mx[0]) & (sx <= mx[-1])
    rmse = float(np.sqrt(np.mean((np.interp(sx[inside], mx, my) - sy[inside]) ** 2))) if inside.any() else math.inf
    w1, w2 = weights
    return {"d_scaled": d_scaled, "rmse": rmse, "deviation": w1 * d_scaled + w2 * rmse}
