"""The [calibration] table and its method sub-tables, checked."""
from __future__ import annotations

from typing import Any

from ..errors import did_you_mean
from .checker import Checker, parse_subtable
from .definitions import Bound, CalibrationConfig, ScalarMeasurement
from .methods import DEFAULT_METHOD, METHODS


def parse_calibration(ck: Checker, data: Any, parameters: dict, tests: dict) -> CalibrationConfig | None:
    table = ck.table(data, "calibration")
    if table is None:
        return None
    base = CalibrationConfig()
    sub_tables = [key for m in METHODS.values() for key in m.tables]
    ck.keys(table, "calibration", ("method", "targets", "factors", "replicates", "verify_replicates", "workers",
                                   *sub_tables, "max_failed_fraction"),
            required=("targets",))
    method = ck.choice(table.get("method", DEFAULT_METHOD), "calibration.method", tuple(METHODS)) or DEFAULT_METHOD
    targets = _targets(ck, table.get("targets", []), method, tests)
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
    tables = {key: parse_subtable(ck, table, key, settings)
              for m in METHODS.values() for key, settings in m.tables.items()}
    ints = {}
    for key, low in (("replicates", 1.0), ("verify_replicates", 1.0), ("workers", 0.0)):
        ints[key] = ck.number(table.get(key, getattr(base, key)), f"calibration.{key}", Bound(low, 1000.0),
                              integer=True)
    failed = ck.number(table.get("max_failed_fraction", base.max_failed_fraction), "calibration.max_failed_fraction",
                       Bound(0.0, 1.0))
    return CalibrationConfig(method, tuple(targets), tuple(factors), ints["replicates"] or 1,
                             ints["verify_replicates"] or 1, ints["workers"] or 0,
                             failed if failed is not None else base.max_failed_fraction, tables)


def _targets(ck: Checker, raw_targets: Any, method: str, tests: dict) -> list[tuple[str, str]]:
    """The targets as (test, observable); each one that names no scalar measurement the method can fit is
    a problem of its own."""
    targets = []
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
                   if isinstance(v, ScalarMeasurement) or METHODS[method].fits_curves]
        if observable in tests[test].measurements and observable not in scalars:
            ck.add(at, f"'{text}' is a measured curve; method '{method}' fits scalars only",
                   " or ".join(f"method = \"{m}\" fits whole curves" for m in METHODS if METHODS[m].fits_curves)
                   + "; or target a scalar of the test")
            continue
        if observable not in scalars:
            ck.add(at, f"test '{test}' has no scalar measurement '{observable}'" + did_you_mean(observable, scalars),
                   ", ".join(f"{test}.{m}" for m in scalars) or "add a measurement to the test first")
            continue
        targets.append((test, observable))
    return targets
