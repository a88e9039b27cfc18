"""`method = "least_squares"`: a local, bounded Levenberg-Marquardt-style fit of the calibrated
parameters to every target at once, with sensitivities measured by real solver runs.

The start measures the sensitivities (finite differences with common random numbers, the diagnosis's
machinery). Each iteration solves the linearised bounded least-squares problem inside a trust region
(coded units of the calibration ranges) and runs the proposed point alone. A better point is accepted,
the trust region grows and the sensitivities are *updated* from the step just taken (Broyden's rank-one
update: the model is made exact along the step) instead of measured again, so an iteration costs one
point, not one per parameter. A worse point is rejected, the region halves, and the sensitivities are
measured afresh at the best point (an update that misled is not trusted twice). The two points are
compared under one sigma (the trial's: the seed scatter pooled over the store's runs when the calibration
first started with these inputs and those it has asked for since, so that a resumed or repeated
calibration retraces its path from the store). On tests
whose runs scatter between seeds, the first rejection (or a first "every target within tolerance") doubles the
seeds from then on and measures the best point and its sensitivities again on them: a point accepted on
lucky seeds, or a finite difference that the seeds' luck turned the wrong way, would otherwise block
every step that follows, and a tolerance met on two lucky seeds would stop the fit. It stops when every
target is within `tolerance_z` of its measurement (z = residual / sqrt(std_meas^2 + std_sim^2)); when a
trial is rejected and the linear model at the best point promises a chi2 gain (one step away, bounds
only) no larger than the seeds' noise alone would make it promise, nor than 1 (`promise_too_small`: on a
model that cannot fit every target, the trials after that are steps the seeds cannot judge, and each
rejection would measure the sensitivities again); when the run budget is spent; when the trust region
has shrunk to nothing (stalled); or after max_iterations. The summary says which, and how far from
converged it stopped: the chi2 the linear model predicts one unbounded-by-trust step away
(`predicted_chi2_next`). Then a verification with other
seeds, as the DoE chain does.

Good for a few parameters and a start that is roughly right (as after `demcal add-effect`, which starts
from the previous calibration and the diagnosis's refitted values); the DoE chain is the global one.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
from scipy.stats import chi2 as chi2_dist

from ..core.fileio import output_folder
from ..core.tables import write_json, write_table
from ..evaluation.elements import Element, elements
from ..evaluation.evaluator import Evaluator
from ..evaluation.scatter import chi2_noise_sd, seed_noise, store_groups
from ..evaluation.seeds import comparison_seeds
from ..evaluation.sensitivity import calibrated_unknown, linear_fit, measure, measure_resolved
from ..study.methods import LEAST_SQUARES
from .method import CalibrationMethod, CalibrationSummary, value_lines

MIN_TRUST = 0.02
POOL_SNAPSHOT = "least_squares_pool"  # the store's runs at the first start with these inputs (_pool_scope)
# the smallest chi2 gain worth a trial: one unit of chi2, and what the seeds' noise alone would make the
# linear model promise 19 times in 20 (the noise of the residuals projected on the sensitivities' span)
PROMISE_FLOOR = 1.0
PROMISE_QUANTILE = 0.95


def noise_promise(columns: np.ndarray, tau: np.ndarray) -> float:
    """The chi2 gain the linear model would promise at the optimum from seed noise alone (sd tau per
    element, in z units): the noise projected on the span of the sensitivities, p degrees of freedom,
    each weighted by the noise it picks up (trace(P diag tau^2) / p), at PROMISE_QUANTILE."""
    ok = np.isfinite(tau) & np.all(np.isfinite(columns), axis=1)
    J, t2 = columns[ok], tau[ok] ** 2
    p = np.linalg.matrix_rank(J) if J.size else 0
    if p == 0:
        return 0.0
    projection = J @ np.linalg.pinv(J)
    return float(np.trace(projection * t2[None, :]) / p * chi2_dist.ppf(PROMISE_QUANTILE, p))


def promise_too_small(chi2: float, promised_chi2: float, noise: float) -> bool:
    """The linear model's promised gain is no more than noise (`noise_promise`) or one unit would give."""
    return chi2 - promised_chi2 < max(PROMISE_FLOOR, noise)


