"""Local sensitivities of the elements to parameters, measured with real solver runs.

Parameters are moved in *scaled* units so that one number means the same for all of them:
- a calibrated parameter in coded units of its calibration range (-1 = low, +1 = high; log10 for a log
  range), bounded by the range;
- a candidate effect's parameter as the fraction of the way from its "off" value to the high end of the
  registry's default range (0 = off, 1 = the high end), bounded to [0, 1].

Finite differences use common random numbers: the base point and each perturbed point run with the
same seeds, and the derivative is the mean of the per-seed differences, so the seed-to-seed scatter of
a DEM test largely cancels. Its standard error (from the spread of the per-seed differences) says
whether a sensitivity is distinguishable from simulation noise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from ..calibrate.designs import Factor
from ..model import EFFECTS
from ..params import PARAMETERS
from ..study import Study
from .elements import Element, Evaluator, values_by_element

SIGMA_FLOOR = 1e-9  # relative: an element with no uncertainty at all still gets a finite weight


@dataclass(frozen=True)
class Unknown:
    name: str  # parameter
    x0: float  # current scaled value
    lower: float
    upper: float
    step: float  # finite-difference step (scaled), pointing into the bounds
    factor: Factor | None = None  # calibrated: its range
    off: float = 0.0  # candidate: off value and the high end of the default range
    high: float = 1.0
    effect: str = ""  # "" for a calibrated parameter

    def actual(self, x: float) -> float:
        if self.factor is not None:
            return float(self.factor.to_actual(x))
        return self.off + x * (self.high - self.off)


def calibrated_unknown(study: Study, name: str, value: float, step: float) -> Unknown:
    s = study.parameters[name]
    factor = Factor(name, s.low, s.high, s.log, PARAMETERS[name].unit)
    x0 = float(np.clip(factor.to_coded(value), -1.0, 1.0))
    h = step if x0 + step <= 1.0 else -step
    return Unknown(name, x0, -1.0, 1.0, h, factor=factor)


def candidate_unknowns(effect: str, step: float = 0.25) -> list[Unknown]:
    out = []
    for name, off in EFFECTS[effect].off_values.items():
        high = PARAMETERS[name].default_range[1]
        out.append(Unknown(name, 0.0, 0.0, 1.0, step, off=off, high=high, effect=effect))
    return out


@dataclass
class Sensitivity:
    elements: list[Element]
    unknowns: list[Unknown]
    base_values: dict[str, np.ndarray]  # per element, per seed
    mean: np.ndarray  # simulated mean per element
    sim_std: np.ndarray  # replicate scatter per element, pooled over every evaluated point
    sigma: np.ndarray  # sqrt(std_meas^2 + std_sim^2)
    jacobian: np.ndarray  # d mean / d x (scaled units), per element and unknown
    jacobian_se: np.ndarray  # its standard error
    failures: list[str]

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


def measure(evaluator: Evaluator, study: Study, base: dict[str, float], unknowns: list[Unknown],
            items: list[Element], seeds: list[int], label: str,
            variants: dict[str, Study] | None = None) -> Sensitivity:
    """Run the base point and one perturbed point per unknown (all at once) and difference them.
    variants: effect -> the study with that effect switched on (for candidate unknowns). A test on which
    an effect is moot (its geometry says it cannot change the responses) is not run: sensitivity 0."""
    variants = variants or {}
    tests = list(study.tests)
    points = [(study, base, tests)]
    for u in unknowns:
        variant = variants.get(u.effect, study) if u.effect else study
        run_tests = [t for t in tests if not (u.effect and _moot(study, t, u.effect))]
        points.append((variant, {**base, u.name: u.actual(u.x0 + u.step)}, run_tests))
    results = evaluator.run(points, seeds, label=label)
    base_values = values_by_element(results[0], items)
    n_e, n_u = len(items), len(unknowns)
    jac, se = np.zeros((n_e, n_u)), np.zeros((n_e, n_u))
    pooled = [[np.nanvar(base_values[e.name], ddof=1)] if np.isfinite(base_values[e.name]).sum() > 1 else []
              for e in items]
    for j, u in enumerate(unknowns):
        values = values_by_element(results[j + 1], items)
        for i, e in enumerate(items):
            got = values[e.name]
            if not len(got):
                continue  # moot: not run
            diff = got - base_values[e.name]
            diff = diff[np.isfinite(diff)]
            if len(diff):
                jac[i, j] = float(np.mean(diff)) / u.step
                se[i, j] = float(np.std(diff, ddof=1) / math.sqrt(len(diff))) / abs(u.step) if len(diff) > 1 else 0.0
            if np.isfinite(got).sum() > 1:
                pooled[i].append(float(np.nanvar(got, ddof=1)))
    mean = np.array([float(np.nanmean(base_values[e.name])) if np.isfinite(base_values[e.name]).any() else math.nan
                     for e in items])
    sim_std = np.array([math.sqrt(np.mean(p)) if p else 0.0 for p in pooled])
    meas_std = np.array([e.measured_std for e in items])
    floor = SIGMA_FLOOR * np.maximum(np.abs([e.measured for e in items]), 1.0)
    sigma = np.maximum(np.sqrt(meas_std**2 + sim_std**2), floor)
    failures = sorted({f for r in results for f in _failure_texts(r)})
    return Sensitivity(items, unknowns, base_values, mean, sim_std, sigma, jac, se, failures)


def _moot(study: Study, test: str, effect: str) -> bool:
    from ..geometries import GEOMETRIES
    return GEOMETRIES[study.tests[test].geometry].is_moot(effect)


def _failure_texts(runs) -> list[str]:
    return [f"{test}: {r.failure}" for test, got in runs.items() for r in got if not r.ok]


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
