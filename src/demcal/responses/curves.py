"""Curves (x, y with names and units) and the features the papers read off them."""
from __future__ import annotations

import numpy as np


def peak(x: np.ndarray, y: np.ndarray, drop: float = 1.0) -> tuple[int, float, float]:
    """(index, x, y) of a loading curve's peak: with drop >= 1 its highest force; with drop < 1 the first
    force the curve then falls from by that fraction before rising above it again (the strength at the
    first crack, as a laboratory reads a brittle beam that carries load again after cracking). A fall from
    below half the highest force is seating or start-up noise, not a crack. A curve that never falls that
    far (a hardening curve) peaks at its highest force."""
    i = int(np.argmax(y))
    if drop < 1:
        top = -np.inf
        for j, value in enumerate(y[: i + 1]):
            if value > top:
                top, k = value, j
            elif top >= 0.5 * y[i] and value <= (1 - drop) * top:
                i = k
                break
    return i, float(x[i]), float(y[i])


def elastic_slope(x: np.ndarray, y: np.ndarray, low: float = 0.1, high: float = 0.5, drop: float = 1.0) -> float:
    """Least-squares slope of the pre-peak segment between low and high fractions of the peak (`peak`)."""
    i, _, ypk = peak(x, y, drop)
    pre = slice(0, i + 1)
    xs, ys = x[pre], y[pre]
    mask = (ys >= low * ypk) & (ys <= high * ypk)
    if mask.sum() < 2:
        mask = ys <= high * ypk
    if mask.sum() < 2:
        return float("nan")
    slope, _ = np.polyfit(xs[mask], ys[mask], 1)
    return float(slope)


def work_to_peak(x: np.ndarray, y: np.ndarray, drop: float = 1.0) -> float:
    i, _, _ = peak(x, y, drop)
    return float(np.trapezoid(y[: i + 1], x[: i + 1])) if i > 0 else 0.0


def loading_test(displacement_mm: np.ndarray, force_N: np.ndarray, reaction_N: np.ndarray,
                 drop: float = 1.0) -> dict:
    """Responses of a displacement-controlled loading test (bending, compression, tension, shear), read at
    the peak `peak` finds with `drop`.

    The quasi-static check is the mean support reaction over the mean loading force in a few
    records around the peak (1 when inertia is negligible).
    """
    i, d_peak, f_peak = peak(displacement_mm, force_N, drop)
    window = slice(max(0, i - 2), i + 3)
    return {
        "peak_force_N": f_peak,
        "displacement_at_peak_mm": d_peak,
        "elastic_slope_N_mm": elastic_slope(displacement_mm, force_N, drop=drop),
        "work_to_peak_mJ": work_to_peak(displacement_mm, force_N, drop),
        "quasi_static_ratio": float(np.mean(reaction_N[window]) / np.mean(force_N[window])),
    }


def broken_fraction(values: dict) -> float:
    """Fraction of the initial bonds broken at the end (0 when the specimen had no bonds), from a run's
    values `bonds_initial` and `bonds_final`."""
    initial = values.get("bonds_initial", 0)
    return (initial - values.get("bonds_final", 0)) / initial if initial else 0.0


def regions(x, y, bins: int = 4) -> list[tuple[str, np.ndarray]]:
    """Split a measured curve into the regions where a model can depart from it: (name, point indices).

    A curve with a peak followed by a drop of 5 % or more (a failure curve) is split into elastic (up to
    half the peak), pre-peak (up to 95 % of it), peak (the points within 95 % of it) and post-peak.
    Any other curve (a profile, a hardening curve) is split into `bins` equal ranges of x."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    n = len(x)
    i_peak = int(np.argmax(y))
    top = y[i_peak]
    if 0 < i_peak < n - 1 and top > 0 and y[i_peak:].min() < 0.95 * top:
        rising = np.arange(i_peak + 1)
        i50 = int(rising[y[: i_peak + 1] >= 0.5 * top][0])
        i95 = int(rising[y[: i_peak + 1] >= 0.95 * top][0])
        j95 = i_peak
        while j95 + 1 < n and y[j95 + 1] >= 0.95 * top:
            j95 += 1
        parts = [("elastic", np.arange(0, i50 + 1)), ("pre_peak", np.arange(i50 + 1, i95)),
                 ("peak", np.arange(i95, j95 + 1)), ("post_peak", np.arange(j95 + 1, n))]
    else:
        edges = np.linspace(x.min(), x.max(), bins + 1)
        which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bins - 1)
        parts = [(f"x {edges[k]:.4g}-{edges[k + 1]:.4g}", np.flatnonzero(which == k)) for k in range(bins)]
    return [(name, idx) for name, idx in parts if len(idx)]