@dataclass(frozen=True, repr=False)
class LeastSquaresSummary(CalibrationSummary):
    method: str
    effects: list[str]
    iterations: int
    stopped: str  # the stopping rule that ended it
    chi2: float  # at the best point, sum of z^2 over the targets
    predicted_chi2_next: float  # one step of the linear model away (bounds only): how far from converged
    jacobian_measurements: int
    broyden_updates: int


@dataclass
class LeastSquaresCalibration(CalibrationMethod):
    settings = LEAST_SQUARES
    summary_type = LeastSquaresSummary
    state_files = (f"{POOL_SNAPSHOT}.json",)
    widen_on_scatter = True  # double the seeds at the first rejection when the runs scatter (module text)

    def __post_init__(self):
        super().__post_init__()
        self.items: list[Element] = elements(self.study, list(self.config.targets))
        self.evaluator = Evaluator(self.workers, self.quiet)

    def _unknowns(self, values: dict[str, float]):
        return [calibrated_unknown(self.study, n, values[n], self.cfg["step"]) for n in self.config.factors]

    @staticmethod
    def describe(summary: LeastSquaresSummary) -> list[str]:
        return [f"calibration of {summary.study} (least squares): targets {', '.join(summary.targets)}",
                f"  {summary.iterations} iteration(s); stopped: {summary.stopped}",
                f"  chi2 {summary.chi2:.4g}; the linear model's next step would reach "
                f"{summary.predicted_chi2_next:.4g} (sensitivities measured "
                f"{summary.jacobian_measurements}x, Broyden-updated {summary.broyden_updates}x)"] + value_lines(summary)

    def run(self, until: str = "verify") -> dict:
        seeds = list(range(1, self.config.replicates + 1))
        values = self.study.start_values()
        self.evaluator.pool_scope = self._pool_scope(values)
        trust = self.cfg["trust"]
        history, stop = [], None
        unknowns = self._unknowns(values)
        names = [u.name for u in unknowns]
        sens = measure_resolved(self.evaluator, self.study, values, unknowns, self.items, seeds, "least squares")
        best = (values, sens.residual, sens.columns(names), float(np.nansum(sens.residual**2)), sens)
        self._record(history, 1, values, sens, best[3], True, trust, "measured")
        measurements, updates, updated, widened = 1, 0, False, False
        for iteration in range(2, self.cfg["max_iterations"] + 1):
            stop = self._stop_reason(best[1], trust)
            if stop and stop.startswith("every target") and not widened:
                # within tolerance on seeds whose luck may be all it is: the same check on twice the seeds
                best, seeds, note = self._maybe_widen(best, seeds, names)
                if note:
                    widened, measurements = True, measurements + 1
                    self._record(history, iteration, best[0], best[4], best[3], True, trust,
                                 f"within tolerance: {note}")
                    continue
            if stop:
                break
            values, r, columns = best[0], best[1], best[2]
            unknowns = self._unknowns(values)
            fit = linear_fit(r, columns, unknowns, trust=trust)
            if np.max(np.abs(fit.step)) < 1e-3:
                stop = "converged: the linearised step is below 0.001 coded units"
                break
            proposal = {**values, **{u.name: u.actual(u.x0 + d) for u, d in zip(unknowns, fit.step)}}
            trial = measure(self.evaluator, self.study, proposal, [], self.items, seeds, "least squares")
            chi2 = float(np.nansum(trial.residual**2))
            best = self._on_scatter_of(best, trial)
            accepted = chi2 < best[3]
            # a rejection where nothing beyond noise is left to gain ends the fit, before measuring again (on
            # scattering runs only once the seeds were doubled: a promise judged on two seeds' noise is not)
            settled = not accepted and (widened or not self._seed_noisy(best[4])) and self._nothing_promised(best)
            if accepted:
                best = (proposal, trial.residual, self._broyden(columns, r, trial.residual, proposal, unknowns),
                        chi2, trial)
                trust = min(1.0, trust * 1.5)
                updates += 1
                how = "Broyden update"
            elif settled:
                stop = settled
                self._record(history, iteration, proposal, trial, chi2, accepted, trust, "rejected")
                break
            elif updated:  # an updated model misled: measure the sensitivities afresh at the best point
                trust /= 2.0
                fresh = measure_resolved(self.evaluator, self.study, values, unknowns, self.items, seeds,
                                         "least squares")
                best = (values, fresh.residual, fresh.columns(names), best[3], fresh)
                measurements += 1
                how = "rejected: sensitivities measured again at the best point"
            else:  # the sensitivities were measured there: only the trust region shrinks
                trust /= 2.0
                how = "rejected"
            if not accepted and not widened:  # a lucky best point, or a slope of the wrong sign, blocks every step
                best, seeds, note = self._maybe_widen(best, seeds, names)
                if note:
                    widened, measurements, how = True, measurements + 1, f"{how}; {note}"
            updated = accepted
            self._record(history, iteration, proposal, trial, chi2, accepted, trust, how)
        else:
            stop = f"max_iterations ({self.cfg['max_iterations']}) reached"
        return self._finish(best, history, stop, measurements, updates, seeds, until)

    @staticmethod
    def _on_scatter_of(best: tuple, trial) -> tuple:
        """The best point's residual, sensitivities (in z units) and chi2 under the trial's sigma. The pooled
        seed scatter changes as the store grows, and a chi2 whose sigma was pooled when the store held a
        few scattered points is not comparable with one pooled now: both points are judged on one scale."""
        values, _, columns, _, sens = best
        now = replace(sens, sim_std=trial.sim_std, sigma=trial.sigma)
        factor = sens.sigma / trial.sigma
        return values, now.residual, columns * factor[:, None], float(np.nansum(now.residual**2)), now

    def _broyden(self, columns: np.ndarray, r: np.ndarray, r_new: np.ndarray, proposal: dict, unknowns) -> np.ndarray:
        """Broyden's rank-one update: the linear model made exact along the step just taken (the step as the
        coded coordinates of the point run, the values rendered, not the proposed ones)."""
        step = np.array([n.x0 - u.x0 for n, u in zip(self._unknowns(proposal), unknowns)])
        change = np.where(np.isfinite(r_new) & np.isfinite(r), r_new - r, 0.0)
        return columns + np.outer(change - columns @ step, step) / max(float(step @ step), 1e-12)

    def _maybe_widen(self, best: tuple, seeds: list[int], names: list[str]) -> tuple[tuple, list[int], str]:
        """When the best point's chi2 carries seed noise: twice the seeds from here on, the best point and its
        sensitivities measured again on them (the first ones come from the store), and a note saying so;
        otherwise all as it was and no note."""
        if not self.widen_on_scatter or not self._seed_noisy(best[4]):
            return best, seeds, ""
        seeds = list(range(1, 2 * len(seeds) + 1))
        fresh = measure_resolved(self.evaluator, self.study, best[0], self._unknowns(best[0]), self.items, seeds,
                                 "least squares: the best point on more seeds")
        chi2 = float(np.nansum(fresh.residual**2))
        return ((best[0], fresh.residual, fresh.columns(names), chi2, fresh), seeds,
                f"from here on seeds 1-{len(seeds)}, the best point measured again: chi2 {best[3]:.4g} -> {chi2:.4g}")

    @staticmethod
    def _seed_noisy(sens) -> bool:
        """The best point's chi2 carries more than 1 of seed noise (the scatter of its means over the seeds):
        enough to make a worse point look better than it."""
        return chi2_noise_sd(sens.residual, seed_noise(sens)) > 1.0

    def _nothing_promised(self, best: tuple) -> str | None:
        """The stop after a rejected trial when the linear model, at the best point, promises no more than
        noise would (`promise_too_small`): the remaining steps would be trials the seeds cannot judge."""
        values, residual, columns, chi2, sens = best
        promised = linear_fit(residual, columns, self._unknowns(values)).chi2
        noise = noise_promise(columns, seed_noise(sens))
        if not promise_too_small(chi2, promised, noise):
            return None
        return (f"converged: a trial was rejected and the linear model promises chi2 {chi2:.4g} -> {promised:.4g}, "
                f"no more than max({PROMISE_FLOOR:g}, {noise:.3g} that the seed noise alone would promise)")

    def _stop_reason(self, residual: np.ndarray, trust: float) -> str | None:
        if float(np.nanmax(np.abs(residual))) <= self.cfg["tolerance_z"]:
            return f"every target within {self.cfg['tolerance_z']:g} combined standard deviation(s)"
        if self.evaluator.count.runs >= self.cfg["max_runs"]:
            return f"run budget spent ({self.evaluator.count.runs} of max_runs {self.cfg['max_runs']})"
        if trust < MIN_TRUST:
            return "stalled: no better point within a trust region of 0.02 coded units"
        return None

    def _pool_scope(self, start: dict[str, float]) -> set[str]:
        """The runs this calibration pools its seed scatter over: those of its tests the store held when it
        first started with these inputs (their keys kept in calibration/least_squares_pool.json), and every
        run it asks for after. Run again or resumed after a kill, it then pools at each step as it did the
        first time and retraces its path from the store, whatever ran since (a diagnosis, another study
        version's calibration); pooled over the store as it is now, a different sigma at the start would
        send it elsewhere. Other inputs (measurements, ranges, settings, model) take a new snapshot."""
        tests = sorted({e.test for e in self.items})
        inputs = hashlib.sha256(json.dumps(
            {"config": repr(self.config), "settings": self.cfg,
             "measured": [[e.name, e.measured, e.measured_std] for e in self.items],
             "ranges": {n: repr(self.study.parameters[n]) for n in self.config.factors},
             "start": [self.study.spec(t, start, 1).digest() for t in tests]},
            sort_keys=True, default=str).encode()).hexdigest()
        path = self.out / f"{POOL_SNAPSHOT}.json"
        try:
            saved = json.loads(path.read_text())
        except (OSError, ValueError):
            saved = None
        if isinstance(saved, dict) and saved.get("inputs") == inputs and isinstance(saved.get("runs"), list):
            return {str(k) for k in saved["runs"]}
        keys = sorted({r.key for groups in store_groups(self.study).values() for runs in groups for r in runs})
        output_folder(self.study.outputs, "calibration")
        write_json(self.out, POOL_SNAPSHOT, {"inputs": inputs, "runs": keys})
        return set(keys)

    def _finish(self, best: tuple, history: list, stop: str, measurements: int, updates: int, seeds: list[int],
                until: str) -> dict:
        """The history table, the summary (with how far from converged it stopped) and the verification."""
        chosen_values = best[0]
        unknowns = self._unknowns(chosen_values)
        ahead = linear_fit(best[1], best[2], unknowns)  # how far from converged: one step, bounds only
        output_folder(self.study.outputs, "calibration")
        write_table(self.out, "least_squares_history", pd.DataFrame(history),
                    f"Least-squares iterations (seeds {seeds}); stopped: {stop}")
        calibrated = {n: chosen_values[n] for n in self.config.factors}
        summary = {"study": self.study.name, "method": "least_squares", "effects": list(self.study.model.effects),
                   "targets": [e.name for e in self.items], "factors": list(self.config.factors),
                   "iterations": len(history), "stopped": stop, "chi2": best[3],
                   "predicted_chi2_next": ahead.chi2, "jacobian_measurements": measurements,
                   "broyden_updates": updates, "parameters": chosen_values, "calibrated": calibrated,
                   "runs": {"iterate": vars(self.evaluator.count).copy()}}
        if until == "verify":
            summary["verification"] = self.verify(chosen_values)
            total = vars(self.evaluator.count)
            summary["runs"]["verify"] = {k: total[k] - summary["runs"]["iterate"][k] for k in total}
        summary["notes"] = self.notes
        write_json(self.out, "summary", summary)
        return summary

    def _record(self, history: list, iteration: int, values: dict, sens, chi2: float, accepted: bool, trust: float,
                how: str) -> None:
        history.append({"iteration": iteration, **{n: values[n] for n in self.config.factors},
                        **{e.name: float(m) for e, m in zip(self.items, sens.mean)},
                        "chi2": chi2, "max_abs_z": float(np.nanmax(np.abs(sens.residual))),
                        "accepted": accepted, "sensitivities": how, "trust": trust,
                        "runs_so_far": self.evaluator.count.runs})

    def verify(self, values: dict[str, float]) -> dict:
        seeds = comparison_seeds(self.config.verify_replicates)
        sens = measure(self.evaluator, self.study, values, [], self.items, seeds, "verify")
        out = {}
        for e, mean, sim_std, z in zip(self.items, sens.mean, sens.sim_std, sens.residual):
            out[e.name] = {"measured": e.measured, "measured_std": e.measured_std, "simulated": float(mean),
                           "simulated_std": float(sim_std), "replicates": len(seeds),
                           "relative_error": abs(mean - e.measured) / abs(e.measured) if e.measured else math.nan,
                           "z": float(z), "within_uncertainty": bool(abs(z) <= 2.0)}
        write_table(self.out, "verification", pd.DataFrame([{"target": n, **v} for n, v in out.items()]),
                    f"Verification at the calibrated point (seeds {seeds})")
        return out
