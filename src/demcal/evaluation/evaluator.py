"""Running parameter points on a study's tests through the store (parallel, cached, failures as values),
and reading the elements' values from the runs."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from ..core.result import RunResult
from ..runs.batch import check_failure_limit, run_many
from ..study import Study
from .elements import Element


@dataclass
class RunCount:
    runs: int = 0  # distinct solver runs asked for
    started: int = 0  # of those, run now (not from the store)
    failed: int = 0

    def add(self, results: list[RunResult]) -> None:
        keys = {r.key: r for r in results}
        self.runs += len(keys)
        self.started += sum(1 for r in keys.values() if not r.cached)
        self.failed += sum(1 for r in keys.values() if not r.ok)


@dataclass
class Evaluator:
    """Runs parameter points on a study's tests through the store (parallel, cached, failures as values)."""

    workers: int | None = None
    quiet: bool = False
    count: RunCount = field(default_factory=RunCount)
    limit_failures: bool = True  # stop at the study's max_failed_fraction per batch (Optuna counts trials instead)
    # the run keys a seed scatter measured through this evaluator may be pooled over (None: the whole store);
    # every run it returns joins them, so a calibration that replays its path from the store pools as it did
    pool_scope: set[str] | None = None

    def run(self, points: list[tuple[Study, dict[str, float], list[str]]], seeds: list[int],
            label: str, point_seeds: list[list[int]] | None = None) -> list[dict[str, list[RunResult]]]:
        """points: (study variant, parameter overrides, tests to run); every point runs `seeds`, or its own
        seeds from `point_seeds`. Returns, per point, the runs of each test in seed order. All points go to
        the runner at once so every core is busy."""
        specs, where, timeouts = [], [], []
        for i, (study, values, tests) in enumerate(points):
            for test in tests:
                for seed in (point_seeds[i] if point_seeds is not None else seeds):
                    specs.append(study.spec(test, values, seed))
                    where.append((i, test))
                    timeouts.append(study.tests[test].timeout_s)
        if not specs:
            return [{} for _ in points]
        first = points[0][0]
        results = run_many(specs, first.store, first.folder, timeouts, self.workers, label=label, quiet=self.quiet)
        self.count.add(results)
        if self.pool_scope is not None:
            self.pool_scope.update(r.key for r in results)
        if self.limit_failures:
            limit = first.calibration.max_failed_fraction if first.calibration else 0.5
            check_failure_limit(results, label, limit)
        out: list[dict[str, list[RunResult]]] = [{} for _ in points]
        for result, (i, test) in zip(results, where):
            out[i].setdefault(test, []).append(result)
        return out


def values_by_element(runs: dict[str, list[RunResult]], items: list[Element]) -> dict[str, np.ndarray]:
    """Per element, its value in each seed's run (NaN for a failed run or a test not run)."""
    out = {}
    for e in items:
        got = runs.get(e.test)
        out[e.name] = (np.array([e.simulated(r.responses) if r.ok else math.nan for r in got]) if got
                       else np.array([]))
    return out


def element_means(values: dict[str, np.ndarray], items: list[Element]) -> np.ndarray:
    """Per element, the mean over its seeds' values (NaN when none gave it)."""
    return np.array([float(np.nanmean(values[e.name])) if np.isfinite(values[e.name]).any() else math.nan
                     for e in items])


def distinct_runs(*runs: dict[str, list[RunResult]]) -> int:
    """How many distinct solver runs (content hashes) stand behind these runs per test."""
    return len({r.key for got in runs for rs in got.values() for r in rs})


def failures_of(runs: dict[str, list[RunResult]]) -> list[str]:
    return sorted({f"{test}: {r.failure}" for test, got in runs.items() for r in got if not r.ok})


def calibrated_point(study: Study) -> tuple[dict[str, float], str]:
    """The calibrated parameters of this version (calibration/summary.json), or the start values."""
    summary = study.outputs / "calibration" / "summary.json"
    current = study.start_values()
    if summary.is_file():
        data = json.loads(summary.read_text())
        values = data.get("parameters")
        if values and set(values) == set(current):
            return {k: float(v) for k, v in values.items()}, str(summary.relative_to(study.folder))
    return current, "not calibrated yet: fixed values and range starts/centres"
