"""`method = "least_squares"`: a local, bounded Levenberg-Marquardt-style fit of the calibrated
parameters to every target at once, with sensitivities measured by real solver runs.

Each iteration measures the sensitivities at the current point (finite differences with common random
numbers, the diagnosis's machinery), solves the linearised bounded least-squares problem inside a trust
region (coded units of the calibration ranges), and runs the proposed point. A better point is accepted
and the trust region grows; a worse one is rejected and the region halves. It stops when every target
is within `tolerance_z` of its measurement (z = residual / sqrt(std_meas^2 + std_sim^2)), when the
run budget is spent, when the trust region has shrunk to nothing (stalled), or after max_iterations;
the summary says which. Then a verification with other seeds, as the DoE chain does.

Good for a few parameters and a start that is roughly right (as after `demcal add-effect`, which starts
from the previous calibration and the diagnosis's predicted values); the DoE chain is the global one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..diagnosis.elements import Element, Evaluator, comparison_seeds, elements
from ..diagnosis.sensitivity import calibrated_unknown, linear_fit, measure
from .method import CalibrationMethod
from .tables import write_json, write_table

MIN_TRUST = 0.02


@dataclass
class LeastSquaresCalibration(CalibrationMethod):
    config_key = "least_squares"

    def __post_init__(self):
        super().__post_init__()
        self.items: list[Element] = elements(self.study, list(self.config.targets))
        self.evaluator = Evaluator(self.workers, self.quiet)

    def _unknowns(self, values: dict[str, float]):
        return [calibrated_unknown(self.study, n, values[n], self.cfg["step"]) for n in self.config.factors]

    def run(self, until: str = "verify") -> dict:
        seeds = list(range(1, self.config.replicates + 1))
        values = self.study.start_values()
        trust = self.cfg["trust"]
        history, stop = [], None
        best = None  # (values, sensitivity)
        proposal = values
        for iteration in range(1, self.cfg["max_iterations"] + 1):
            unknowns = self._unknowns(proposal)
            if best is None:  # the start: sensitivities and value at once
                sens = measure(self.evaluator, self.study, proposal, unknowns, self.items, seeds, "least squares")
                chi2, accepted = float(np.nansum(sens.residual**2)), True
            else:  # the proposed point alone first; its sensitivities only if it is accepted
                sens = measure(self.evaluator, self.study, proposal, [], self.items, seeds, "least squares")
                chi2 = float(np.nansum(sens.residual**2))
                accepted = chi2 < best[2]
                if accepted:
                    sens = measure(self.evaluator, self.study, proposal, unknowns, self.items, seeds, "least squares")
            history.append({"iteration": iteration, **{n: proposal[n] for n in self.config.factors},
                            **{e.name: float(m) for e, m in zip(self.items, sens.mean)},
                            "chi2": chi2, "max_abs_z": float(np.nanmax(np.abs(sens.residual))),
                            "accepted": accepted, "trust": trust, "runs_so_far": self.evaluator.count.runs})
            if accepted:
                best = (proposal, sens, chi2)
                trust = min(1.0, trust * 1.5) if iteration > 1 else trust
            else:
                trust /= 2.0
            if float(np.nanmax(np.abs(best[1].residual))) <= self.cfg["tolerance_z"]:
                stop = f"every target within {self.cfg['tolerance_z']:g} combined standard deviation(s)"
                break
            if self.evaluator.count.runs >= self.cfg["max_runs"]:
                stop = f"run budget spent ({self.evaluator.count.runs} of max_runs {self.cfg['max_runs']})"
                break
            if trust < MIN_TRUST:
                stop = "stalled: no better point within a trust region of 0.02 coded units"
                break
            values, s = best[0], best[1]
            unknowns = self._unknowns(values)
            fit = linear_fit(s.residual, s.columns([u.name for u in unknowns]), unknowns, trust=trust)
            if np.max(np.abs(fit.step)) < 1e-3:
                stop = "converged: the linearised step is below 0.001 coded units"
                break
            proposal = {**values, **{u.name: u.actual(u.x0 + d) for u, d in zip(unknowns, fit.step)}}
        else:
            stop = f"max_iterations ({self.cfg['max_iterations']}) reached"
        chosen_values = best[0]
        self.out.mkdir(parents=True, exist_ok=True)
        write_table(self.out, "least_squares_history", pd.DataFrame(history),
                    f"Least-squares iterations (seeds {seeds}); stopped: {stop}")
        calibrated = {n: chosen_values[n] for n in self.config.factors}
        summary = {"study": self.study.name, "method": "least_squares", "effects": list(self.study.model.effects),
                   "targets": [e.name for e in self.items], "factors": list(self.config.factors),
                   "iterations": len(history), "stopped": stop, "chi2": best[2],
                   "parameters": chosen_values, "calibrated": calibrated,
                   "runs": {"iterate": vars(self.evaluator.count).copy()}}
        if until == "verify":
            summary["verification"] = self.verify(chosen_values)
            total = vars(self.evaluator.count)
            summary["runs"]["verify"] = {k: total[k] - summary["runs"]["iterate"][k] for k in total}
        summary["notes"] = self.notes
        write_json(self.out, "summary", summary)
        return summary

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
