"""`method = "optuna"`: Optuna optimisation of the calibrated parameters against scalars and whole curves.

Trials are asked in batches as wide as the executor's workers, run through the runner (cached,
parallel, failures as values) and told back (ask/tell). A trial whose runs all failed is an Optuna FAIL
trial with the reason in its user attributes, never a crash. The study lives in an Optuna storage:
by default SQLite in STUDY/calibration/optuna.db (readable by optuna-dashboard), or any storage URL
(`storage = "postgresql://..."`, or `journal:PATH` for a journal file on a shared disk). A killed
calibration resumes from it: trials left RUNNING by the killed process are marked FAIL ("interrupted")
and their parameters enqueued again, so their runs come back from the store.

Objective: see evaluation/objectives.py. Stops when every target is within `tolerance_z` measurement stds, when
`max_runs` solver runs are spent, after `patience` trials without improvement (0 = off), or after
`trials` trials; the summary says which. The best trial is verified with new seeds.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..core.fileio import output_folder
from ..core.tables import write_json, write_table
from ..errors import Problem, StudyInvalid
from ..evaluation import objectives
from ..evaluation.evaluator import Evaluator
from ..evaluation.seeds import comparison_seeds
from ..study import CurveMeasurement, ScalarMeasurement
from ..study.methods import OPTUNA
from .method import CalibrationMethod, CalibrationSummary, value_lines


def _sampler(name: str, seed: int):
    import optuna
    samplers = {"tpe": lambda: optuna.samplers.TPESampler(seed=seed),
                "cmaes": lambda: optuna.samplers.CmaEsSampler(seed=seed),
                "gp": lambda: optuna.samplers.GPSampler(seed=seed),
                "random": lambda: optuna.samplers.RandomSampler(seed=seed),
                "qmc": lambda: optuna.samplers.QMCSampler(seed=seed, scramble=True)}
    import importlib.util
    needs = {"gp": "torch", "cmaes": "cmaes"}.get(name)
    if needs and importlib.util.find_spec(needs) is None:  # Optuna imports these only when it first samples
        raise StudyInvalid([Problem("calibration.optuna", "sampler", f"sampler '{name}' needs the package "
                                    f"'{needs}', which is not installed (nothing was run)", f"pip install {needs}")])
    try:
        return samplers[name]()
    except ImportError as exc:  # cmaes / torch are optional dependencies of Optuna
        raise StudyInvalid([Problem("calibration.optuna", "sampler", f"sampler '{name}' needs a package that is "
                                    f"not installed: {exc}", "pip install cmaes (cmaes) or torch (gp)")])


def storage_url(study) -> str:
    """The study's Optuna storage: [calibration.optuna] storage, or SQLite in its calibration folder."""
    configured = study.calibration.table("optuna")["storage"] if study.calibration else ""
    return configured or f"sqlite:///{(study.outputs / 'calibration' / 'optuna.db').resolve()}"


def optuna_study_name(study) -> str:
    """One Optuna study per demcal study and model version (its effects): a shared storage keeps them apart."""
    return f"{study.name}-{'+'.join(study.model.effects) or 'base'}"


SCHEMA_ATTEMPTS = 8  # processes opening one fresh database at once race to create its tables


def open_storage(url: str):
    """The Optuna storage behind `url`, safe to open from several processes at once.

    Optuna creates an RDB storage's tables on first open, and two processes doing that together
    fail with "table ... already exists" (optuna/optuna#1092, #4621: a calibration starting while
    optuna-dashboard, a second worker or a test opens the same new file). The loser of that race
    opens again: by then the tables exist and opening only reads them. SQLite waits up to 60 s on a
    lock instead of failing at once."""
    import optuna
    import sqlalchemy.exc
    if url.startswith("journal:"):
        from optuna.storages.journal import JournalFileBackend, JournalStorage
        return JournalStorage(JournalFileBackend(url[len("journal:"):]))
    engine = {"connect_args": {"timeout": 60}} if url.startswith("sqlite:") else None
    for attempt in range(SCHEMA_ATTEMPTS):
        try:
            return optuna.storages.RDBStorage(url, engine_kwargs=engine)
        except sqlalchemy.exc.DBAPIError:  # OperationalError / IntegrityError / ProgrammingError by dialect
            if attempt == SCHEMA_ATTEMPTS - 1:
                raise
            time.sleep(0.05 * (attempt + 1))


