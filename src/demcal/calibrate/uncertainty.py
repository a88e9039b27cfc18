"""Parameter uncertainty at the calibrated point, from local sensitivities and the uncertainties.

With J the sensitivities of the targets' z-scores to the calibrated parameters (coded units, real runs
with common seeds: evaluation/sensitivity.py) and z = residual / sqrt(std_meas^2 + std_sim^2), the
linearised covariance of the parameters is C = (J^T J)^-1 (pseudo-inverse), in coded units; each std is
converted to actual units (linear range: x (high - low) / 2; log range: x value ln10 (log10 high -
log10 low) / 2). Correlations are C_ij / sqrt(C_ii C_jj). A parameter is flagged as not identified by the
data when its std exceeds half its calibration range (coded std > 1) or when it lies along a
direction of J whose singular value is below 1e-3 of the largest (the tests cannot tell it from others).
Written to STUDY/calibration/uncertainty.json and .md.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.fileio import atomic_write, output_folder
from ..core.tables import write_json
from ..errors import Problem, StudyInvalid
from ..evaluation.elements import elements
from ..evaluation.evaluator import Evaluator, calibrated_point
from ..evaluation.seeds import comparison_seeds
from ..evaluation.sensitivity import Sensitivity, calibrated_unknown, measure
from ..study import Study

STEP = 0.2
SINGULAR_FLOOR = 1e-3


def analyse(sens: Sensitivity, values: dict[str, float]) -> dict:
    J = sens.weighted_jacobian()
    ok = np.all(np.isfinite(J), axis=1)
    J = J[ok]
    names = [u.name for u in sens.unknowns]
    C = np.linalg.pinv(J.T @ J)
    coded_std = np.sqrt(np.clip(np.diag(C), 0.0, None))
    _, s, vt = np.linalg.svd(J, full_matrices=False)
    weak = [vt[k] for k in range(len(s)) if s[k] < SINGULAR_FLOOR * s[0]] + \
        [np.eye(len(names))[j] for j in range(len(names)) if len(s) < len(names) and j >= len(s)]
    out = {}
    for j, u in enumerate(sens.unknowns):
        f = u.factor
        lo, hi = (math.log10(f.low), math.log10(f.high)) if f.log else (f.low, f.high)
        per_coded = (values[u.name] * math.log(10) if f.log else 1.0) * (hi - lo) / 2
        loading = max((abs(v[j]) for v in weak), default=0.0)
        identified = bool(coded_std[j] <= 1.0 and loading < 0.5)
        std = coded_std[j] if loading < 0.5 else math.inf  # along a direction the data do not see: unbounded
        out[u.name] = {"value": values[u.name], "std": float(std * per_coded),
                       "coded_std": float(std), "identified": identified,
                       "why": "" if identified else ("its std exceeds half its range" if coded_std[j] > 1.0 else
                                                     "the tests cannot tell it from the other parameters")}
    denom = np.sqrt(np.outer(np.diag(C), np.diag(C)))
    corr = np.where(denom > 0, C / np.where(denom > 0, denom, 1.0), 0.0)
    return {"parameters": out, "correlation": {a: {b: float(corr[i, k]) for k, b in enumerate(names)}
                                               for i, a in enumerate(names)},
            "singular_values": [float(v) for v in s]}


def parameter_uncertainty(study: Study, replicates: int = 3, workers: int | None = None, quiet: bool = False) -> dict:
    if study.calibration is None:
        raise StudyInvalid([Problem(str(study.file), "calibration", "no [calibration] table: nothing to assess")])
    point, source = calibrated_point(study)
    items = elements(study, list(study.calibration.targets))
    unknowns = [calibrated_unknown(study, n, point[n], STEP) for n in study.calibration.factors]
    evaluator = Evaluator(workers, quiet)
    sens = measure(evaluator, study, point, unknowns, items, comparison_seeds(max(2, replicates)), "uncertainty")
    result = {"study": study.name, "parameters_from": source, **analyse(sens, point), "runs": vars(evaluator.count)}
    out = output_folder(study.outputs, "calibration")
    write_json(out, "uncertainty", result)
    lines = [f"# Parameter uncertainty: {study.name}", "", f"At {source}.", "",
             "| parameter | value | std | identified |", "|---|---|---|---|"]
    lines += [f"| {n} | {p['value']:.5g} | {p['std']:.3g} | {'yes' if p['identified'] else 'no: ' + p['why']} |"
              for n, p in result["parameters"].items()]
    atomic_write(out / "uncertainty.md", "\n".join(lines) + "\n")
    return result
