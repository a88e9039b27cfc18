"""Local sensitivities of the elements to parameters, measured with real solver runs.

Calibrated parameters are moved in coded units of their calibration range (-1 = low, +1 = high; log10
for a log range), bounded by the range, so that one number means the same for all of them. (Candidate
effects are probed at several magnitudes instead: probes.py.)

Finite differences use common random numbers: the base point and each perturbed point run with the
same seeds, and the derivative is the mean of the per-seed differences, so the seed-to-seed scatter of
a DEM test largely cancels. Its standard error (from the spread of the per-seed differences) says
whether a sensitivity is distinguishable from simulation noise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import lsq_linear

from ..params import PARAMETERS
from ..study import Study
from .elements import Element
from .evaluator import Evaluator, element_means, failures_of, values_by_element
from .factors import Factor
from .scatter import pooled

SIGMA_FLOOR = 1e-9  # relative: an element with no uncertainty at all still gets a finite weight
RESOLVED_T = 2.0  # a finite difference is resolved when some element changes by this many standard errors
MAX_STEP = 0.8  # coded units: the largest finite-difference step `measure_resolved` grows to


@dataclass(frozen=True)
class Unknown:
    name: str  # parameter
    x0: float  # current scaled value
    lower: float
    upper: float
    step: float  # finite-difference step (scaled), pointing into the bounds
    factor: Factor | None = None  # its calibration range (None: x is the value itself, between off and high)
    off: float = 0.0
    high: float = 1.0

    def actual(self, x: float) -> float:
        if self.factor is not None:
            return float(self.factor.to_actual(x))
        return self.off + x * (self.high - self.off)

    def at(self, x0: float) -> Unknown:
        """This unknown moved to x0, its step turned to the other side when x0 + step leaves the bounds."""
        step = self.step if self.lower <= x0 + self.step <= self.upper else -self.step
        return replace(self, x0=x0, step=step)


def calibrated_unknown(study: Study, name: str, value: float, step: float) -> Unknown:
    s = study.parameters[name]
    factor = Factor(name, s.low, s.high, s.log, PARAMETERS[name].unit)
    return Unknown(name, 0.0, -1.0, 1.0, step, factor=factor).at(float(np.clip(factor.to_coded(value), -1.0, 1.0)))


def paired_change(got: np.ndarray, base: np.ndarray) -> tuple[float, float] | None:
    """Mean of the per-seed differences got - base (common random numbers) and its standard error;
    None when no seed gave both."""
    diff = got - base
    diff = diff[np.isfinite(diff)]
    if not len(diff):
        return None
    se = float(np.std(diff, ddof=1) / math.sqrt(len(diff))) if len(diff) > 1 else 0.0
    return float(np.mean(diff)), se


@dataclass
class Sensitivity:
    elements: list[Element]
    unknowns: list[Unknown]
    base_values: dict[str, np.ndarray]  # per element, per seed
    mean: np.ndarray  # simulated mean per element
    sim_std: np.ndarray  # seed scatter per element, pooled over the store's points (scatter.py)
    sigma: np.ndarray  # sqrt(std_meas^2 + std_sim^2)
    jacobian: np.ndarray  # d mean / d x (scaled units), per element and unknown
    jacobian_se: np.ndarray  # its standard error
    failures: list[str]
    sim_dof: np.ndarray | None = None  # per element: the degrees of freedom of sim_std (None: not pooled)

    @property
    def replicates(self) -> int:
        """Seeds behind each mean (the most any element has)."""
        return max((len(v) for v in self.base_values.values()), default=1)

    @property
    def residual(self) -> np.ndarray:
        """z at the base point: (simulated - measured) / sigma."""
        measured = np.array([e.measured for e in self.elements])
        return (self.mean - measured) / self.sigma

    def weighted_jacobian(self) -> np.ndarray:
        return self.jacobian / self.sigma[:, None]

    def columns(self, names: list[str]) -> np.ndarray:
        index = [u.name for u in self.unknowns]
        return self.weighted_jacobian()[:, [index.index(n) for n in names]]

    def t_values(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(self.jacobian_se > 0, np.abs(self.jacobian) / self.jacobian_se,
                         np.where(self.jacobian != 0, np.inf, 0.0))
        return t


def finite_differences(base_values: dict[str, np.ndarray], moved, unknowns: list[Unknown],
                       items: list[Element]) -> tuple[np.ndarray, np.ndarray]:
    """d mean / d x per element and unknown, and its standard error, from the base point's values per seed
    and one run set per unknown moved by its step (`paired_change`: 0 where no seed gave both)."""
    jac, se = np.zeros((len(items), len(unknowns))), np.zeros((len(items), len(unknowns)))
    for j, (u, runs) in enumerate(zip(unknowns, moved)):
        values = values_by_element(runs, items)
        for i, e in enumerate(items):
            change = paired_change(values[e.name], base_values[e.name])
            if change is not None:
                jac[i, j], se[i, j] = change[0] / u.step, change[1] / abs(u.step)
    return jac, se


def measure(evaluator: Evaluator, study: Study, base: dict[str, float], unknowns: list[Unknown],
            items: list[Element], seeds: list[int], label: str, below_seed: int | None = None) -> Sensitivity:
    """Run the base point and one perturbed point per unknown (all at once) and difference them. The seed
    scatter is pooled over the store's runs (on seeds below `below_seed`, when given, and within the
    evaluator's `pool_scope`: scatter.pooled)."""
    tests = list(study.tests)
    points = [(study, base, tests)] + [(study, {**base, u.name: u.actual(u.x0 + u.step)}, tests) for u in unknowns]
    results = evaluator.run(points, seeds, label=label)
    base_values = values_by_element(results[0], items)
    jac, se = finite_differences(base_values, results[1:], unknowns, items)
    mean = element_means(base_values, items)
    # the store's points (below_seed, the evaluator's scope), these included
    scatter = pooled(study, items, base_values, below_seed, evaluator.pool_scope)
    sim_std = scatter.std
    meas_std = np.array([e.measured_std for e in items])
    floor = SIGMA_FLOOR * np.maximum(np.abs([e.measured for e in items]), 1.0)
    sigma = np.maximum(np.sqrt(meas_std**2 + sim_std**2), floor)
    failures = sorted({f for r in results for f in failures_of(r)})
    return Sensitivity(items, unknowns, base_values, mean, sim_std, sigma, jac, se, failures, scatter.dof)


