"""Solve fitted response surfaces for measured targets inside the design box.

The target is usually met on a whole curve or surface of settings. We sample it: local
minimisations of the desirability distance from a Sobol set of starts; the distinct solutions that
meet every target within tolerance are the solution set, reported with its spread. The chosen point
is, by rule, the solution nearest the design centre (smallest coded norm), refined by a constrained
minimisation (minimise |x|^2 subject to meeting the targets).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy import optimize
from scipy.stats import qmc

Predictor = Callable[[np.ndarray], float]  # coded point -> predicted response


@dataclass
class Solution:
    chosen: np.ndarray
    predicted: list[float]
    solutions: np.ndarray  # coded, one row per distinct solution
    met: bool
    rule: str = "nearest the design centre (smallest coded distance) among points meeting every target"
    notes: list[str] = field(default_factory=list)


def solve(predictors: list[Predictor], targets: list[float], dim: int, weights: list[float] | None = None,
          tolerance: float = 1e-4, starts: int = 64, seed: int = 1) -> Solution:
    weights = weights or [1.0] * len(targets)

    def distance(x):
        return sum(w * ((p(x) - t) / t) ** 2 for p, t, w in zip(predictors, targets, weights))

    bounds = [(-1.0, 1.0)] * dim
    sample = 2 * qmc.Sobol(d=dim, scramble=True, seed=seed).random(starts) - 1
    found = []
    for x0 in sample:
        res = optimize.minimize(distance, x0, bounds=bounds, method="L-BFGS-B")
        found.append((res.fun, np.clip(res.x, -1, 1)))
    best = min(f for f, _ in found)
    met = best <= tolerance**2
    threshold = tolerance**2 if met else best * (1 + 1e-6) + 1e-12
    good = [x for f, x in found if f <= threshold]
    distinct: list[np.ndarray] = []
    for x in good:
        if all(np.linalg.norm(x - y) > 1e-3 for y in distinct):
            distinct.append(x)
    notes = [] if met else [f"no point in the design box meets every target; closest distance {best ** 0.5:.3g} "
                            "(relative)"]
    start = min(distinct, key=np.linalg.norm)
    chosen = start
    if met:
        constraints = [{"type": "eq", "fun": (lambda x, p=p, t=t: (p(x) - t) / t)} for p, t in zip(predictors, targets)]
        if len(targets) <= dim:
            res = optimize.minimize(lambda x: float(x @ x), start, bounds=bounds, constraints=constraints,
                                    method="SLSQP")
            if res.success and distance(res.x) <= tolerance**2:
                chosen = np.clip(res.x, -1, 1)
    return Solution(chosen, [float(p(chosen)) for p in predictors], np.array(distinct), met, notes=notes)