@dataclass(frozen=True, repr=False)
class OptunaSummary(CalibrationSummary):
    method: str
    sampler: str
    storage: str  # the Optuna storage URL (optuna-dashboard opens it)
    optuna_study: str
    trials: int
    failed_trials: int
    stopped: str
    best_trial: int
    objective: float  # the best trial's, sum of the scaled squared components
    components: dict[str, float]  # the best trial's objective by target


@dataclass
class OptunaCalibration(CalibrationMethod):
    settings = OPTUNA
    summary_type = OptunaSummary
    state_files = ("optuna.db*",)  # the default storage (SQLite and its journal): a run again resumes its trials

    def __post_init__(self):
        super().__post_init__()
        self.evaluator = Evaluator(self.workers, self.quiet, limit_failures=False)  # failed trials are FAIL trials
        self.targets = [(t, o, self.study.tests[t].measurements[o]) for t, o in self.config.targets]

    # --- the objective ------------------------------------------------------------------------------
    def components(self, runs: dict) -> tuple[dict, dict]:
        """Per target: its error measure and its scaled value (for the sum of squares)."""
        raw, scaled = {}, {}
        for test, observable, m in self.targets:
            name = f"{test}.{observable}"
            got = [r.responses[observable] for r in runs.get(test, []) if r.ok and observable in r.responses]
            if not got:
                return {}, {}
            if isinstance(m, ScalarMeasurement):
                value = float(np.mean(got))
                sim_std = float(np.std(got, ddof=1)) if len(got) > 1 else 0.0  # replicate seeds: measured scatter
                raw[name] = value
                raw[f"{name}.relative_error"] = objectives.relative_error(value, m.value)
                raw[f"{name}.simulation_std"] = sim_std
                std = math.hypot(m.std, sim_std) or abs(m.value) * 0.01
                scaled[name] = objectives.scaled_error(value, m.value, std)
            elif isinstance(m, CurveMeasurement):
                per_seed = []
                for curve in got:
                    x, y = curve.arrays()
                    if self.cfg["curve_objective"] == "thesis":
                        d = objectives.thesis_deviation(x, y, m.x_values, m.y_values, (self.cfg["w1"], self.cfg["w2"]))
                        per_seed.append((d["deviation"], d))
                    else:
                        rmse = objectives.curve_rmse(x, y, m.x_values, m.y_values)
                        per_seed.append((rmse, {"rmse": rmse}))
                value = float(np.mean([v for v, _ in per_seed]))
                raw[name] = value
                for key in per_seed[0][1]:
                    raw[f"{name}.{key}"] = float(np.mean([d[key] for _, d in per_seed]))
                scale = m.y_std() * (self.cfg["w2"] if self.cfg["curve_objective"] == "thesis" else 1.0)
                scaled[name] = value / scale
        return raw, scaled

    # --- the loop -----------------------------------------------------------------------------------
    @staticmethod
    def describe(summary: OptunaSummary) -> list[str]:
        return [f"calibration of {summary.study} (optuna, {summary.sampler}): targets "
                f"{', '.join(summary.targets)}",
                f"  {summary.trials} trial(s), {summary.failed_trials} failed; stopped: {summary.stopped}; "
                f"best trial {summary.best_trial} (objective {summary.objective:.4g}); storage "
                f"{summary.storage}",
                f"  watch or browse it: optuna-dashboard {summary.storage}  (pip install 'demcal[dashboard]')"
                ] + value_lines(summary)

    def run(self, until: str = "verify") -> dict:
        import optuna
        from optuna.distributions import FloatDistribution
        from optuna.trial import TrialState
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        output_folder(self.study.outputs, "calibration")
        url = storage_url(self.study)
        ostudy = self._open_study(url)
        settings = self.study.parameters
        space = {n: FloatDistribution(settings[n].low, settings[n].high, log=settings[n].log)
                 for n in self.config.factors}
        base = self.study.start_values()
        width = max(1, self.workers or self.evaluator_width())
        while (stop := self._stop_reason(ostudy)) is None:
            done = sum(1 for t in ostudy.trials if t.state in (TrialState.COMPLETE, TrialState.FAIL))
            self._run_trials(ostudy, [ostudy.ask(space) for _ in range(min(width, self.cfg["trials"] - done))], base)
        completed = [t for t in ostudy.trials if t.state == TrialState.COMPLETE]
        history = pd.DataFrame([{"trial": t.number, "state": t.state.name, **t.params,
                                 "objective": t.value, **t.user_attrs.get("components", {}),
                                 "failure": t.user_attrs.get("failure", "")} for t in ostudy.trials])
        write_table(self.out, "optuna_trials", history, f"Optuna trials ({self.cfg['sampler']}, storage {url}); "
                    f"stopped: {stop}")
        if not completed:
            raise StudyInvalid([Problem(str(self.study.file), "calibration", "every Optuna trial failed: see "
                                        f"{self.out / 'optuna_trials.md'}")])
        best = ostudy.best_trial
        values = {**base, **best.params}
        summary = {"study": self.study.name, "method": "optuna", "sampler": self.cfg["sampler"], "storage": url,
                   "optuna_study": ostudy.study_name, "targets": [f"{t}.{o}" for t, o, _ in self.targets],
                   "factors": list(self.config.factors), "trials": len(ostudy.trials),
                   "failed_trials": sum(1 for t in ostudy.trials if t.state == TrialState.FAIL),
                   "stopped": stop, "best_trial": best.number, "objective": best.value,
                   "components": best.user_attrs.get("components", {}), "parameters": values,
                   "calibrated": dict(best.params), "runs": {"trials": vars(self.evaluator.count).copy()}}
        if until == "verify":
            summary["verification"] = self.verify(values)
            total = vars(self.evaluator.count)
            summary["runs"]["verify"] = {k: total[k] - summary["runs"]["trials"][k] for k in total}
        summary["notes"] = self.notes
        write_json(self.out, "summary", summary)
        return summary

    def _open_study(self, url: str):
        """The study's Optuna study, resumed: trials a killed run left RUNNING are failed and enqueued
        again; a new one gets its Sobol seed trials."""
        import optuna
        from optuna.trial import TrialState
        name = optuna_study_name(self.study)
        storage = open_storage(url)
        existing = len(optuna.create_study(study_name=name, storage=storage, load_if_exists=True,
                                           direction="minimize").trials)
        # the sampler's seed moves on with the history: a resumed calibration must not propose again
        # the points its killed predecessor already tried (same seed, same random start-up points)
        ostudy = optuna.load_study(study_name=name, storage=storage,
                                   sampler=_sampler(self.cfg["sampler"], self.cfg["seed"] + existing))
        for t in ostudy.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):  # left by a killed run
            ostudy.tell(t.number, state=TrialState.FAIL)
            ostudy.set_user_attr(f"interrupted_{t.number}", "left RUNNING by a killed calibration; re-enqueued")
            ostudy.enqueue_trial(t.params, skip_if_exists=True)
            self.notes.append(f"trial {t.number} was interrupted by a kill: marked FAIL, its point run again")
        if not ostudy.trials and self.cfg["seed_trials"]:
            from scipy.stats import qmc
            sample = qmc.Sobol(len(self.config.factors), scramble=True, seed=self.cfg["seed"]).random(
                self.cfg["seed_trials"])
            for row in sample:
                ostudy.enqueue_trial({n: self._from_unit(n, u) for n, u in zip(self.config.factors, row)})
        return ostudy

    def _stop_reason(self, ostudy) -> str | None:
        """Which stopping rule ends the search now (None: go on); too many failed trials raise."""
        from optuna.trial import TrialState
        done = [t for t in ostudy.trials if t.state in (TrialState.COMPLETE, TrialState.FAIL)]
        completed = [t for t in done if t.state == TrialState.COMPLETE]
        if len(done) >= self.cfg["trials"]:
            return f"trials ({self.cfg['trials']}) done"
        if completed and all(abs(v) <= self.cfg["tolerance_z"]
                             for k, v in ostudy.best_trial.user_attrs.get("scaled", {}).items()):
            return f"every target within {self.cfg['tolerance_z']:g} measurement std(s)"
        failed = len(done) - len(completed)
        if len(done) >= 10 and failed > self.config.max_failed_fraction * len(done):
            from ..runs.batch import TooManyFailures
            reasons = sorted({t.user_attrs.get("failure", "") for t in done if t.state == TrialState.FAIL})
            raise TooManyFailures(f"optuna: {failed} of {len(done)} trials failed (limit "
                                  f"{self.config.max_failed_fraction:.0%}, [calibration] max_failed_fraction): "
                                  + "; ".join(reasons)[:500])
        if self.evaluator.count.runs >= self.cfg["max_runs"]:
            return f"run budget spent ({self.evaluator.count.runs} runs; max_runs {self.cfg['max_runs']})"
        if self.cfg["patience"] and completed:
            best_number = ostudy.best_trial.number
            if sum(1 for t in completed if t.number > best_number) >= self.cfg["patience"]:
                return f"stalled: {self.cfg['patience']} trials without improvement"
        return None

    def _run_trials(self, ostudy, trials: list, base: dict[str, float]) -> None:
        """Run one batch of asked trials (every core busy) and tell Optuna each objective or failure."""
        from optuna.trial import TrialState
        seeds = list(range(1, self.config.replicates + 1))
        points = [(self.study, {**base, **t.params}, sorted({t_ for t_, _, _ in self.targets})) for t in trials]
        results = self.evaluator.run(points, seeds, label="optuna")
        for trial, runs in zip(trials, results):
            raw, scaled = self.components(runs)
            if not scaled:
                reasons = sorted({str(r.failure) for got in runs.values() for r in got if not r.ok})
                trial.set_user_attr("failure", "; ".join(reasons) or "no response")
                ostudy.tell(trial, state=TrialState.FAIL)
                continue
            trial.set_user_attr("components", raw)
            trial.set_user_attr("scaled", scaled)
            ostudy.tell(trial, float(sum(v * v for v in scaled.values())))

    def evaluator_width(self) -> int:
        from ..runs.executors import default_workers
        return default_workers()

    def _from_unit(self, name: str, u: float) -> float:
        s = self.study.parameters[name]
        if s.log:
            return float(math.exp(math.log(s.low) + u * (math.log(s.high) - math.log(s.low))))
        return float(s.low + u * (s.high - s.low))

    def verify(self, values: dict[str, float]) -> dict:
        seeds = comparison_seeds(self.config.verify_replicates)
        (runs,) = self.evaluator.run([(self.study, values, sorted({t for t, _, _ in self.targets}))], seeds,
                                     label="verify")
        raw, scaled = self.components(runs)
        out = {}
        for test, observable, m in self.targets:
            name = f"{test}.{observable}"
            if isinstance(m, ScalarMeasurement):
                got = [r.responses[observable] for r in runs[test] if r.ok]
                std = float(np.std(got, ddof=1)) if len(got) > 1 else 0.0
                combined = math.sqrt(m.std**2 + std**2)
                z = (raw[name] - m.value) / combined if combined > 0 else 0.0
                out[name] = {"measured": m.value, "measured_std": m.std, "simulated": raw.get(name),
                             "simulated_std": std, "replicates": len(got),
                             "relative_error": raw.get(f"{name}.relative_error"), "z": z,
                             "within_uncertainty": bool(abs(z) <= 2.0)}
            else:
                out[name] = {"measured": float("nan"), "measured_std": m.y_std(), "simulated": raw.get(name),
                             "simulated_std": None, "replicates": len(runs[test]), "relative_error": float("nan"),
                             "z": scaled.get(name), "within_uncertainty": bool(abs(scaled.get(name, math.inf)) <= 2.0),
                             "curve_objective": self.cfg["curve_objective"]}
        write_table(self.out, "verification", pd.DataFrame([{"target": n, **v} for n, v in out.items()]),
                    f"Verification at the best trial (seeds {seeds})")
        return out
