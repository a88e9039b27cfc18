"""What a study has done, read back for the report: its model versions, each version's comparison with
the runs behind it, the calibration outputs of the current version and the diagnosis.

Solver runs: the comparison of a version that has none on disk, or whose runs are no longer the
study's (compare.json keeps their keys), is made now, through the store (every run the calibration or
an earlier comparison made is reused; `runs=False` reads only what is on disk: the written comparisons,
and the runs behind them when the store still holds them, for the curves and the 3-D renders)."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..core.result import RunResult
from ..diagnosis.compare import current_comparison
from ..evaluation.evaluator import Evaluator
from ..study import Study
from ..versions import current_version, load_version


@dataclass
class Version:
    number: int
    study: Study
    comparison: dict | None  # diagnosis/compare.json of this version
    runs: dict[str, list[RunResult]] = field(default_factory=dict)  # test -> the comparison's runs, seed order

    @property
    def label(self) -> str:
        effects = ", ".join(self.study.model.effects) or "no effects"
        return f"v{self.number} ({effects})"


def _json(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def _csv(path: Path) -> pd.DataFrame | None:
    return pd.read_csv(path) if path.is_file() else None


@dataclass
class StudyRecord:
    study: Study  # the current version
    versions: list[Version]
    summary: dict | None  # calibration/summary.json
    calibration_dir: Path
    diagnosis: dict | None  # the newest version's diagnosis (add-effect archives it with its version)
    diagnosis_version: int | None = None
    solver_runs: int = 0  # runs the report itself started
    notes: list[str] = field(default_factory=list)  # what the report did that the reader should know

    def table(self, name: str) -> pd.DataFrame | None:
        return _csv(self.calibration_dir / f"{name}.csv")

    def anovas(self, stage: str) -> dict[str, dict]:
        """target -> the reduced-model ANOVA of stage screen or rsm (as the chain wrote it)."""
        out = {}
        for path in sorted(self.calibration_dir.glob(f"{stage}_anova_*.json")):
            data = json.loads(path.read_text())
            out[path.stem.removeprefix(f"{stage}_anova_")] = data.get("reduced", data)
        return out

    @property
    def method(self) -> str:
        return (self.study.calibration.method if self.study.calibration else "") or ""


def _stored_runs(study: Study, comparison: dict | None) -> dict[str, list[RunResult]]:
    """The runs behind a written comparison, from the store (nothing is run: `runs=False`): test -> runs in
    seed order, only when every one of them is there and they are the runs the comparison was made from."""
    from ..runs.runner import spec_key
    if not comparison or "run_keys" not in comparison:
        return {}
    out: dict[str, list[RunResult]] = {}
    for test in study.tests:
        keys = [spec_key(study.spec(test, comparison["parameters"], seed), study.folder)
                for seed in comparison.get("seeds", [])]
        out[test] = [r for r in map(study.store.finished, keys) if r is not None]
    keys = sorted(r.key for got in out.values() for r in got)
    return out if keys == comparison["run_keys"] else {}


def collect(study: Study, runs: bool = True, workers: int | None = None, quiet: bool = False) -> StudyRecord:
    evaluator = Evaluator(workers, quiet, limit_failures=False)
    versions, notes = [], []
    newest = current_version(study.folder)
    for number in range(1, newest + 1):
        version_study = study if number == newest else load_version(study.folder, number)
        path = version_study.outputs / "diagnosis" / "compare.json"
        if not runs:
            comparison = _json(path)
            versions.append(Version(number, version_study, comparison, _stored_runs(version_study, comparison)))
            continue
        # the z-scores must belong to the runs drawn: a comparison whose runs changed is made again
        comparison, version_runs, why = current_comparison(version_study, evaluator, label=f"report v{number}")
        if why:
            notes.append(f"v{number}: diagnosis/compare.json was made again because {why}")
        versions.append(Version(number, version_study, comparison, version_runs))
    calibration_dir = study.outputs / "calibration"
    diagnosis, diagnosis_version = None, None
    for version in reversed(versions):
        diagnosis = _json(version.study.outputs / "diagnosis" / "diagnosis.json")
        if diagnosis is not None:
            diagnosis_version = version.number
            break
    return StudyRecord(study, versions, _json(calibration_dir / "summary.json"), calibration_dir, diagnosis,
                       diagnosis_version, solver_runs=evaluator.count.started, notes=notes)
