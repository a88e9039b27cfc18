"""What the model is compared on, and running parameter points on a study's tests.

An *element* is one number the model must reproduce: a scalar measurement, or the mean of a measured
curve over one of its regions (elastic, pre-peak, peak, post-peak; or x bins for a curve without a
peak). Curves enter the diagnosis region by region so that a 200-point curve does not outweigh a
single measured peak force, and so that the report can say *where* along the curve the model departs.

Uncertainties: a scalar's `std` is the scatter of the laboratory replicates; a curve's `std` (its y
unit) when given, else 5 % of its peak (stated in the output). The simulation's scatter is the
standard deviation of the replicate seeds. Both enter z = residual / sqrt(std_meas^2 + std_sim^2).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from ..core.curve import Curve
from ..core.result import RunResult
from ..geometries import GEOMETRIES
from ..responses.curves import regions
from ..runs.batch import check_failure_limit, run_many
from ..study import CurveMeasurement, ScalarMeasurement, Study

COMPARE_SEED_BASE = 1000  # the seeds of verification, comparison and diagnosis: 1001, 1002, ...


def comparison_seeds(replicates: int) -> list[int]:
    return [COMPARE_SEED_BASE + i for i in range(1, replicates + 1)]


@dataclass(frozen=True)
class Element:
    test: str
    observable: str
    measured: float
    measured_std: float
    unit: str
    region: str = ""  # "" for a scalar
    x: tuple[float, ...] = ()  # the measured abscissae of the region (curves)
    std_assumed: bool = False  # a curve without a stated std

    @property
    def name(self) -> str:
        return f"{self.test}.{self.observable}" + (f"[{self.region}]" if self.region else "")

    def simulated(self, responses: dict) -> float:
        """This element's value in one run's responses (NaN when the run does not give it)."""
        value = responses.get(self.observable)
        if value is None:
            return math.nan
        if not self.region:
            return float(value) if not isinstance(value, Curve) else math.nan
        sx, sy = value.arrays()
        order = np.argsort(sx)
        sx, sy = sx[order], sy[order]
        inside = [v for v in self.x if sx[0] <= v <= sx[-1]]
        if not inside:  # the simulated curve stopped before this region
            return math.nan
        return float(np.mean(np.interp(inside, sx, sy)))


def elements(study: Study, names: list[tuple[str, str]] | None = None) -> list[Element]:
    """Every measurement of the study (or the listed (test, observable) pairs) as elements."""
    out = []
    for test in study.tests.values():
        units = {o.name: o.unit for o in GEOMETRIES[test.geometry].observables}
        for observable, m in test.measurements.items():
            if names is not None and (test.name, observable) not in names:
                continue
            if isinstance(m, ScalarMeasurement):
                out.append(Element(test.name, observable, m.value, m.std, units[observable]))
            elif isinstance(m, CurveMeasurement):
                x, y = np.asarray(m.x_values), np.asarray(m.y_values)
                for region, idx in regions(x, y):
                    out.append(Element(test.name, observable, float(np.mean(y[idx])), m.y_std(), units[observable],
                                       region=region, x=tuple(float(v) for v in x[idx]),
                                       std_assumed=m.std is None))
    return out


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

    def run(self, points: list[tuple[Study, dict[str, float], list[str]]], seeds: list[int],
            label: str) -> list[dict[str, list[RunResult]]]:
        """points: (study variant, parameter overrides, tests to run). Returns, per point, the runs of
        each test in seed order. All points go to the runner at once so every core is busy."""
        specs, where, timeouts = [], [], []
        for i, (study, values, tests) in enumerate(points):
            for test in tests:
                for seed in seeds:
                    specs.append(study.spec(test, values, seed))
                    where.append((i, test))
                    timeouts.append(study.tests[test].timeout_s)
        if not specs:
            return [{} for _ in points]
        first = points[0][0]
        results = run_many(specs, first.store, first.folder, timeouts, self.workers, label=label, quiet=self.quiet)
        self.count.add(results)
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


def write_result(study: Study, name: str, data: dict, markdown_text: str) -> None:
    """STUDY/diagnosis/<name>.json and .md (of this version: an archived one writes into its folder)."""
    from ..calibrate.tables import write_json
    from ..core.fileio import atomic_write, output_folder
    out = output_folder(study.outputs, "diagnosis")
    write_json(out, name, data)
    atomic_write(out / f"{name}.md", markdown_text)
