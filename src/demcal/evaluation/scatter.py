"""The simulation's seed scatter of each element, pooled over every point the study's store holds.

Two or three seeds at one point say little about a test's scatter: the standard deviation of two values
has one degree of freedom, and 13 % of the time it comes out below a sixth of the true one, which makes a
sound model look six times too far from its measurement. A DEM test's seed scatter changes slowly with
the parameters, so every point of the store that ran the same test (same solver, geometry, conditions,
contact law, effects and material) with two or more seeds adds its within-point deviations. Points whose
mean differs from this point's by more than a factor of two are left out, so a scatter that grows with
the response (a force) is not carried to where the response is smaller.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.result import RunResult
from ..runs.listing import rows
from ..study import Study
from .elements import Element

LEVEL_FACTOR = 2.0


@dataclass(frozen=True)
class Scatter:
    std: np.ndarray  # per element: pooled seed standard deviation
    dof: np.ndarray  # per element: its degrees of freedom (sum of n - 1 over the points pooled)
    points: np.ndarray  # per element: how many points entered


def _model_signature(spec) -> tuple:
    return (spec.solver, spec.geometry, spec.conditions, spec.contact_law, spec.effects, spec.material, spec.wall)


def store_groups(study: Study, below_seed: int | None = None,
                 keys: set[str] | None = None) -> dict[str, list[list[RunResult]]]:
    """Per test of the study, the store's finished runs of that test and model, grouped by parameter point
    (only those on seeds below `below_seed`, and only those whose run key is in `keys`, when given)."""
    wanted = {name: _model_signature(study.spec(name)) for name in study.tests}
    groups: dict[tuple, list[RunResult]] = {}
    for row in rows(study):
        r = row.result
        if r is None or not r.ok or row.test not in wanted or _model_signature(r.spec) != wanted[row.test]:
            continue
        if below_seed is not None and r.spec.seed >= below_seed:
            continue
        if keys is not None and r.key not in keys:
            continue
        groups.setdefault((row.test, r.spec.parameters), []).append(r)
    out: dict[str, list[list[RunResult]]] = {}
    for (test, _), runs in groups.items():
        out.setdefault(test, []).append(runs)
    return out


def pool(groups: list[np.ndarray], level: float) -> tuple[float, int, int]:
    """Pooled standard deviation, its degrees of freedom and the number of groups pooled: the groups of two
    or more finite values whose mean lies within LEVEL_FACTOR of `level` (any, when level is 0 or NaN)."""
    ss, df, k = 0.0, 0, 0
    for v in groups:
        v = v[np.isfinite(v)]
        if len(v) < 2:
            continue
        m = float(np.mean(v))
        if math.isfinite(level) and level != 0 and not (m * level > 0 and abs(level) / LEVEL_FACTOR <= abs(m)
                                                        <= abs(level) * LEVEL_FACTOR):
            continue
        ss += float(np.sum((v - m) ** 2))
        df += len(v) - 1
        k += 1
    return (math.sqrt(ss / df) if df else 0.0), df, k


def pooled(study: Study, items: list[Element], here: dict[str, np.ndarray], below_seed: int | None = None,
           keys: set[str] | None = None) -> Scatter:
    """The pooled seed scatter of every element. `here`: per element, the values at the point being judged
    (its level decides which points are pooled; its own seeds are pooled too, from the store; when the
    store holds none, they alone). `below_seed`, `keys`: pool only runs on lower seeds, or with these run
    keys (`store_groups`)."""
    groups = store_groups(study, below_seed, keys)
    std, dof, points = np.zeros(len(items)), np.zeros(len(items), int), np.zeros(len(items), int)
    for i, e in enumerate(items):
        mine = np.asarray(here.get(e.name, np.array([])), float)
        level = float(np.nanmean(mine)) if np.isfinite(mine).any() else math.nan
        values = [np.array([e.simulated(r.responses) for r in runs], float) for runs in groups.get(e.test, [])]
        std[i], dof[i], points[i] = pool(values, level)
        if not dof[i]:
            std[i], dof[i], points[i] = pool([mine], math.nan)
    return Scatter(std, dof, points)


def chi2_noise_sd(z: np.ndarray, tau: np.ndarray) -> float:
    """Standard deviation of a measured chi2 = sum z^2 when each z carries noise of sd tau (the seed
    scatter of a mean over the replicates, in units of sigma): var(z^2) = 4 z^2 tau^2 + 2 tau^4."""
    ok = np.isfinite(z) & np.isfinite(tau)
    return float(math.sqrt(np.sum(4 * z[ok] ** 2 * tau[ok] ** 2 + 2 * tau[ok] ** 4)))


def seed_noise(sens, seeds: int = 0) -> np.ndarray:
    """Seed noise of a simulated mean over the replicates (or over `seeds` seeds), in units of each
    element's sigma."""
    return sens.sim_std / math.sqrt(seeds or sens.replicates) / sens.sigma


SPREAD_RELATIVE_FLOOR = 1e-3  # a model scatter below this fraction of the value is a deterministic test's


def excess_spread(items: list[Element], model_std: np.ndarray, model_dof: np.ndarray) -> np.ndarray:
    """Per element, how far the laboratory's replicates scatter beyond the model's seeds: the one-sided z
    of ln(s_lab / s_model), whose standard error is sqrt(1/(2 dof_lab) + 1/(2 dof_model)) (the log of a
    sample standard deviation), 0 where the model scatters as much or more. NaN where the two cannot be
    compared: a curve region, a laboratory value without two replicates or with no scatter, a model without
    two seeds, or a deterministic test (the model's seeds agree within SPREAD_RELATIVE_FLOOR of the value:
    the laboratory's scatter there is its reading, not its specimens)."""
    z = np.full(len(items), math.nan)
    for i, e in enumerate(items):
        s_model, dof = float(model_std[i]), int(model_dof[i])
        if (e.region or e.replicates < 2 or not e.measured_std > 0 or dof < 1
                or not s_model > SPREAD_RELATIVE_FLOOR * max(abs(e.measured), 1e-300)):
            continue
        se = math.sqrt(1.0 / (2 * (e.replicates - 1)) + 1.0 / (2 * dof))
        z[i] = max(0.0, math.log(e.measured_std / s_model) / se)
    return z
