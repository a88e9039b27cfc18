"""Refits with real solver runs: what the current model, and the model with each candidate effect, can
reach when its parameters are fitted again together.

Each hypothesis (the baseline: the calibrated parameters alone; a candidate: those plus the magnitude
of each of the effect's parameters) gets the same budget of ROUNDS real evaluations. A round proposes a
point from a surrogate, inside a trust region around the best point so far whose radius follows the
real runs (`adapt_trust`), and runs it on every test with fresh seeds (never the calibration's or the
comparison's):

    z(dx, a) = r + J dx + sum_k G_k(a_k) / sigma + delta(a)

r the residual at the calibrated point, J the measured sensitivities to the calibrated parameters
(coded units), G_k(a_k) the measured change when the effect's parameter k alone is at magnitude a_k
(linear between the probed magnitudes: cohesion's threshold and other non-linear responses are in G,
not a tangent), delta what the surrogate missed at the real points so far (0 in the first round). For
an effect of one parameter delta is interpolated over the magnitude through every real point and the
calibrated point, so an overshoot at a large magnitude bends the curve there while a smaller magnitude
keeps what it measured; otherwise it is the gap at the best real point. The magnitudes are searched on
a grid, the calibrated parameters by bounded linear least squares inside the trust region. The
reported chi2 of a hypothesis is the lowest *measured* one of its rounds.

A hypothesis whose next proposal still predicts a chi2 lower than its best measured one by more than
noise gets up to EXTRA_ROUNDS more (`unfinished`): the same rule for the baseline and every candidate.

The lowest of several noisy chi2 values is lower than the chi2 of its point (the luck of the seeds is
selected with it): the baseline's best point and each contender's are run again on seeds of their own,
CONFIRM_FACTOR times as many as the refit's, and those chi2 values, with their smaller seed noise, are
the ones judged (`best` returns the confirmation). A candidate whose gain passes every bar of "beyond
noise" but the seed noise's is undecided: its point and the baseline's (at the calibrated point too) run
on SETTLE_FACTOR times the confirmation's seeds (`settle` in diagnose.py), and those means are judged.

A best point whose confirmation is worse than the refit's measurement of it by more than the seed noise of
the two (`held`) was carried by the luck of its few seeds: a first crack that scatters between specimens
fits on two and not on four. That refit, and the baseline's with the same budget, continues for up to
HOLD_ROUNDS rounds on the confirmation's seeds from the confirmed point (`continue_unheld` in diagnose.py),
with J measured again there, the effect on (a calibrated parameter whose part the effect changes is
misjudged by the calibrated point's J), and a new best point is confirmed again on seeds of its own.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import lsq_linear
from scipy.stats import chi2 as chi2_dist

from ..evaluation.scatter import chi2_noise_sd
from .probes import Probe

ROUNDS = 2
CONFIRM_FACTOR = 2  # a confirmation runs this many times the refit's seeds
SETTLE_FACTOR = 2  # an undecided comparison runs on this many times the confirmation's seeds
EXTRA_ROUNDS = 4  # at most this many more for a hypothesis whose refit has not finished (`unfinished`)
HOLD_ROUNDS = 4  # at most this many on the confirmation's seeds for a refit whose best point did not hold
TRUST_START, TRUST_MAX, TRUST_MIN = 0.3, 0.6, 0.02  # coded units of the calibration ranges
GRID = {1: 41, 2: 21}  # grid points per magnitude, by the number of the effect's parameters; more: 9


@dataclass
class Evaluation:
    """One real point of a hypothesis: its calibrated coordinates, magnitude, simulated means, z, chi2."""

    coded: np.ndarray
    magnitude: np.ndarray  # one per parameter of the effect (empty for the baseline)
    predicted_z: np.ndarray
    mean: np.ndarray = field(default_factory=lambda: np.zeros(0))
    z: np.ndarray = field(default_factory=lambda: np.zeros(0))
    chi2: float = math.inf
    failures: list[str] = field(default_factory=list)
    origin: str = ""  # a baseline control: the candidate whose refitted calibrated coordinates it ran at
    confirmed: bool = False  # the best point run again on seeds of its own (`confirm` in diagnose.py)
    seeds: int = 0  # how many seeds its means are over (0: the diagnosis's replicates)
    continued: bool = False  # a round on the confirmation's seeds, after its best point did not hold (`held`)
    at_calibrated: bool = False  # the baseline at the calibrated point itself, on seeds of its own (confirm, settle)

    @property
    def predicted_chi2(self) -> float:
        return float(np.nansum(self.predicted_z**2))


@dataclass
class Hypothesis:
    name: str  # "baseline" or the effect
    probe: Probe | None
    evaluations: list[Evaluation] = field(default_factory=list)
    runs: int = 0  # distinct solver runs of its refit rounds
    trust: float = TRUST_START  # the trust region's radius for its next proposal (`adapt_trust`)

    @property
    def best(self) -> Evaluation | None:
        """The confirmations when any were run (their chi2 is not the lowest of several noisy ones): per
        point its measurement on the most seeds, and of those the lowest chi2; else the point of the lowest
        measured chi2."""
        done = [e for e in self.evaluations if e.z.size]
        confirmed = [e for e in done if e.confirmed]
        if confirmed:
            per_point: dict[tuple, Evaluation] = {}
            for e in confirmed:
                key = (tuple(np.round(e.coded, 9)), tuple(np.round(e.magnitude, 9)), e.at_calibrated)
                if key not in per_point or e.seeds >= per_point[key].seeds:
                    per_point[key] = e
            return min(per_point.values(), key=lambda e: e.chi2)
        return min(done, key=lambda e: e.chi2) if done else None


def _shift(probe: Probe | None, a: np.ndarray, n: int) -> np.ndarray:
    return probe.at(a) if probe is not None else np.zeros(n)


def usable_magnitudes(probe: Probe | None) -> np.ndarray:
    """Per parameter, the largest probed magnitude up to which every probe gave every element (a failed
    run stops it: the surrogate does not reach past what was measured)."""
    if probe is None:
        return np.zeros(0)
    tops = np.zeros(len(probe.parameters))
    for p in range(len(probe.parameters)):
        for k in range(1, len(probe.magnitudes)):
            if not np.all(np.isfinite(probe.shift[p, k])):
                break
            tops[p] = float(probe.magnitudes[k])
    return tops


def _grid(tops: np.ndarray) -> list[np.ndarray]:
    if not len(tops):
        return [np.zeros(0)]
    size = GRID.get(len(tops), 9)
    axes = [np.linspace(0.0, t, size) if t > 0 else np.array([0.0]) for t in tops]
    return [np.array(a) for a in itertools.product(*axes)]


def propose(r: np.ndarray, jw: np.ndarray, sigma: np.ndarray, x0: np.ndarray, lower: np.ndarray, upper: np.ndarray,
            probe: Probe | None, delta, centre: np.ndarray, trust: float) -> Evaluation:
    """The surrogate's best point: magnitudes on a grid, calibrated coordinates by bounded least squares.
    r and delta (a function of the magnitudes: `correction`) in z units; x0, lower, upper, centre in coded
    units."""
    ok = np.isfinite(r)
    lo = np.maximum(lower, centre - trust) - x0
    hi = np.minimum(upper, centre + trust) - x0
    hi = np.maximum(hi, lo + 1e-12)
    best = None
    for a in _grid(usable_magnitudes(probe)):
        base = r + _shift(probe, a, len(r)) / sigma + delta(a)
        if jw.shape[1]:
            dx = lsq_linear(jw[ok], -base[ok], bounds=(lo, hi), method="bvls").x
        else:
            dx = np.zeros(0)
        z = base + jw @ dx
        chi2 = float(np.sum(z[ok] ** 2))
        if best is None or chi2 < best[0] - 1e-12:
            best = (chi2, Evaluation(x0 + dx, a, z))
    return best[1]


def surrogate_z(r: np.ndarray, jw: np.ndarray, sigma: np.ndarray, x0: np.ndarray, probe: Probe | None,
                coded: np.ndarray, a: np.ndarray) -> np.ndarray:
    return r + (jw @ (coded - x0) if jw.shape[1] else 0.0) + _shift(probe, a, len(r)) / sigma


def correction(h: Hypothesis, r: np.ndarray, jw: np.ndarray, sigma: np.ndarray, x0: np.ndarray,
               start_chi2: float = math.inf):
    """delta(a): what the surrogate missed at the hypothesis's real points (see the module's text). With
    several effect parameters (or none) it is the gap at the best real point, and none while no real
    point beats the calibrated one (start_chi2), where the surrogate is exact."""
    done = [e for e in h.evaluations if e.z.size and math.isfinite(e.chi2)]
    if not done:
        return lambda a: np.zeros(len(r))
    gaps = [e.z - surrogate_z(r, jw, sigma, x0, h.probe, e.coded, e.magnitude) for e in done]
    gaps = [np.where(np.isfinite(g), g, 0.0) for g in gaps]
    if h.probe is None or len(h.probe.parameters) != 1:
        i = min(range(len(done)), key=lambda i: done[i].chi2)
        best = gaps[i] if done[i].chi2 < start_chi2 else np.zeros(len(r))
        return lambda a: best
    by_magnitude: dict[float, list[np.ndarray]] = {0.0: [np.zeros(len(r))]}  # exact at the calibrated point
    for e, g in zip(done, gaps):
        by_magnitude.setdefault(float(e.magnitude[0]), []).append(g)
    mags = np.array(sorted(by_magnitude))
    table = np.array([np.mean(by_magnitude[m], axis=0) for m in mags])
    return lambda a: np.array([np.interp(float(a[0]), mags, table[:, i]) for i in range(len(r))])


def adapt_trust(h: Hypothesis, evaluation: Evaluation, reference_chi2: float, centre: np.ndarray) -> None:
    """A trust region that follows the real runs (as in any trust-region least squares): halve it when
    the step did not lower the best measured chi2, or lowered it by less than a quarter of what the
    surrogate promised; double it (up to TRUST_MAX) when the step reached the region's edge and kept
    three quarters of the promise. A strongly non-linear response (bonds breaking, a heap's threshold)
    so gets small steps, a linear one long ones, and no hypothesis is judged on a step the surrogate
    could not be trusted to take."""
    actual = reference_chi2 - evaluation.chi2
    promised = reference_chi2 - evaluation.predicted_chi2
    if not math.isfinite(actual) or actual <= 0 or (promised > 0 and actual < 0.25 * promised):
        h.trust = max(TRUST_MIN, 0.5 * h.trust)
    elif promised > 0 and actual >= 0.75 * promised and np.max(np.abs(evaluation.coded - centre), initial=0.0) \
            >= 0.99 * h.trust:
        h.trust = min(TRUST_MAX, 2.0 * h.trust)


def score(evaluation: Evaluation, means: np.ndarray, measured: np.ndarray, sigma: np.ndarray,
          required: np.ndarray) -> None:
    """Fill in the measured z and chi2 of a real point; a point that lost an element the base point had
    (a failed run) cannot win: chi2 = inf."""
    evaluation.mean = means
    evaluation.z = (means - measured) / sigma
    if np.any(required & ~np.isfinite(evaluation.z)):
        evaluation.chi2 = math.inf
    else:
        evaluation.chi2 = float(np.nansum(evaluation.z**2))


# the smallest further chi2 gain a refit pursues: chi2_99(1), so a single element's noise cannot keep a refit
# going. A refit may therefore stop up to this much above its optimum, and differences of chi2 between
# refits below it are not resolved by them (verdict.py's ties use it).
REFIT_RESOLUTION = float(chi2_dist.ppf(0.99, 1))


def unfinished(best: Evaluation | None, proposal: Evaluation, tau: np.ndarray) -> bool:
    """The next proposal (from the surrogate corrected at the real points so far) predicts a chi2 lower
    than the best measured one by more than noise: 3 sd of that chi2's seed noise, and at least
    REFIT_RESOLUTION."""
    if best is None or not math.isfinite(best.chi2):
        return False
    margin = max(REFIT_RESOLUTION, 3.0 * chi2_noise_sd(best.z, tau))
    return best.chi2 - proposal.predicted_chi2 > margin


def held(refit: Evaluation, again: Evaluation, tau_refit: np.ndarray, tau_again: np.ndarray) -> bool:
    """Did a refit's best point hold on seeds of its own: its confirmation's chi2 exceeds the refit's
    measurement of the point by no more than noise (3 sd of the two chi2 values' seed noise, and at least
    REFIT_RESOLUTION)? A failed confirmation is not luck of the seeds: it counts as held (it cannot win)."""
    if not (math.isfinite(again.chi2) and math.isfinite(refit.chi2)):
        return True
    sd = math.hypot(chi2_noise_sd(refit.z, tau_refit), chi2_noise_sd(again.z, tau_again))
    return again.chi2 - refit.chi2 <= max(REFIT_RESOLUTION, 3.0 * sd)
