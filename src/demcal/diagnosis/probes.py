"""What each candidate effect does to every element, measured with real solver runs at several magnitudes.

Each parameter of the effect is switched on by itself (the effect's other parameters off), from its
"off" value towards the high end of its plausible range (the registry's default range), at the
fractions MAGNITUDES of the way: rolling resistance between particles and against the walls are probed
apart, since a material may have one without the other. Effects such as cohesion act only above a
threshold, size spread and shape act non-linearly: one small step from "off" (a derivative) says little
about what the effect can do, so the probe measures the response at a quarter, half and the whole of
the range. The refit adds the parameters' changes (refit.py corrects the sum with real runs).

Every probe runs with the seeds of the base point (common random numbers): the change of an element is
the mean of the per-seed differences, its standard error their spread. A change is *seen* when it is
2.5 standard errors from zero and at least half the element's measurement uncertainty (a change the
laboratory could not see is no signature, and a deterministic test, whose per-seed differences are
all equal, is judged against the measurement, not against a zero standard error).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..evaluation.elements import Element
from ..evaluation.sensitivity import paired_change
from ..geometries import GEOMETRIES
from ..model import EFFECTS
from ..params import PARAMETERS
from ..study import Study

MAGNITUDES = (0.25, 0.5, 1.0)
SEEN_T = 2.5
SEEN_FRACTION_OF_STD = 0.5


def setting(effect: str, magnitudes) -> dict[str, float]:
    """The effect's parameters at the given magnitudes, one per parameter in registry order
    (0 = off, 1 = the high end of each default range)."""
    out = {}
    for (name, off), a in zip(EFFECTS[effect].off_values.items(), magnitudes):
        high = PARAMETERS[name].default_range[1]
        out[name] = off + float(a) * (high - off)
    return out


def moot_tests(study: Study, effect: str) -> set[str]:
    return {t.name for t in study.tests.values() if GEOMETRIES[t.geometry].is_moot(effect)}


@dataclass
class Probe:
    """One candidate's measured change of every element (simulated unit), per parameter and magnitude."""

    effect: str
    parameters: list[str]
    magnitudes: np.ndarray  # starts with 0
    shift: np.ndarray  # (parameters, magnitudes, elements): mean change against the base point; [:, 0] is 0
    se: np.ndarray  # its standard error
    failures: list[str]

    def _between(self, table: np.ndarray, k: int, ak: float) -> np.ndarray:
        """Per element, table[k] (shift or se) linear between the probed magnitudes, at magnitude ak."""
        return np.array([np.interp(ak, self.magnitudes, table[k, :, i]) for i in range(table.shape[2])])

    def at(self, a) -> np.ndarray:
        """The change at magnitudes a (one per parameter): each parameter's change, linear between the
        probed magnitudes, added up."""
        return sum((self._between(self.shift, k, ak) for k, ak in enumerate(a)), np.zeros(self.shift.shape[2]))

    def se_at(self, a) -> np.ndarray:
        """The standard error of at(a), interpolated as at(a) is: the probes share the base point's seeds, so
        the errors of two neighbouring magnitudes are taken as fully correlated. Between "off" (exact: no
        change) and the first probe it shrinks in proportion; a magnitude near "off" is never given the
        off point's zero (which would make any change it predicts look certain)."""
        var = sum((self._between(self.se, k, ak) ** 2 for k, ak in enumerate(a)), np.zeros(self.se.shape[2]))
        return np.sqrt(var)

    def seen(self, items: list[Element]) -> np.ndarray:
        """Per element: does any probed magnitude of any parameter change it visibly (module docstring)?"""
        std = np.array([e.measured_std for e in items])
        change = np.abs(self.shift)
        visible = (change >= SEEN_FRACTION_OF_STD * std[None, None, :]) & (change >= SEEN_T * self.se) & (change > 0)
        return np.any(visible, axis=(0, 1))


def probe_points(study: Study, base: dict[str, float], effect: str) -> list[tuple[Study, dict[str, float], list[str]]]:
    """The evaluator points of one candidate's probes, parameter by parameter (tests on which the effect
    is moot are not run)."""
    variant = study.with_effect(effect)
    tests = [t for t in study.tests if t not in moot_tests(study, effect)]
    n = len(EFFECTS[effect].off_values)
    points = []
    for k in range(n):
        for a in MAGNITUDES:
            magnitudes = [a if j == k else 0.0 for j in range(n)]
            points.append((variant, {**base, **setting(effect, magnitudes)}, tests))
    return points


def make_probe(effect: str, base_values: dict[str, np.ndarray], probe_values: list[dict[str, np.ndarray]],
               items: list[Element], failures: list[str]) -> Probe:
    """Differences of each probe's per-seed values from the base point's (same seeds)."""
    names = list(EFFECTS[effect].off_values)
    n_m, n_e = len(MAGNITUDES) + 1, len(items)
    shift, se = np.zeros((len(names), n_m, n_e)), np.zeros((len(names), n_m, n_e))
    for index, values in enumerate(probe_values):
        k, m = divmod(index, len(MAGNITUDES))
        for i, e in enumerate(items):
            got = values.get(e.name, np.array([]))
            if not len(got):  # moot: not run, no change
                continue
            change = paired_change(got, base_values[e.name])
            shift[k, m + 1, i], se[k, m + 1, i] = change if change is not None else (math.nan, 0.0)
    return Probe(effect, names, np.array((0.0,) + MAGNITUDES), shift, se, failures)