def resolved(sens: Sensitivity, j: int) -> bool:
    """Does some element's change over unknown j's step exceed RESOLVED_T standard errors? The error is
    the larger of the per-seed differences' (common random numbers) and the one the pooled seed scatter
    gives two independent means: two seeds say little about their own difference, and a chaotic test
    (a heap, a crack) gains little from common seeds."""
    step = abs(sens.unknowns[j].step)
    change = np.abs(sens.jacobian[:, j]) * step
    se = np.maximum(sens.jacobian_se[:, j] * step, sens.sim_std * math.sqrt(2.0 / max(sens.replicates, 1)))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(se > 0, change / se, np.where(change > 0, np.inf, 0.0))
    return bool(np.any(t >= RESOLVED_T))


def _grown(u: Unknown) -> Unknown | None:
    """u with twice its step (up to MAX_STEP), on whichever side of x0 has room for the longer step (its
    own side on a tie); None when it cannot grow."""
    size = min(2.0 * abs(u.step), MAX_STEP)
    own = 1.0 if u.step >= 0 else -1.0
    options = [(min(size, (u.upper - u.x0) if sign > 0 else (u.x0 - u.lower)), sign == own, sign)
               for sign in (own, -own)]
    h, _, sign = max(options)
    return replace(u, step=float(sign * h)) if h > abs(u.step) * 1.01 else None


def measure_resolved(evaluator: Evaluator, study: Study, base: dict[str, float], unknowns: list[Unknown],
                     items: list[Element], seeds: list[int], label: str, below_seed: int | None = None) -> Sensitivity:
    """measure(), then again with twice the step for every unknown whose change no element resolves over
    the seed noise (`resolved`), until each is resolved or its step reaches MAX_STEP or the bounds. A step
    of a tenth of a range under a heap's scatter gives a sensitivity of either sign, and a calibration
    led by it walks the wrong way; the base point comes back from the store."""
    sens = measure(evaluator, study, base, unknowns, items, seeds, label, below_seed)
    while True:
        weak = {j: g for j in range(len(sens.unknowns)) if not resolved(sens, j)
                and (g := _grown(sens.unknowns[j])) is not None}
        if not weak:
            return sens
        again = measure(evaluator, study, base, list(weak.values()), items, seeds, f"{label} (larger steps)",
                        below_seed)
        jac, se, now = sens.jacobian.copy(), sens.jacobian_se.copy(), list(sens.unknowns)
        for k, (j, g) in enumerate(weak.items()):
            jac[:, j], se[:, j], now[j] = again.jacobian[:, k], again.jacobian_se[:, k], g
        sens = replace(sens, unknowns=now, jacobian=jac, jacobian_se=se, sim_std=again.sim_std, sim_dof=again.sim_dof,
                       sigma=again.sigma, failures=sorted(set(sens.failures) | set(again.failures)))


@dataclass
class Fit:
    names: list[str]
    step: np.ndarray  # scaled change of each unknown
    predicted: np.ndarray  # predicted z of each element after the change
    chi2: float


def linear_fit(residual: np.ndarray, columns: np.ndarray, unknowns: list[Unknown],
               trust: float | None = None) -> Fit:
    """min ||r + J dx||^2 within the unknowns' bounds (and |dx| <= trust): linearised least squares."""
    names = [u.name for u in unknowns]
    ok = np.isfinite(residual)
    r, J = residual[ok], columns[ok]
    if not unknowns:
        return Fit(names, np.zeros(0), residual.copy(), float(np.sum(r**2)))
    lower = np.array([u.lower - u.x0 for u in unknowns])
    upper = np.array([u.upper - u.x0 for u in unknowns])
    if trust is not None:
        lower, upper = np.maximum(lower, -trust), np.minimum(upper, trust)
    upper = np.maximum(upper, lower + 1e-12)  # lsq_linear needs lower < upper
    solution = lsq_linear(J, -r, bounds=(lower, upper), method="bvls")
    predicted = residual + columns @ solution.x
    return Fit(names, solution.x, predicted, float(np.sum(predicted[ok] ** 2)))
