"""The [calibration] table and its method sub-tables, checked."""
from __future__ import annotations

from typing import Any

from ..errors import did_you_mean
from .checker import Checker, parse_subtable
from .definitions import (
    CALIBRATION_METHODS,
    CCD_FACES,
    OPTUNA_SAMPLERS,
    RSM_DESIGNS,
    SCREENING_DESIGNS,
    Bound,
    CalibrationConfig,
    ScalarMeasurement,
)


def parse_calibration(ck: Checker, data: Any, parameters: dict, tests: dict) -> CalibrationConfig | None:
    table = ck.table(data, "calibration")
    if table is None:
        return None
    base = CalibrationConfig()
    ck.keys(table, "calibration", ("method", "targets", "factors", "replicates", "verify_replicates", "workers",
                                   "screening", "ascent", "rsm", "least_squares", "optuna", "surrogate",
                                   "max_failed_fraction"),
            required=("targets",))
    method = ck.choice(table.get("method", "doe"), "calibration.method", CALIBRATION_METHODS) or "doe"
    targets = []
    raw_targets = table.get("targets", [])
    if not isinstance(raw_targets, list) or not raw_targets:
        ck.add("calibration.targets", "must be a non-empty list of \"test.observable\" names")
        raw_targets = []
    for i, item in enumerate(raw_targets):
        at = f"calibration.targets[{i}]"
        text = ck.string(item, at)
        if text is None:
            continue
        test, dot, observable = text.partition(".")
        if not dot:
            ck.add(at, f"'{text}' names no observable: a target is \"test.observable\"",
                   ", ".join(f"{t}.{m}" for t in tests for m in tests[t].measurements) or "test.observable")
            continue
        if test not in tests:
            ck.add(at, f"no test named '{test}'" + did_you_mean(test, tests), ", ".join(tests))
            continue
        scalars = [m for m, v in tests[test].measurements.items()
                   if isinstance(v, ScalarMeasurement) or method == "optuna"]  # optuna also fits whole curves
        if observable in tests[test].measurements and observable not in scalars:
            ck.add(at, f"'{text}' is a measured curve; method '{method}' fits scalars only",
                   "method = \"optuna\" fits whole curves; or target a scalar of the test")
            continue
        if observable not in scalars:
            ck.add(at, f"test '{test}' has no scalar measurement '{observable}'" + did_you_mean(observable, scalars),
                   ", ".join(f"{test}.{m}" for m in scalars) or "add a measurement to the test first")
            continue
        targets.append((test, observable))
    calibrated = [n for n, p in parameters.items() if p.calibrated]
    factors = table.get("factors", calibrated)
    if not isinstance(factors, list):
        ck.add("calibration.factors", "must be a list of parameter names", ", ".join(calibrated))
        factors = []
    for i, name in enumerate(factors):
        if name not in calibrated:
            ck.add(f"calibration.factors[{i}]", f"'{name}' is not a parameter with a calibration range"
                   + did_you_mean(str(name), calibrated), ", ".join(calibrated))
    if len(factors) < 1:
        ck.add("calibration.factors", "at least one parameter needs a {low, high} range to calibrate")
    alpha = Bound(0.0, 0.5, lower_open=True)
    screening = parse_subtable(ck, table, "screening", base.screening, {
        "design": ("choice", SCREENING_DESIGNS), "runs": ("int", Bound(0.0, 1000.0)),
        "centre": ("int", Bound(0.0, 50.0)), "alpha": ("number", alpha), "generators": ("string", None)})
    ascent = parse_subtable(ck, table, "ascent", base.ascent, {
        "step": ("number", Bound(0.0, 5.0, lower_open=True)), "max_steps": ("int", Bound(1.0, 50.0))})
    rsm = parse_subtable(ck, table, "rsm", base.rsm, {
        "design": ("choice", RSM_DESIGNS), "face": ("choice", CCD_FACES), "centre": ("int", Bound(1.0, 50.0)),
        "alpha": ("number", alpha), "model": ("choice", ("linear", "interaction", "quadratic"))})
    least = parse_subtable(ck, table, "least_squares", base.least_squares, {
        "step": ("number", Bound(0.01, 1.0)), "trust": ("number", Bound(0.02, 2.0)),
        "max_iterations": ("int", Bound(1.0, 100.0)), "tolerance_z": ("number", Bound(0.0, 10.0, lower_open=True)),
        "max_runs": ("int", Bound(1.0, 1e6))})
    optuna_cfg = parse_subtable(ck, table, "optuna", base.optuna, {
        "sampler": ("choice", OPTUNA_SAMPLERS), "seed": ("int", Bound(0.0, 2.0**31)),
        "trials": ("int", Bound(1.0, 1e6)), "storage": ("string", None),
        "curve_objective": ("choice", ("rmse", "thesis")), "w1": ("number", Bound(0.0)), "w2": ("number", Bound(0.0)),
        "tolerance_z": ("number", Bound(0.0, 10.0, lower_open=True)), "max_runs": ("int", Bound(1.0, 1e7)),
        "patience": ("int", Bound(0.0, 1e6)), "seed_trials": ("int", Bound(0.0, 1e5))})
    surrogate_cfg = parse_subtable(ck, table, "surrogate", base.surrogate, {
        "design": ("choice", ("latin_hypercube", "sobol", "central_composite", "store")),
        "samples": ("int", Bound(4.0, 1e5)), "centre": ("int", Bound(0.0, 50.0)), "seed": ("int", Bound(0.0, 2.0**31)),
        "iterations": ("int", Bound(1.0, 100.0)), "tolerance_z": ("number", Bound(0.0, 10.0, lower_open=True))})
    ints = {}
    for key, low in (("replicates", 1.0), ("verify_replicates", 1.0), ("workers", 0.0)):
        ints[key] = ck.number(table.get(key, getattr(base, key)), f"calibration.{key}", Bound(low, 1000.0),
                              integer=True)
    failed = ck.number(table.get("max_failed_fraction", base.max_failed_fraction), "calibration.max_failed_fraction",
                       Bound(0.0, 1.0))
    return CalibrationConfig(method, tuple(targets), tuple(factors), ints["replicates"] or 1,
                             ints["verify_replicates"] or 1, ints["workers"] or 0, screening, ascent, rsm,
                             failed if failed is not None else base.max_failed_fraction, least, optuna_cfg,
                             surrogate_cfg)
