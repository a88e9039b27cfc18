"""The Python face of demcal, for notebooks and scripts: the library calls the command line makes, with
results as objects (`.to_json()` for the dict the CLI prints with --json, `.to_pandas()` for a table).

    import demcal
    study = demcal.load("studies/quickstart")
    run = study.run("repose", friction_pp=0.6)          # one run, or its stored copy
    run.responses["angle_of_repose_deg"]
    study.calibrate()                                    # the study's [calibration] method
    study.compare().to_pandas()                          # measured against simulated, with z
    study.diagnose().to_pandas()                         # candidate effects, ranked
    study.add_effect("cohesion"); study.calibrate(); study.ladder().to_pandas()

The study is read again when its file (or a curve file it reads) changed since the last call, so that a
version made by `add_effect` (or an edit of study.toml) is what the next call uses. Bad input raises
demcal.errors.DemcalError (StudyInvalid lists every problem), before any solver is started. The results'
fields are written down in demcal.results.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from .core.result import responses_to_json
from .errors import DemcalError, Problem, StudyInvalid
from .results import Comparison, Diagnosis, EffectChange, Ladder, Report, Uncertainty


@dataclass(frozen=True)
class Run:
    """One solver run (or its stored copy): its key in the store, whether it worked, its responses."""
    test: str
    key: str
    ok: bool
    cached: bool
    responses: dict
    failure: dict | None
    run_dir: Path | None
    wall_time_s: float
    warnings: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {"test": self.test, "key": self.key, "ok": self.ok, "cached": self.cached,
                "responses": responses_to_json(self.responses), "failure": self.failure,
                "run_dir": str(self.run_dir) if self.run_dir else None, "wall_time_s": self.wall_time_s,
                "warnings": self.warnings}

    def to_pandas(self) -> pd.Series:
        """The scalar responses (a curve is in .responses)."""
        return pd.Series({k: v for k, v in self.responses.items() if isinstance(v, (int, float))}, name=self.test)


class Study:
    """A study folder: its tests, and the commands of the command line as methods."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.folder = self.path.parent if self.path.suffix == ".toml" else self.path
        self._read: tuple[tuple, object] | None = None
        self.definition()  # every problem of the file now, before anything runs

    def _files_read(self, study) -> tuple:
        """What a definition was read from, as (path, mtime, size): the study file and its curve files."""
        paths = [study.file] + sorted({m.file for t in study.tests.values() for m in t.measurements.values()
                                       if getattr(m, "file", None) is not None})
        stats = [(p, p.stat() if p.exists() else None) for p in paths]
        return tuple((str(p), s.st_mtime_ns if s else None, s.st_size if s else None) for p, s in stats)

    def definition(self):
        """The validated study as demcal reads it now (demcal.study.Study): read again when its file or a
        curve file it reads changed since the last call (an add_effect, an edit), else the same one."""
        from .study import load as load_study
        if self._read is not None:
            files, study = self._read
            try:
                if self._files_read(study) == files:
                    return study
            except OSError:
                pass
        study = load_study(self.path)
        self._read = (self._files_read(study), study)
        return study

    def _measured(self):
        """The study, refused while a measurement is still a placeholder of `demcal init`."""
        study = self.definition()
        study.require_measurements()
        return study

    @property
    def name(self) -> str:
        return self.definition().name

    @property
    def tests(self) -> list[str]:
        return list(self.definition().tests)

    def __repr__(self) -> str:
        study = self.definition()
        return (f"<demcal study {study.name!r}: tests {', '.join(study.tests)}; model {study.model.contact_law} + "
                f"[{', '.join(study.model.effects)}]>")

    def run(self, test: str, seed: int = 1, timeout_s: float | None = None, **parameters: float) -> Run:
        """One run of `test` at the study's parameters with `parameters` overriding them (as --set)."""
        from .runs.executors import Job, run_job
        study = self.definition()
        spec_test = study.test(test)
        spec = study.spec(spec_test.name, parameters, seed)  # validates every value: nothing runs on bad input
        result = run_job(Job(spec, study.store, study.folder, timeout_s or spec_test.timeout_s))
        return Run(spec_test.name, result.key, result.ok, result.cached, dict(result.responses),
                   result.failure.to_json() if result.failure else None, result.run_dir, result.wall_time_s,
                   list(result.warnings))

    def calibrate(self, stage: str = "verify", workers: int | None = None, quiet: bool = True):
        """The study's [calibration] method to `stage` (the DoE chain's screen, ascent, rsm or verify): its
        summary, a CalibrationSummary of the method's own (calibrate/method.py)."""
        from .calibrate.registry import ENGINES, calibrate
        study = self._measured()
        if study.calibration is None:
            raise StudyInvalid([Problem(str(study.file), "calibration", "the study has no [calibration] table",
                                        "targets = [\"test.observable\"], see README")])
        engine = ENGINES[study.calibration.method]
        return engine.summary_type.from_json(calibrate(study, stage, workers, quiet))

    def compare(self, replicates: int = 3, workers: int | None = None, quiet: bool = True) -> Comparison:
        """Every test at the calibrated parameters: measured against simulated, z, trends."""
        from .diagnosis.compare import compare
        return Comparison.from_json(compare(self._measured(), replicates, workers, quiet))

    def diagnose(self, replicates: int = 3, candidates: list[str] | None = None, workers: int | None = None,
                 quiet: bool = True) -> Diagnosis:
        """The candidate effects ranked by real refits; result.verdict says what is missing."""
        from .diagnosis.diagnose import diagnose
        return Diagnosis.from_json(diagnose(self._measured(), replicates, workers, quiet, candidates=candidates))

    def add_effect(self, effect: str, ranges: list[str] | None = None) -> EffectChange:
        """Switch `effect` on as a new model version (the previous one is archived)."""
        from .versions import add_effect
        return EffectChange.from_json(add_effect(self.folder, effect, ranges or []))

    def ladder(self, replicates: int = 3, workers: int | None = None, quiet: bool = True) -> Ladder:
        """Every model version with its errors, AIC/BIC and solver runs."""
        from .versions import ladder
        self._measured()
        return Ladder.from_json(ladder(self.folder, replicates, workers, quiet))

    def uncertainty(self, replicates: int = 3, workers: int | None = None, quiet: bool = True) -> Uncertainty:
        """Standard deviations and correlations of the calibrated parameters."""
        from .calibrate.uncertainty import parameter_uncertainty
        return Uncertainty.from_json(parameter_uncertainty(self._measured(), replicates, workers, quiet))

    def report(self, runs: bool = True, workers: int | None = None, quiet: bool = True) -> Report:
        """The self-contained HTML report; result.report is its path."""
        from .report import write_report
        study = self._measured() if runs else self.definition()  # without runs it only reads what is on disk
        return Report.from_json(write_report(study, runs=runs, workers=workers, quiet=quiet))


def load(path: str | Path) -> Study:
    """A study folder (or its study.toml), validated; raises DemcalError with every problem of the file."""
    if not isinstance(path, (str, Path)):
        raise DemcalError(f"load: expected a study folder or a study.toml path, got {type(path).__name__}")
    return Study(path)
