"""`demcal compare`: the calibrated model on every test of the study, against every measurement.

For each element: measured ± std, simulated mean ± seed scatter (pooled over the store's points of the
same test: evaluation/scatter.py), residual, relative error and z = residual / sqrt(std_meas^2 +
std_sim^2). For curves, the RMSE on the measured abscissae and the region where the model departs most.
Across tests of one geometry that differ in their conditions (confining pressures, heap sizes, speeds),
the trend of the residual with the condition, in the observable's unit with its uncertainty (the standard
errors of the means at both ends: a trend is a difference of means). "Where it fails" lists every
|z| > 2, worst first. Written to STUDY/diagnosis/compare.json and compare.md.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd

from ..core.tables import markdown
from ..evaluation.elements import Element, elements
from ..evaluation.evaluator import Evaluator, calibrated_point, failures_of, values_by_element
from ..evaluation.objectives import curve_rmse
from ..evaluation.scatter import Scatter, pooled
from ..evaluation.seeds import REFIT_SEED_BASE, comparison_seeds
from ..study import CurveMeasurement, Study
from .output import write_result

FAIL_Z = 2.0
TREND_Z = 2.0  # a residual's change across conditions beyond this many of its standard errors is a trend


def element_row(e: Element, values: np.ndarray, pooled_std: float | None = None, pooled_dof: int = 0) -> dict:
    """One element at one point; `pooled_std`: the seed scatter pooled over the store (evaluation/scatter.py),
    else the scatter of this point's own seeds."""
    ok = values[np.isfinite(values)]
    n = len(ok)
    mean = float(np.mean(ok)) if n else math.nan
    own_std = float(np.std(ok, ddof=1)) if n > 1 else 0.0
    sim_std = own_std if pooled_std is None else float(pooled_std)
    combined = math.sqrt(e.measured_std**2 + sim_std**2)
    residual = mean - e.measured
    z = residual / combined if combined > 0 else (0.0 if residual == 0 else math.copysign(math.inf, residual))
    return {"element": e.name, "test": e.test, "observable": e.observable, "region": e.region, "unit": e.unit,
            "measured": e.measured, "measured_std": e.measured_std, "simulated": mean, "simulated_std": sim_std,
            "simulated_std_here": own_std,
            "simulated_std_dof": int(pooled_dof if pooled_std is not None else max(n - 1, 0)),
            "replicates": n, "residual": residual,
            "relative_error": abs(residual) / abs(e.measured) if e.measured else math.nan, "z": z,
            "std_assumed": e.std_assumed}


def mean_se(measured_std: float, n: int, sim_std: float, seeds: int) -> float:
    """The standard error of one element's residual (simulated mean - measured mean): the laboratory's
    std over its n replicates and the seed scatter over the model's seeds. A trend across conditions is
    a difference of such means, so this, not one specimen's scatter (the sigma of z), is its uncertainty:
    with five replicates a specimen's scatter overstates it by more than two."""
    return math.sqrt(measured_std**2 / max(n, 1) + sim_std**2 / max(seeds, 1))


def weighted_error(rows: list[dict]) -> dict:
    """Totals of the z-scores: chi2 = sum z^2, the weighted error sqrt(chi2 / n), the worst |z|."""
    z = np.array([r["z"] for r in rows if math.isfinite(r["simulated"])], dtype=float)
    chi2 = float(np.sum(z**2))
    return {"elements": len(z), "chi2": chi2, "weighted_error": math.sqrt(chi2 / len(z)) if len(z) else math.nan,
            "max_abs_z": float(np.max(np.abs(z))) if len(z) else math.nan}


def _curve_summaries(study: Study, runs, rows: list[dict]) -> list[dict]:
    out = []
    for test in study.tests.values():
        for observable, m in test.measurements.items():
            if not isinstance(m, CurveMeasurement):
                continue
            rmses = []
            for r in runs.get(test.name, []):
                curve = r.responses.get(observable) if r.ok else None
                if curve is None:
                    continue
                rmse = curve_rmse(*curve.arrays(), m.x_values, m.y_values)
                if math.isfinite(rmse):  # inf: the simulated curve does not reach the measured abscissae
                    rmses.append(rmse)
            mine = [r for r in rows if r["test"] == test.name and r["observable"] == observable]
            worst = max(mine, key=lambda r: abs(r["z"]) if math.isfinite(r["z"]) else -1, default=None)
            out.append({"test": test.name, "observable": observable, "rmse": float(np.mean(rmses)) if rmses else None,
                        "rmse_relative_to_peak": (float(np.mean(rmses)) / max(abs(v) for v in m.y_values)
                                                  if rmses else None),
                        "worst_region": worst["region"] if worst else None, "worst_region_z": worst["z"] if worst else None,
                        "std_assumed": m.std is None})
    return out


