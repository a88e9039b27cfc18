"""`method = "surrogate"`: a neural-network surrogate trained on real runs, searched by differential
evolution for the measured values, verified with real runs, retrained with the verified points.

The Caragana paper's GA-BP-GA, with well-kept parts instead of hand-written ones:
1. a design of real runs over the calibration ranges: a Latin hypercube (default), a central composite
   design (the paper's 81 CCD runs) or every run of the current model already in the store;
2. scikit-learn MLPRegressor (one hidden layer, tanh, L-BFGS), inputs in coded units, outputs
   standardised. The hidden size is chosen by 5-fold cross-validation among S = round(sqrt(n + l)) + c,
   c = 1..10 (n inputs, l outputs: the paper's rule, whose candidates it tried by hand); the data are
   split 70/30 and the correlation R of the network with the runs is reported on both parts, as the
   paper does. (The paper optimises the initial weights with a genetic algorithm; L-BFGS from several
   seeded starts, kept by cross-validation, does that job here.)
3. scipy's differential_evolution (a genetic-family search) over the network for the targets:
   minimise sum_l ((prediction_l - measured_l) / std_l)^2 inside the ranges;
4. real runs at the result with new seeds; if a target is still outside `tolerance_z` stds, the verified
   point joins the training data and steps 2-4 repeat, up to `iterations` rounds.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..core.fileio import output_folder
from ..core.tables import write_json, write_table
from ..errors import Problem, StudyInvalid
from ..evaluation.elements import Element, elements
from ..evaluation.evaluator import Evaluator, values_by_element
from ..evaluation.seeds import comparison_seeds
from ..study.methods import SURROGATE
from . import designs
from .method import CalibrationMethod, CalibrationSummary, value_lines

CV_FOLDS = 5
RESTARTS = 3  # seeded L-BFGS starts per hidden size


def hidden_size_candidates(n_inputs: int, n_outputs: int) -> list[int]:
    base = round(math.sqrt(n_inputs + n_outputs))
    return [base + c for c in range(1, 11)]


def fit_network(X: np.ndarray, Y: np.ndarray, seed: int = 0) -> dict:
    """Choose the hidden size by cross-validation, fit on 70 %, report R on train and test."""
    from sklearn.compose import TransformedTargetRegressor
    from sklearn.exceptions import ConvergenceWarning, DataConversionWarning
    from sklearn.model_selection import KFold, cross_val_score, train_test_split
    from sklearn.neural_network import MLPRegressor
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    def network(h: int, start: int):
        mlp = MLPRegressor(hidden_layer_sizes=(h,), activation="tanh", solver="lbfgs", max_iter=5000,
                           alpha=1e-4, random_state=start)
        return TransformedTargetRegressor(make_pipeline(StandardScaler(), mlp), transformer=StandardScaler())

    warnings.filterwarnings("ignore", category=DataConversionWarning)  # one-output fits: a 1-column Y is fine
    warnings.filterwarnings("ignore", category=ConvergenceWarning)  # kept or dropped by cross-validation
    X_train, X_test, Y_train, Y_test = train_test_split(X, Y, test_size=0.3, random_state=seed)
    folds = KFold(min(CV_FOLDS, len(X_train)), shuffle=True, random_state=seed)
    scores = {}
    for h in hidden_size_candidates(X.shape[1], Y.shape[1]):
        scores[h] = max(float(np.mean(cross_val_score(network(h, seed + k), X_train, Y_train, cv=folds,
                                                      scoring="neg_mean_squared_error")))
                        for k in range(RESTARTS))
    best_h = max(scores, key=scores.get)
    fitted = [network(best_h, seed + k).fit(X_train, Y_train) for k in range(RESTARTS)]
    model = min(fitted, key=lambda m: float(np.mean((m.predict(X_train).reshape(Y_train.shape) - Y_train) ** 2)))

    def r(X_, Y_):
        P = model.predict(X_).reshape(Y_.shape)
        return [float(np.corrcoef(P[:, j], Y_[:, j])[0, 1]) if np.std(Y_[:, j]) > 0 else float("nan")
                for j in range(Y_.shape[1])]
    final = network(best_h, seed).fit(X, Y)  # all data for the search
    return {"model": final, "hidden_size": best_h, "cv_mse": {int(h): -s for h, s in scores.items()},
            "r_train": r(X_train, Y_train), "r_test": r(X_test, Y_test), "n_train": len(X_train),
            "n_test": len(X_test)}


def search(model, measured: np.ndarray, std: np.ndarray, n_inputs: int, seed: int = 0) -> tuple[np.ndarray, float]:
    from scipy.optimize import differential_evolution
    result = differential_evolution(lambda x: float(np.sum(((model.predict(x[None, :])[0] - measured) / std) ** 2)),
                                    [(-1.0, 1.0)] * n_inputs, seed=seed, tol=1e-8, maxiter=300, polish=True)
    return result.x, float(result.fun)


@dataclass(frozen=True, repr=False)
class SurrogateSummary(CalibrationSummary):
    method: str
    design: str
    rounds: int
    stopped: str
    hidden_size: int  # of the network chosen by cross-validation
    r_train: dict[str, float]  # per target: correlation of the network with the runs it learned from
    r_test: dict[str, float]  # and with those it did not
    scale: dict[str, float]  # per target: the std the misfit is scaled by


@dataclass
class SurrogateCalibration(CalibrationMethod):
    settings = SURROGATE
    summary_type = SurrogateSummary

    def __post_init__(self):
        super().__post_init__()
        self.evaluator = Evaluator(self.workers, self.quiet)
        self.items: list[Element] = elements(self.study, list(self.config.targets))
        s = self.study.parameters
        self.factors = [designs.Factor(n, s[n].low, s[n].high, s[n].log) for n in self.config.factors]
        self.tests = sorted({e.test for e in self.items})
        self._variances: dict[str, list[float]] = {}

    def _actual(self, coded_row) -> dict[str, float]:
        return {f.name: float(f.to_actual(c)) for f, c in zip(self.factors, coded_row)}

    def _evaluate(self, coded: np.ndarray, seeds: list[int], label: str) -> np.ndarray:
        base = self.study.start_values()
        points = [(self.study, {**base, **self._actual(row)}, self.tests) for row in coded]
        results = self.evaluator.run(points, seeds, label=label)
        out = []
        for runs in results:
            values = values_by_element(runs, self.items)
            out.append([float(np.nanmean(values[e.name])) if np.isfinite(values[e.name]).any() else np.nan
                        for e in self.items])
            for e in self.items:  # replicate seeds: the simulation scatter, pooled over the design
                if np.isfinite(values[e.name]).sum() > 1:
                    self._variances.setdefault(e.name, []).append(float(np.nanvar(values[e.name], ddof=1)))
        return np.array(out)

    def _sigma(self) -> np.ndarray:
        """sqrt(std_meas^2 + std_sim^2): the measurement's std and the pooled seed scatter (if replicates > 1)."""
        out = []
        for e in self.items:
            sim = math.sqrt(np.mean(self._variances[e.name])) if self._variances.get(e.name) else 0.0
            out.append(math.hypot(e.measured_std, sim) or 0.01 * abs(e.measured))
        return np.array(out)

    def _design(self) -> np.ndarray:
        kind = self.cfg["design"]
        if kind == "store":
            return self._from_store()
        design = designs.build(kind, self.factors, runs=self.cfg["samples"], centre=self.cfg["centre"],
                               seed=self.cfg["seed"])
        return design.coded[[f.name for f in self.factors]].to_numpy(dtype=float)

    def _from_store(self) -> np.ndarray:
        """Every completed run of the current model in the store, for the targets' tests (their points)."""
        import json

        from ..core.spec import RunSpec
        rows = []
        base = self.study.start_values()
        for path in sorted(self.study.store.root.glob("*/result.json")):
            data = json.loads(path.read_text())
            spec = RunSpec.from_json(data["spec"])
            params = spec.params
            if not data.get("ok") or not all(f.low <= params.get(f.name, math.nan) <= f.high for f in self.factors):
                continue
            # the same test, model, material and fixed parameters: only the factors may differ
            point = {**base, **{f.name: params[f.name] for f in self.factors}}
            if any(self.study.spec(test, point, spec.seed).canonical() == spec.canonical() for test in self.tests):
                rows.append(tuple(float(f.to_coded(params[f.name])) for f in self.factors))
        unique = sorted(set(rows))
        if len(unique) < 2 * len(self.factors) + 2:
            raise StudyInvalid([Problem(str(self.study.file), "calibration.surrogate.design",
                                        f"the store holds {len(unique)} distinct points of this model inside the "
                                        "ranges: too few to train on", "latin_hypercube or central_composite")])
        return np.array(unique)

    @staticmethod
    def describe(summary: SurrogateSummary) -> list[str]:
        return [f"calibration of {summary.study} (surrogate, {summary.design} design): targets "
                f"{', '.join(summary.targets)}",
                f"  {summary.rounds} round(s); stopped: {summary.stopped}; network hidden size "
                f"{summary.hidden_size}; R train/test " + ", ".join(
                    f"{n} {summary.r_train[n]:.3f}/{summary.r_test[n]:.3f}" for n in summary.r_train)
                ] + value_lines(summary)

    def run(self, until: str = "verify") -> dict:
        seeds = list(range(1, self.config.replicates + 1))
        X = self._design()
        Y = self._evaluate(X, seeds, "surrogate design")
        measured = np.array([e.measured for e in self.items])
        std = self._sigma()
        rounds, stop, best = [], None, None
        for round_ in range(1, self.cfg["iterations"] + 1):
            ok = np.all(np.isfinite(Y), axis=1)
            if ok.sum() < 2 * X.shape[1] + 2:
                raise StudyInvalid([Problem(str(self.study.file), "calibration.surrogate",
                                            f"only {int(ok.sum())} design points gave every target: too few")])
            fit = fit_network(X[ok], Y[ok], seed=self.cfg["seed"])
            x_star, predicted_cost = search(fit["model"], measured, std, X.shape[1], seed=self.cfg["seed"])
            predicted = fit["model"].predict(x_star[None, :])[0]
            check = self._evaluate(x_star[None, :], comparison_seeds(self.config.verify_replicates), "verify")[0]
            z = (check - measured) / std
            rounds.append({"round": round_, "design_points": int(ok.sum()), "hidden_size": fit["hidden_size"],
                           **{f"r_train.{e.name}": r for e, r in zip(self.items, fit["r_train"])},
                           **{f"r_test.{e.name}": r for e, r in zip(self.items, fit["r_test"])},
                           **self._actual(x_star), **{f"predicted.{e.name}": p for e, p in zip(self.items, predicted)},
                           **{f"verified.{e.name}": v for e, v in zip(self.items, check)},
                           "max_abs_z": float(np.nanmax(np.abs(z)))})
            if best is None or np.nanmax(np.abs(z)) < best[2]:
                best = (x_star, check, float(np.nanmax(np.abs(z))), fit)
            if np.nanmax(np.abs(z)) <= self.cfg["tolerance_z"]:
                stop = f"every target within {self.cfg['tolerance_z']:g} measurement std(s) at round {round_}"
                break
            X, Y = np.vstack([X, x_star]), np.vstack([Y, check])  # learn from the miss, search again
        else:
            stop = f"iterations ({self.cfg['iterations']}) done; the best verified point is kept"
        output_folder(self.study.outputs, "calibration")
        write_table(self.out, "surrogate_rounds", pd.DataFrame(rounds),
                    f"Surrogate rounds ({self.cfg['design']} design); stopped: {stop}")
        x_star, check, _, fit = best
        calibrated = self._actual(x_star)
        values = {**self.study.start_values(), **calibrated}
        verification = {}
        for e, v, s in zip(self.items, check, std):
            z = (v - e.measured) / s
            verification[e.name] = {"measured": e.measured, "measured_std": e.measured_std, "simulated": float(v),
                                    "simulated_std": None, "replicates": self.config.verify_replicates,
                                    "relative_error": abs(v - e.measured) / abs(e.measured) if e.measured else math.nan,
                                    "z": float(z), "within_uncertainty": bool(abs(z) <= 2.0)}
        summary = {"study": self.study.name, "method": "surrogate", "design": self.cfg["design"],
                   "targets": [e.name for e in self.items], "factors": list(self.config.factors),
                   "rounds": len(rounds), "stopped": stop, "hidden_size": fit["hidden_size"],
                   "r_train": dict(zip([e.name for e in self.items], fit["r_train"])),
                   "r_test": dict(zip([e.name for e in self.items], fit["r_test"])),
                   "scale": dict(zip([e.name for e in self.items], map(float, std))),
                   "parameters": values, "calibrated": calibrated, "verification": verification,
                   "runs": {"all": vars(self.evaluator.count)}, "notes": self.notes}
        write_json(self.out, "summary", summary)
        return summary