def varying_conditions(study: Study) -> dict[str, dict[str, dict]]:
    """Per geometry with two or more tests: test -> the conditions that differ between those tests."""
    groups: dict[str, list] = {}
    for t in study.tests.values():
        groups.setdefault(t.geometry, []).append(t)
    out = {}
    for geometry, tests in groups.items():
        if len(tests) < 2:
            continue
        keys = [k for k in tests[0].conditions if len({repr(t.conditions.get(k)) for t in tests}) > 1]
        out[geometry] = {t.name: {k: t.conditions.get(k) for k in keys} for t in tests}
    return out


def trend_groups(study: Study, items: list[Element]) -> list[dict]:
    """Scalar observables measured in two or more tests of one geometry that differ in a numeric condition:
    {geometry, condition, conditions, observable, order: element indices sorted by the condition, values}.
    Conditions that order the tests the same way are one trend (`conditions` names them all)."""
    out = []
    for geometry, tests in varying_conditions(study).items():
        conditions = sorted({k for c in tests.values() for k, v in c.items() if isinstance(v, (int, float))})
        observables = sorted({e.observable for e in items if e.test in tests and not e.region})
        for condition in conditions:
            for observable in observables:
                pts = sorted((tests[e.test][condition], i) for i, e in enumerate(items)
                             if e.test in tests and e.observable == observable and not e.region
                             and isinstance(tests[e.test].get(condition), (int, float)))
                if len(pts) < 2 or len({x for x, _ in pts}) < 2:
                    continue
                order = [i for _, i in pts]
                same = [g for g in out if g["observable"] == observable and g["order"] == order]
                if same:  # conditions that change together (a heap's count and cylinder): one trend
                    same[0]["conditions"].append(condition)
                    continue
                out.append({"geometry": geometry, "condition": condition, "conditions": [condition],
                            "observable": observable, "order": order, "values": [x for x, _ in pts]})
    return out


def _trends(study: Study, rows: list[dict], items: list[Element]) -> list[dict]:
    """The residual (simulated - measured, in the observable's unit) against each numeric condition that
    varies across tests of one geometry, first to last, with its uncertainty: the standard errors of the
    means at both ends (`mean_se`). z is shown too, but a trend is judged in the unit: a larger measured
    scatter at one end shrinks its z without changing what the model gets wrong."""
    out = []
    for g in trend_groups(study, items):
        first, last = rows[g["order"][0]], rows[g["order"][-1]]
        if not (math.isfinite(first["residual"]) and math.isfinite(last["residual"])):
            continue
        change = last["residual"] - first["residual"]
        ends = [(row, items[i].replicates) for row, i in ((first, g["order"][0]), (last, g["order"][-1]))]
        sd = math.hypot(*(mean_se(row["measured_std"], n, row["simulated_std"], row["replicates"]) for row, n in ends))
        unit = first["unit"]
        pts = [rows[i] for i in g["order"]]
        out.append({"geometry": g["geometry"], "condition": g["condition"], "observable": g["observable"],
                    "points": [{"test": r["test"], g["condition"]: x, "residual": r["residual"], "z": r["z"]}
                               for r, x in zip(pts, g["values"])],
                    "residual_change": change, "residual_change_sd": sd, "unit": unit,
                    "z_change": last["z"] - first["z"], "trend": bool(abs(change) > TREND_Z * sd),
                    "conditions": g["conditions"],
                    "text": f"{g['observable']} residual goes {first['residual']:+.3g} -> {last['residual']:+.3g} "
                            f"{unit} (change {change:+.3g} ± {sd:.2g} {unit}; z {first['z']:+.2f} -> "
                            f"{last['z']:+.2f}) as {g['condition']} goes {g['values'][0]:g} -> {g['values'][-1]:g}"})
    return out


def where_it_fails(rows: list[dict], study: Study) -> list[dict]:
    varying = {t: c for tests in varying_conditions(study).values() for t, c in tests.items()}
    bad = [r for r in rows if math.isfinite(r["simulated"]) and abs(r["z"]) > FAIL_Z]
    bad.sort(key=lambda r: -abs(r["z"]))
    return [{"element": r["element"], "z": r["z"], "relative_error": r["relative_error"],
             "conditions": varying.get(r["test"], {})} for r in bad]


def run_keys(runs: dict) -> list[str]:
    """The content hashes of the runs behind a comparison: another key means another run (a changed
    template, study file, calibrated point or solver version), so the comparison no longer holds."""
    return sorted(r.key for got in runs.values() for r in got)


def stale_reason(comparison: dict, study: Study, runs: dict) -> str | None:
    """Why a written comparison no longer describes this version, or None. `runs`: the runs of the
    comparison's point and seeds as the study makes them now."""
    point, _ = calibrated_point(study)
    if {k: float(v) for k, v in comparison.get("parameters", {}).items()} != point:
        return "its parameter values changed since it was written (a new calibration or an edited study file)"
    if "run_keys" not in comparison:
        return "it was written without its run keys (an older demcal), so it cannot be checked"
    if comparison["run_keys"] != run_keys(runs):
        return "its runs changed since it was written (a template, the study file or the solver version)"
    return None


def compare(study: Study, replicates: int = 3, workers: int | None = None, quiet: bool = False,
            evaluator: Evaluator | None = None, write: bool = True) -> dict:
    return _compare(study, replicates, evaluator or Evaluator(workers, quiet), write)[0]


def _runs_at(evaluator: Evaluator, study: Study, point: dict[str, float], seeds: list[int], label: str) -> dict:
    (runs,) = evaluator.run([(study, point, list(study.tests))], seeds, label=label)
    return runs


def comparison_scatter(study: Study, items: list[Element], values: dict[str, np.ndarray]) -> Scatter:
    """The seed scatter a comparison judges by: pooled over the model's runs on seeds below a diagnosis's
    refits (as the diagnosis's own), so a comparison made again after a diagnosis gives the same z."""
    return pooled(study, items, values, below_seed=REFIT_SEED_BASE)


def _compare(study: Study, replicates: int, evaluator: Evaluator, write: bool,
             label: str = "compare") -> tuple[dict, dict]:
    """The comparison and the runs behind it (test -> runs in seed order)."""
    point, source = calibrated_point(study)
    items = elements(study)
    seeds = comparison_seeds(max(2, replicates))
    runs = _runs_at(evaluator, study, point, seeds, label)
    values = values_by_element(runs, items)
    spread = comparison_scatter(study, items, values)
    rows = [element_row(e, values[e.name], spread.std[i], int(spread.dof[i])) for i, e in enumerate(items)]
    result = {"study": study.name, "effects": list(study.model.effects), "parameters": point,
              "parameters_from": source,
              "calibrated": [n for n, s in study.parameters.items() if s.calibrated],
              "seeds": seeds, "elements": rows, "totals": weighted_error(rows),
              "curves": _curve_summaries(study, runs, rows), "trends": _trends(study, rows, items),
              "where_it_fails": where_it_fails(rows, study), "failures": failures_of(runs),
              "runs": vars(evaluator.count), "run_keys": run_keys(runs)}
    assumed = sorted({r["element"].split("[")[0] for r in rows if r["std_assumed"]})
    result["notes"] = ([f"{', '.join(assumed)}: no std given for the curve, 5 % of its peak assumed"]
                       if assumed else [])
    points, dof = spread.points, spread.dof
    result["notes"].append(f"simulated_std: the seed scatter pooled over the store's points of each test at a "
                           f"similar level, on the calibration's and the comparisons' seeds "
                           f"({int(points.min(initial=0))}-{int(points.max(initial=0))} points, "
                           f"{int(dof.min(initial=0))}-{int(dof.max(initial=0))} degrees of freedom); "
                           "this point's own seeds alone: simulated_std_here")
    if write:
        write_result(study, "compare", result, compare_markdown(result))
    return result, runs


def comparison_runs(evaluator: Evaluator, study: Study, comparison: dict, label: str = "compare") -> dict:
    """The runs of a comparison's point and seeds as the study makes them now (from the store when the
    comparison's own runs still hold), per test in seed order."""
    point = {k: float(v) for k, v in comparison["parameters"].items()}
    return _runs_at(evaluator, study, point, comparison["seeds"], label)


def current_comparison(study: Study, evaluator: Evaluator, replicates: int = 3,
                       label: str = "compare") -> tuple[dict, dict, str | None]:
    """This version's comparison: its diagnosis/compare.json while the runs behind it are still the
    study's, else made (again) now through the store. Returns the comparison, its runs and why the
    one on disk was made again (None when it held or there was none)."""
    path = study.outputs / "diagnosis" / "compare.json"
    why = None
    if path.is_file():
        comparison = json.loads(path.read_text())
        runs = comparison_runs(evaluator, study, comparison, label)
        why = stale_reason(comparison, study, runs)
        if why is None:
            return comparison, runs, None
        replicates = len(comparison["seeds"])
    comparison, runs = _compare(study, replicates, evaluator, write=True, label=label)
    return comparison, runs, why


def compare_markdown(result: dict) -> str:
    frame = pd.DataFrame(result["elements"])[["element", "unit", "measured", "measured_std", "simulated",
                                               "simulated_std", "replicates", "relative_error", "z"]]
    t = result["totals"]
    lines = [f"# Comparison: {result['study']} (effects: {', '.join(result['effects']) or 'none'})", "",
             f"Parameters from {result['parameters_from']}; seeds {result['seeds']}.", "", markdown(frame, 4),
             f"Weighted error sqrt(sum z^2 / n) = {t['weighted_error']:.3g} over {t['elements']} elements "
             f"(chi2 {t['chi2']:.3g}, worst |z| {t['max_abs_z']:.3g}).", "", "## Where it fails (|z| > 2)", ""]
    lines += [f"- {f['element']}: z = {f['z']:+.2f}, relative error {f['relative_error']:.1%}"
              + (f" ({', '.join(f'{k}={v}' for k, v in f['conditions'].items())})" if f["conditions"] else "")
              for f in result["where_it_fails"]] or ["- nowhere: every |z| <= 2"]
    if result["trends"]:
        lines += ["", "## Trends across conditions", ""] + [f"- {t['text']}" + (" (a trend)" if t["trend"] else "")
                                                         for t in result["trends"]]
    return "\n".join(lines) + "\n"
