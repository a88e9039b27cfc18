"""The command line: parses, calls the library, prints. Errors on stderr, machine output on stdout.

Exit codes: 0 success, 1 a run failed (its reason is printed), 2 invalid input (nothing ran).
"""
from __future__ import annotations

import argparse
import io
import json
import math
import os
import sys
from pathlib import Path

from . import __version__
from .core.fileio import UnsafeOutput, atomic_write, output_folder
from .errors import DemcalError, Problem, StudyInvalid, printable
from .numbers import NotANumber, parse_number

EXIT_OK, EXIT_RUN_FAILED, EXIT_INVALID = 0, 1, 2


def _overrides(pairs: list[str], option: str = "--set") -> dict[str, float]:
    out, problems = {}, []
    for pair in pairs or []:
        name, sep, text = pair.partition("=")
        if not sep or not name.strip():
            problems.append(Problem(option, pair, "expected name=value", "name=number"))
            continue
        try:
            out[name.strip()] = parse_number(text, name.strip())
        except NotANumber as exc:
            problems.append(Problem(option, name.strip(), str(exc), "a finite number"))
    if problems:
        raise StudyInvalid(problems)
    return out


def _regular_file(text: str, option: str) -> Path:
    """A data file named on the command line: it must exist and be a regular file (reading a pipe or a
    device would block, a folder cannot be read)."""
    path = Path(text)
    if not path.exists():
        raise DemcalError(f"{option} {printable(path)}: not found")
    if not path.is_file():
        raise DemcalError(f"{option} {printable(path)}: not a regular file (a folder, a pipe or a device)")
    return path


def _positive_seconds(value: float | None) -> float | None:
    """--timeout: a finite number of seconds above zero (or absent: the test's own)."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise DemcalError(f"--timeout {value!r}: must be a finite number of seconds above 0 "
                          "(leave it out for the test's timeout_s)")
    return value


def _units(geometry) -> dict[str, str]:
    return {o.name: o.unit for o in geometry.observables}


def _say_overrides(args) -> None:
    """A study's own templates go into the solver's input: say so before anything is read, run or trusted."""
    from .solvers import SOLVERS
    from .templating import overrides
    folder = _study_folder(args)
    for solver in SOLVERS:
        names = overrides(solver, folder)
        if not names:
            continue
        listed = ", ".join(printable(f"templates/{solver}/{n}") for n in names)
        print(f"note: this study replaces or adds {solver} templates: {listed}; {SOLVERS[solver].override_risk}: "
              "read them before running a study from someone else", file=sys.stderr)


def cmd_validate(args) -> int:
    from .study import load
    _say_overrides(args)
    study = load(args.study)
    print(f"{study.file}: valid")
    print(f"  model: {study.model.contact_law} + [{', '.join(study.model.effects) or 'no effects'}]")
    calibrated = [n for n, s in study.parameters.items() if s.calibrated]
    print(f"  parameters: {len(study.parameters)} ({len(calibrated)} with a calibration range: "
          f"{', '.join(calibrated) or 'none'})")
    for test in study.tests.values():
        print(f"  test {test.name}: {test.geometry} on {test.solver}, "
              f"{len(test.measurements)} measurement(s), {test.replicates} replicate(s)")
    return EXIT_OK


def cmd_render(args) -> int:
    from .runs.runner import render_files
    from .study import load
    _say_overrides(args)
    study = load(args.study)
    spec = study.spec(study.test(args.test).name, _overrides(args.set), args.seed)
    files = render_files(spec, study.folder)
    out = output_folder(Path(args.out)) if args.out else output_folder(study.folder, "rendered", args.test)
    for name, text in {**files, "spec.json": json.dumps(spec.to_json(), indent=2)}.items():
        atomic_write(out / name, text)
    for name in files:
        print(out / name)
    return EXIT_OK


def cmd_run(args) -> int:
    from .core.curve import Curve
    from .core.result import responses_to_json
    from .geometries import GEOMETRIES
    from .runs.executors import Job, run_job
    from .study import load
    _say_overrides(args)
    study = load(args.study)
    test = study.test(args.test)
    spec = study.spec(test.name, _overrides(args.set), args.seed)
    timeout = _positive_seconds(args.timeout) or test.timeout_s
    if sys.stderr.isatty() and not args.json:
        from rich.console import Console
        with Console(stderr=True).status(f"running {test.geometry} on {test.solver}…"):
            result = run_job(Job(spec, study.store, study.folder, timeout))
    else:
        result = run_job(Job(spec, study.store, study.folder, timeout))
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if args.json:
        print(json.dumps({
            "test": test.name, "key": result.key, "cached": result.cached, "ok": result.ok,
            "responses": responses_to_json(result.responses),
            "failure": result.failure.to_json() if result.failure else None,
            "reason": result.failure.reason.name.lower() if result.failure else None,
            "wall_time_s": result.wall_time_s, "run_dir": str(result.run_dir), "warnings": result.warnings,
        }))
        return EXIT_OK if result.ok else EXIT_RUN_FAILED
    units = _units(GEOMETRIES[test.geometry])
    status = "cached" if result.cached else f"{result.wall_time_s:.1f} s"
    print(f"test {test.name} ({test.geometry}, {test.solver}) run {result.key} [{status}]")
    if not result.ok:
        print(f"FAILED {result.failure}", file=sys.stderr)
        if result.failure.log_tail:
            print(result.failure.log_tail, file=sys.stderr)
        return EXIT_RUN_FAILED
    for name, value in result.responses.items():
        if isinstance(value, Curve):
            print(f"  {name:28s} curve of {len(value.x)} points ({value.x_name} -> {value.y_name})")
        else:
            measured = test.measurements.get(name)
            extra = f"   measured {measured.value:g} ± {measured.std:g}" if measured and hasattr(measured, "value") else ""
            print(f"  {name:28s} {value:12.6g} {units.get(name, '')}{extra}")
    return EXIT_OK


def cmd_calibrate(args) -> int:
    from .calibrate.least_squares import LeastSquaresCalibration
    from .calibrate.optuna_search import OptunaCalibration
    from .calibrate.surrogate import SurrogateCalibration
    from .calibrate.workflow import Calibration
    from .study import load
    methods = {"doe": (Calibration, print_doe_summary),  # [calibration] method -> engine, summary printer
               "least_squares": (LeastSquaresCalibration, print_least_squares_summary),
               "optuna": (OptunaCalibration, print_optuna_summary),
               "surrogate": (SurrogateCalibration, print_surrogate_summary)}
    study = load(args.study)
    if study.calibration is None:
        raise StudyInvalid([Problem(str(study.file), "calibration", "the study has no [calibration] table",
                                    "targets = [\"test.observable\"], see README")])
    from .calibrate.anova import ModelError
    method, printer = methods[study.calibration.method]
    try:
        summary = method(study, workers=args.workers, quiet=args.quiet).run(until=args.stage)
    except ModelError as exc:  # the runs are kept in the store: a larger design reuses them
        print(f"error: {study.file}: calibration: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    if args.json:
        print(json.dumps(summary, default=float))
        return EXIT_OK
    printer(summary)
    print(f"  tables: {study.outputs / 'calibration'}")
    return EXIT_OK


def print_doe_summary(summary: dict) -> None:
    print(f"calibration of {summary['study']}: targets {', '.join(summary['targets'])}")
    screen = summary["screen"]
    print(f"  screen ({screen['design']}): significant {', '.join(screen['significant'])}")
    if "ascent" in summary:
        a = summary["ascent"]
        print(f"  ascent: best at step {a['best_step']} of {a['steps_run']} run, relative error "
              f"{a['best_relative_error']:.3%}; bracket " +
              ", ".join(f"{n} {lo:.4g}..{hi:.4g}" for n, (lo, hi) in a["bracket"].items()))
    if "rsm" in summary:
        r = summary["rsm"]
        print(f"  rsm: target {'met' if r['met'] else 'NOT met'} on {r['solutions']} distinct solution(s); "
              f"chosen {r['rule']}")
        for name, value in summary["calibrated"].items():
            lo, hi = r["solution_ranges"].get(name, (value, value))
            print(f"    {name:32s} {value:12.5g}   (solutions span {lo:.4g}..{hi:.4g})")
        for name, value in r["predicted"].items():
            print(f"    predicted {name}: {value:.5g}")
    _print_verification_and_runs(summary)


def print_least_squares_summary(summary: dict) -> None:
    print(f"calibration of {summary['study']} (least squares): targets {', '.join(summary['targets'])}")
    print(f"  {summary['iterations']} iteration(s); stopped: {summary['stopped']}")
    if "predicted_chi2_next" in summary:
        print(f"  chi2 {summary['chi2']:.4g}; the linear model's next step would reach {summary['predicted_chi2_next']:.4g} "
              f"(sensitivities measured {summary['jacobian_measurements']}x, Broyden-updated "
              f"{summary['broyden_updates']}x)")
    for name, value in summary["calibrated"].items():
        print(f"    {name:32s} {value:12.5g}")
    _print_verification_and_runs(summary)


def print_optuna_summary(summary: dict) -> None:
    print(f"calibration of {summary['study']} (optuna, {summary['sampler']}): targets {', '.join(summary['targets'])}")
    print(f"  {summary['trials']} trial(s), {summary['failed_trials']} failed; stopped: {summary['stopped']}; best trial "
          f"{summary['best_trial']} (objective {summary['objective']:.4g}); storage {summary['storage']}")
    for name, value in summary["calibrated"].items():
        print(f"    {name:32s} {value:12.5g}")
    _print_verification_and_runs(summary)


def print_surrogate_summary(summary: dict) -> None:
    print(f"calibration of {summary['study']} (surrogate, {summary['design']} design): targets "
          f"{', '.join(summary['targets'])}")
    print(f"  {summary['rounds']} round(s); stopped: {summary['stopped']}; network hidden size {summary['hidden_size']}; "
          "R train/test " + ", ".join(f"{n} {summary['r_train'][n]:.3f}/{summary['r_test'][n]:.3f}"
                                     for n in summary["r_train"]))
    for name, value in summary["calibrated"].items():
        print(f"    {name:32s} {value:12.5g}")
    _print_verification_and_runs(summary)


def _print_verification_and_runs(summary: dict) -> None:
    for name, v in summary.get("verification", {}).items():
        if v.get("curve_objective"):
            print(f"  verify {name}: curve {v['curve_objective']} {v['simulated']:.4g}, scaled by the curve's std "
                  f"{v['z']:.3g}, {'within' if v['within_uncertainty'] else 'OUTSIDE'} 2 std")
            continue
        sim_std = f" ± {v['simulated_std']:.3g}" if v["simulated_std"] is not None else ""
        z = f", z {v['z']:+.2f}" if v.get("z") is not None else ""
        print(f"  verify {name}: simulated {v['simulated']:.5g}{sim_std} ({v['replicates']} seeds) vs measured "
              f"{v['measured']:.5g} ± {v['measured_std']:.3g}: relative error {v['relative_error']:.2%}{z}, "
              f"{'within' if v['within_uncertainty'] else 'OUTSIDE'} the uncertainty")
    for stage, r in summary["runs"].items():
        points = f"{r['points']} points, " if "points" in r else ""
        print(f"  runs {stage:7s}: {points}{r['runs']} solver runs ({r['started']} started now, "
              f"{r['runs'] - r['started']} cached, {r['failed']} failed)")
    for note in summary["notes"]:
        print(f"  note: {note}")


def _fmt(v: float) -> str:
    return f"{v:.4g}" if v == v else "nan"


def cmd_report(args) -> int:
    from .report import write_report
    from .study import load
    study = load(args.study)
    result = write_report(study, runs=not args.no_runs, workers=args.workers, quiet=args.quiet)
    if args.json:
        print(json.dumps(result))
        return EXIT_OK
    folder = Path(result["report"]).parent
    print(f"report {study.name}: {len(result['figures'])} figures, {len(result['tables'])} tables "
          f"(CSV + Markdown), {len(result['vtk'])} VTK files; {result['solver_runs']} solver runs started")
    print(f"  open {result['report']}  (self-contained: opens offline)")
    print(f"  figures and tables in {folder}/")
    return EXIT_OK


def cmd_compare(args) -> int:
    from .diagnosis.compare import compare
    from .study import load
    from .versions import current_version
    study = load(args.study)
    result = compare(study, args.replicates, args.workers, args.quiet)
    if args.json:
        print(json.dumps(result, default=float))
        return EXIT_OK
    t = result["totals"]
    print(f"compare {study.name} (version {current_version(study.folder)}, effects: "
          f"{', '.join(result['effects']) or 'none'}); parameters from {result['parameters_from']}")
    print(f"  {'element':44s} {'measured':>18s} {'simulated':>18s} {'rel.err':>8s} {'z':>7s}")
    for r in result["elements"]:
        flag = "  <-- fails" if abs(r["z"]) > 2 else ""
        print(f"  {r['element']:44s} {_fmt(r['measured']):>9s} ± {_fmt(r['measured_std']):<6s} "
              f"{_fmt(r['simulated']):>9s} ± {_fmt(r['simulated_std']):<6s} {r['relative_error']:8.1%} "
              f"{r['z']:+7.2f} {r['unit']}{flag}")
    for c in result["curves"]:
        if c["rmse"] is not None:
            print(f"  curve {c['test']}.{c['observable']}: RMSE {c['rmse']:.4g} ({c['rmse_relative_to_peak']:.1%} of "
                  f"the peak); departs most in '{c['worst_region']}' (z {c['worst_region_z']:+.2f})")
    for trend in result["trends"]:
        print(f"  trend: {trend['text']}" + (" <-- a trend" if trend["trend"] else ""))
    print(f"  weighted error {t['weighted_error']:.3g} (chi2 {t['chi2']:.4g} over {t['elements']} elements, "
          f"worst |z| {t['max_abs_z']:.3g})")
    fails = result["where_it_fails"]
    print("  where it fails: " + (", ".join(f"{f['element']} (z {f['z']:+.1f})" for f in fails) if fails else
                                  "nowhere (every |z| <= 2)"))
    for f in result["failures"]:
        print(f"  failed run: {f}")
    for note in result["notes"]:
        print(f"  note: {note}")
    _print_diagnosis_footer(result, study)
    return EXIT_OK


def cmd_diagnose(args) -> int:
    from .diagnosis.diagnose import diagnose
    from .study import load
    study = load(args.study)
    candidates = [c.strip() for c in args.candidates.split(",")] if args.candidates else None
    d = diagnose(study, args.replicates, args.workers, args.quiet, candidates=candidates)
    if args.json:
        print(json.dumps(d, default=float))
        return EXIT_OK
    b = d["baseline"]
    print(f"diagnose {study.name} (effects: {', '.join(d['effects']) or 'none'}): weighted error now "
          f"{d['weighted_error_now']:.3g}; failing: {', '.join(d['failing']) or 'none'}")
    print(f"  current parameters refitted (real runs): chi2 {d['chi2_now']:.4g} -> {b['chi2_best']:.4g} "
          f"({'converged' if b['converged'] else 'NOT converged'}; {b['runs']['sensitivities']} + {b['runs']['refit']} runs)")
    print(f"  {'rank':4s} {'effect':22s} {'error after':>11s} {'explains':>8s} {'beyond noise':>12s} {'trends':>7s} "
          f"{'runs':>5s}  fixes")
    for k, c in enumerate(d["candidates"], 1):
        runs = c["runs"]["probes"] + c["runs"]["refit"]
        print(f"  {k:<4d} {c['effect']:22s} {c['error_after']:11.3g} {c['fraction_explained']:8.0%} "
              f"{'yes' if c['beyond_noise'] else 'no':>12s} {'match' if c['matches_trends'] else 'WRONG':>7s} "
              f"{runs:5d}  {', '.join(c['fixes']) or '-'}")
        print("       refitted: " + ", ".join(f"{n} = {v:.3g}" for n, v in {**c["parameters"], **c["recalibrated"]}.items()))
        for t in c["trends"]:
            print(f"       trend {t['observable']} over {t['condition']}: seen {t['seen']:+.3g} ± {t['seen_sd']:.2g} "
                  f"{t['unit']}, produced {t['produced']:+.3g} ± {t['produced_sd']:.2g}")
    for p in d["indistinguishable"]:
        print(f"  {p['effects'][0]} and {p['effects'][1]} cannot be told apart with these tests (chi2 gap "
              f"{p['chi2_gap']:.3g}); would separate them: {'; '.join(p['separating_tests']) or 'no test in the library'}")
    for name, why in d["refused"].items():
        print(f"  not a candidate: {name} ({why})")
    print(f"  {d['verdict']}")
    _print_diagnosis_footer(d, study)
    return EXIT_OK


def _print_diagnosis_footer(result: dict, study) -> None:
    r = result["runs"]
    print(f"  runs: {r['runs']} ({r['started']} started now); tables: {study.outputs / 'diagnosis'}")


def cmd_uncertainty(args) -> int:
    from .calibrate.uncertainty import parameter_uncertainty
    from .study import load
    study = load(args.study)
    result = parameter_uncertainty(study, args.replicates, args.workers, args.quiet)
    if args.json:
        print(json.dumps(result, default=float))
        return EXIT_OK
    print(f"parameter uncertainty of {study.name} (at {result['parameters_from']})")
    names = list(result["parameters"])
    for name, p in result["parameters"].items():
        print(f"  {name:32s} {p['value']:12.5g} ± {p['std']:.3g}" + ("" if p["identified"] else
                                                                   f"   NOT identified: {p['why']}"))
    if len(names) > 1:
        print("  correlation: " + "; ".join(f"{a}/{b} {result['correlation'][a][b]:+.2f}"
                                            for i, a in enumerate(names) for b in names[i + 1:]))
    print(f"  runs: {result['runs']['runs']} ({result['runs']['started']} started now)")
    return EXIT_OK


def _study_folder(args) -> Path:
    path = Path(args.study)
    return path.parent if path.suffix == ".toml" else path


def cmd_add_effect(args) -> int:
    from .versions import add_effect
    change = add_effect(_study_folder(args), args.effect, args.range)
    print(f"effect {change['effect']} switched on: version {change['version']} (the previous version is kept in "
          f"{change['archived']})")
    for name, entry in change["parameters"].items():
        print(f"  {name}: " + ", ".join(f"{k} = {v}" for k, v in entry.items()))
    for name, start in change["starts"].items():
        print(f"  {name}: starts from {start['start']:.5g} ({start['from']})")
    print("  next: demcal calibrate, then demcal compare / demcal ladder")
    return EXIT_OK


def cmd_ladder(args) -> int:
    from .versions import ladder
    result = ladder(_study_folder(args), args.replicates, args.workers, args.quiet)
    if args.json:
        print(json.dumps(result, default=float))
        return EXIT_OK
    print(f"error ladder of {result['study']}")
    print(f"  {'v':>2s}  {'effects':32s} {'params':>6s} {'weighted error':>14s} {'worst |z|':>9s} {'AIC':>9s} "
          f"{'BIC':>9s} {'runs':>5s}")
    for v in result["versions"]:
        runs = v["calibration_runs"] + v["compare_runs"] + v["diagnosis_runs"]
        print(f"  {v['version']:>2d}  {', '.join(v['effects']) or '(none)':32s} {v['calibrated_parameters']:>6d} "
              f"{v['weighted_error']:14.3g} {v['max_abs_z']:9.3g} {v['aic']:9.4g} {v['bic']:9.4g} {runs:>5d}"
              + ("" if v["calibrated"] else "  (not calibrated)"))
    names = sorted({n for v in result["versions"] for n in v["z"]})
    for name in names:
        print(f"      z {name:40s} " + "  ".join(f"v{v['version']} {v['z'].get(name, float('nan')):+6.2f}"
                                                for v in result["versions"]))
    return EXIT_OK


def cmd_runs(args) -> int:
    from .runs.listing import matches, rows
    from .study import load
    study = load(args.study)
    test = study.test(args.test).name if args.test else None
    where = _overrides(args.where, "--where")
    every = rows(study)
    found = [r for r in every if matches(r, test, where, args.failed)]
    if args.json:
        print(json.dumps([r.to_json() for r in found]))
        return EXIT_OK
    shown = [n for n, s in study.parameters.items() if s.calibrated] or list(study.parameters)[:3]
    header = ["key", "test", "state", "seed", "wall s"] + shown
    table = [header] + [[r.key, r.test, r.state, str(r.result.spec.seed) if r.result else "-",
                         f"{r.result.wall_time_s:.1f}" if r.result else "-"]
                        + [f"{r.result.spec.params.get(n, float('nan')):.6g}" if r.result else "-" for n in shown]
                        for r in found]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    for row in table:
        print("  ".join(printable(cell).ljust(w) for cell, w in zip(row, widths)).rstrip())
    print(f"{len(found)} run(s) in {study.store.root}" + (f" of {len(every)}" if
                                                           (test or where or args.failed) else ""))
    return EXIT_OK


def cmd_show(args) -> int:
    from .runs.listing import KEY, files_of
    from .runs.store import CorruptRun
    from .study import load
    study = load(args.study)
    if not KEY.match(args.key):
        raise DemcalError(f"KEY {printable(args.key)}: a run key is 24 hexadecimal digits (see `demcal runs`)")
    try:
        result = study.store.load(args.key)
    except CorruptRun as exc:
        raise DemcalError(f"run {args.key} is damaged: {exc}; it is set aside and made again when next asked for") \
            from None
    if result is None:
        raise DemcalError(f"no finished run {args.key} in {study.store.root} (see `demcal runs`)")
    record = {**result.to_json(), "run_dir": str(result.run_dir), "files": dict(files_of(result.run_dir))}
    if args.json:
        print(json.dumps(record))
        return EXIT_OK
    spec = result.spec
    print(f"run {result.key}: {spec.geometry} on {result.solver_version}, seed {spec.seed}, "
          f"{'ok' if result.ok else 'FAILED ' + str(result.failure)}, {result.wall_time_s:.1f} s")
    print(f"  model: {spec.contact_law} + [{', '.join(spec.effects) or 'no effects'}]")
    for title, values in (("parameters", spec.params), ("conditions", spec.conds)):
        print(f"  {title}: " + ", ".join(f"{k} = {v:g}" if isinstance(v, (int, float)) else f"{k} = {v}"
                                         for k, v in values.items()))
    for name, value in result.scalars().items():
        print(f"  {name:28s} {value:12.6g}")
    print(f"  files in {result.run_dir}: " + ", ".join(f"{n} ({size} B)" for n, size in record["files"].items()))
    return EXIT_OK


def cmd_batch(args) -> int:
    """Every row of a parameter table x tests x replicate seeds; a tidy results table."""
    import csv

    from .errors import did_you_mean
    from .runs.batch import run_many
    from .study import load
    study = load(args.study)
    tests = [study.test(name).name for name in (args.test or list(study.tests))]
    defs = study.model.parameter_defs
    table = _regular_file(args.table, "--table")
    try:
        with open(table, newline="") as handle:
            rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
    except (OSError, UnicodeDecodeError) as exc:
        raise DemcalError(f"{table}: cannot read the table ({exc})") from None
    problems = []
    columns = list(rows[0].keys()) if rows else []
    for column in columns:
        if column not in defs:
            problems.append(Problem(str(table), column, "not a parameter of this model" + did_you_mean(column, defs),
                                    ", ".join(defs)))
    points = []
    for number, row in enumerate(rows, start=2):
        point = {}
        for column in columns:
            try:
                point[column] = parse_number(row[column] or "", column)
            except NotANumber as exc:
                problems.append(Problem(str(table), f"line {number}, {column}", str(exc), "a finite number"))
        points.append(point)
    if not rows:
        problems.append(Problem(str(table), "(file)", "no rows", "a CSV with a header of parameter names"))
    if problems:
        raise StudyInvalid(problems)
    specs, where = [], []
    for index, point in enumerate(points, start=1):
        for test in tests:
            for seed in range(1, args.replicates + 1):
                specs.append(study.spec(test, point, seed))  # validates bounds: nothing runs on bad input
                where.append((index, test, seed))
    results = run_many(specs, study.store, study.folder, [study.tests[t].timeout_s for _, t, _ in where],
                       args.workers, label="batch", quiet=args.quiet)
    out = Path(args.out) if args.out else output_folder(study.folder, "batch") / f"{table.stem}-results.csv"
    records = []
    for (index, test, seed), spec, result in zip(where, specs, results):
        record = {"row": index, "test": test, "seed": seed, "key": result.key, "ok": result.ok,
                  "reason": result.failure.reason.name.lower() if result.failure else "",
                  "cached": result.cached, "wall_time_s": round(result.wall_time_s, 3),
                  "corrections": "; ".join(f"{c['handler']}: {c['change']}" for c in result.corrections)}
        record.update({f"param.{k}": v for k, v in spec.params.items()})
        record.update({k: v for k, v in result.scalars().items() if isinstance(v, (int, float)) and math.isfinite(v)})
        records.append(record)
    fields = list(dict.fromkeys(k for r in records for k in r))
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=fields)
    writer.writeheader()
    writer.writerows(records)
    atomic_write(out, text.getvalue())
    written = [out]
    try:  # Parquet too, when pyarrow is installed
        import pandas as pd
        import pyarrow  # noqa: F401
        parquet = io.BytesIO()
        pd.DataFrame(records).to_parquet(parquet, index=False)
        atomic_write(out.with_suffix(".parquet"), parquet.getvalue())
        written.append(out.with_suffix(".parquet"))
    except ImportError:
        pass
    failed = sum(1 for r in records if not r["ok"])
    cached = sum(1 for r in records if r["cached"])
    print(f"{len(records)} runs ({cached} cached, {failed} failed) -> {', '.join(str(w) for w in written)}")
    return EXIT_OK if not failed else EXIT_RUN_FAILED


def _factor_specs(text: str):
    """"name:low:high[:log],..." -> Factors."""
    from .evaluation.factors import DesignError, Factor
    factors = []
    for item in text.split(","):
        parts = item.strip().split(":")
        if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] != "log"):
            raise DemcalError(f"--factors: '{item}' should be name:low:high or name:low:high:log")
        try:
            factors.append(Factor(parts[0], parse_number(parts[1], "low"), parse_number(parts[2], "high"),
                                  len(parts) == 4))
        except (NotANumber, DesignError) as exc:
            raise DemcalError(f"--factors: {exc}") from None
    return factors


def cmd_doe_design(args) -> int:
    from .calibrate import designs
    factors = _factor_specs(args.factors)
    try:
        design = designs.build(args.kind, factors, runs=args.runs, centre=args.centre, generators=args.generators or "",
                               face=args.face, alpha=args.alpha, seed=args.seed or 1)
    except designs.DesignError as exc:
        raise DemcalError(str(exc)) from None
    if args.seed is not None and args.kind not in ("latin_hypercube", "sobol"):
        design = design.randomised(args.seed)
    table = design.table()
    text = table.to_csv(index=False)
    if args.out:
        atomic_write(Path(args.out), text)
        print(f"wrote {args.out}: {len(table)} runs; {'; '.join(design.notes)}"
              + ("; log-scaled: " + ", ".join(f.name for f in factors if f.log) if any(f.log for f in factors) else ""))
    else:
        sys.stdout.write(text)
    return EXIT_OK


def cmd_doe_analyze(args) -> int:
    import pandas as pd

    from .calibrate.anova import ModelError, analyze, reduce
    try:
        data = pd.read_csv(_regular_file(args.table, "TABLE"), comment="#")
    except (OSError, ValueError) as exc:
        raise DemcalError(f"{args.table}: cannot read the table ({exc})") from None
    if args.response not in data:
        raise DemcalError(f"{args.table}: no column '{args.response}' (columns: {', '.join(data.columns)})")
    factors = args.factors.split(",") if args.factors else [
        c for c in data.columns if c not in (args.response, "run", "std_order") and data[c].nunique() > 1
        and pd.api.types.is_numeric_dtype(data[c])]
    missing = [f for f in factors if f not in data]
    if missing:
        raise DemcalError(f"{args.table}: no factor column {', '.join(missing)} (columns: {', '.join(data.columns)})")
    actual = data.copy()
    coded = data.copy()
    if not args.coded:
        lows = [parse_number(v, "--low") for v in args.low.split(",")] if args.low else [data[f].min() for f in factors]
        highs = [parse_number(v, "--high") for v in args.high.split(",")] if args.high else [data[f].max() for f in factors]
        if len(lows) != len(factors) or len(highs) != len(factors):
            raise DemcalError("--low and --high need one value per factor")
        for f, lo, hi in zip(factors, lows, highs):
            if not lo < hi:
                raise DemcalError(f"factor {f}: low {lo:g} must be below high {hi:g}")
            coded[f] = (data[f] - (lo + hi) / 2) / ((hi - lo) / 2)
    try:
        if args.reduce is not None:
            result = reduce(coded, args.response, factors, args.model, args.reduce,
                            actual=None if args.coded else actual)
        else:
            result = analyze(coded, args.response, factors, args.model, actual=None if args.coded else actual)
    except ModelError as exc:
        raise DemcalError(str(exc)) from None
    if args.json:
        out = result.to_json()
        if args.coded:
            out["notes"].append("factors given in coded units: actual-unit coefficients need --low/--high")
        print(json.dumps(out))
        return EXIT_OK
    print(result.markdown())
    print("Coefficients (coded):")
    for term, value in result.coefficients_coded.items():
        print(f"  {term:16s} {value:+.6g}")
    if result.coefficients_actual:
        print("Coefficients (actual units):")
        for term, value in result.coefficients_actual.items():
            print(f"  {term:16s} {value:+.6g}")
    print("Ranking (largest sum of squares first): " + ", ".join(result.ranking))
    for step in result.steps:
        print(f"  eliminated {step['removed']} (p = {step['p']:.4f})")
    return EXIT_OK


def cmd_init(args) -> int:
    from .scaffold import write_study
    path = write_study(Path(args.dir), args.geometry, args.solver)
    print(f"wrote {path}; edit it, then: demcal validate {args.dir}")
    return EXIT_OK


def cmd_geometries(args) -> int:
    from .geometries import GEOMETRIES
    for g in GEOMETRIES.values():
        print(f"{g.name}  [{', '.join(g.solvers)}]  {g.description}")
        if g.required_effects:
            print(f"  needs effects: {', '.join(g.required_effects)}")
        print("  conditions:")
        for c in g.conditions:
            print(f"    {c.name:28s} default {c.default!s:>10} {c.unit:5s} {c.description}")
        if g.tiny_conditions:
            print("  tiny (test-suite) size: " + ", ".join(f"{k} = {v}" for k, v in g.tiny_conditions.items()))
        print("  responses:")
        for o in g.observables:
            print(f"    {o.name:28s} {o.unit:5s} {'(curve) ' if o.curve else ''}{o.description}")
    return EXIT_OK


def cmd_effects(args) -> int:
    from .model import CONTACT_LAWS, EFFECTS
    print("contact laws:")
    for law in CONTACT_LAWS.values():
        print(f"  {law.name}  [{', '.join(law.solvers)}]  {law.description}")
        for p in law.parameters:
            print(f"    {p.name:30s} {p.unit:6s} default {p.default:<8g} bounds {p.bounds_text()}")
    print("effects:")
    for e in EFFECTS.values():
        print(f"  {e.name}  [{', '.join(e.solvers)}]  {e.physics}")
        for p in e.parameters:
            print(f"    {p.name:30s} {p.unit:6s} off = {e.off_values[p.name]:g}, default range "
                  f"{p.default_range[0]:g}-{p.default_range[1]:g}")
    return EXIT_OK


RUNNING_COMMANDS = ("batch", "calibrate", "compare", "diagnose", "ladder", "uncertainty", "report")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="demcal", description="demcal: calibrate DEM models against laboratory tests, driving LIGGGHTS and YADE headless")
    parser.add_argument("--version", action="version", version=f"demcal {__version__}")
    parser.add_argument("--allow-large", action="store_true",
                        help="run specimens estimated to need more than half of this machine's memory")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def study_command(name: str, help_: str, func):
        p = sub.add_parser(name, help=help_, description=help_)
        p.add_argument("study", metavar="STUDY", help="study folder (holding study.toml) or the study.toml file")
        p.set_defaults(func=func)
        if name in RUNNING_COMMANDS:
            p.add_argument("--executor", choices=("local", "dask"), default="local",
                           help="where solver runs execute: this machine (default) or a Dask cluster")
            p.add_argument("--scheduler", metavar="ADDRESS",
                           help="Dask scheduler, e.g. tcp://10.0.0.5:8786 (default with --executor dask: a "
                                "LocalCluster on 127.0.0.1, one single-threaded worker per --workers)")
            p.add_argument("--verbose", action="store_true", help="one line per completed run on stderr")
        return p

    p = sub.add_parser("init", help="write a commented, valid study to fill in",
                       description="Write a commented, valid study.toml into DIR for one geometry and solver.")
    p.add_argument("dir", metavar="DIR")
    p.add_argument("--geometry", required=True, help="see `demcal geometries`")
    p.add_argument("--solver", required=True, help="liggghts or yade")
    p.set_defaults(func=cmd_init)

    study_command("validate", "check a study file; report every problem with its field", cmd_validate)
    for name, help_, func in (("render", "write the deck/script of one test for reading or editing", cmd_render),
                              ("run", "run one test (or reuse its cached run) and print the responses", cmd_run)):
        p = study_command(name, help_, func)
        p.add_argument("--test", required=True, help="test name from the study")
        p.add_argument("--set", action="append", metavar="NAME=VALUE", default=[],
                       help="override a parameter (repeatable)")
        p.add_argument("--seed", type=int, default=1, help="replicate seed (default 1)")
        if name == "render":
            p.add_argument("--out", help="output folder (default STUDY/rendered/TEST)")
        else:
            p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
            p.add_argument("--timeout", type=float, help="seconds before the solver is killed (default: the test's)")

    p = study_command("calibrate", "calibrate the study ([calibration] method: doe chain or least_squares)",
                      cmd_calibrate)
    p.add_argument("--stage", choices=("screen", "ascent", "rsm", "verify"), default="verify",
                   help="stop after this stage (default: verify, the whole chain)")
    p.add_argument("--workers", type=int, help="solver runs at once (default: one per core)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    for name, help_, func in (
            ("compare", "the calibrated model on every test: measured vs simulated, z-scores, where it fails",
             cmd_compare),
            ("diagnose", "rank the effects missing from the model by how much of the misfit each would explain",
             cmd_diagnose),
            ("ladder", "every model version with its errors, AIC/BIC and solver runs", cmd_ladder),
            ("uncertainty", "std and correlation of the calibrated parameters; flags those the data cannot identify",
             cmd_uncertainty)):
        p = study_command(name, help_, func)
        p.add_argument("--replicates", type=int, default=3, help="seeds per test (default 3; at least 2)")
        p.add_argument("--workers", type=int, help="solver runs at once (default: one per core)")
        p.add_argument("--json", action="store_true", help="print the result as one JSON object")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        if name == "diagnose":
            p.add_argument("--candidates", help="comma-separated effects to try (default: every effect the "
                                                "study's tests can run)")
    p = study_command("report", "write a self-contained HTML report (figures, tables, 3-D renders, VTK) of "
                                "whatever the study has done", cmd_report)
    p.add_argument("--no-runs", action="store_true",
                   help="only what is on disk: no comparison runs (a version without one is shown without curves)")
    p.add_argument("--workers", type=int, help="solver runs at once (default: one per core)")
    p.add_argument("--json", action="store_true", help="print the written files as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p = study_command("add-effect", "switch an effect on as a new model version (the previous one is kept)",
                      cmd_add_effect)
    p.add_argument("effect", metavar="EFFECT", help="see `demcal effects`")
    p.add_argument("--range", action="append", metavar="[NAME=]LOW,HIGH",
                   help="calibration range of the effect's parameter (repeatable; default: the registry's)")

    p = study_command("runs", "list the study's stored runs (key, test, state, seed, wall time, parameters)",
                      cmd_runs)
    p.add_argument("--test", help="only the runs of this test")
    p.add_argument("--where", action="append", metavar="NAME=VALUE", default=[],
                   help="only runs with this parameter value (repeatable)")
    p.add_argument("--failed", action="store_true", help="only runs that failed, are unfinished or damaged")
    p.add_argument("--json", action="store_true", help="print the rows as one JSON list")
    p = study_command("show", "one stored run: its spec, responses and files", cmd_show)
    p.add_argument("key", metavar="KEY", help="a run key (see `demcal runs`)")
    p.add_argument("--json", action="store_true", help="print the run as one JSON object")

    p = study_command("batch", "run every row of a parameter table on the study's tests; write a results table",
                      cmd_batch)
    p.add_argument("--table", required=True, metavar="POINTS.csv", help="header: parameter names; one point per row")
    p.add_argument("--test", action="append", help="test name (repeatable; default: every test)")
    p.add_argument("--replicates", type=int, default=1, help="seeds 1..K per point and test")
    p.add_argument("--workers", type=int, help="solver runs at once (default: one per core)")
    p.add_argument("--out", help="results CSV (default STUDY/batch/<table>-results.csv)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    doe = sub.add_parser("doe", help="designs and ANOVA on tables made elsewhere").add_subparsers(
        dest="doe_command", required=True, metavar="DOE_COMMAND")
    p = doe.add_parser("design", help="write a design table (coded and actual columns)")
    p.add_argument("kind", choices=("plackett_burman", "full_factorial", "fractional_factorial", "box_behnken",
                                    "central_composite", "latin_hypercube", "sobol"))
    p.add_argument("--factors", required=True, help="name:low:high[:log],... (log: coded in log10)")
    p.add_argument("--runs", type=int, help="runs (Plackett-Burman: a multiple of 4; LHS/Sobol: sample size)")
    p.add_argument("--centre", type=int, help="centre points")
    p.add_argument("--generators", help="fractional factorial generators, e.g. 'a b c ab'")
    p.add_argument("--face", default="face_centred", choices=("face_centred", "inscribed", "circumscribed"))
    p.add_argument("--alpha", default="rotatable", choices=("rotatable", "orthogonal"))
    p.add_argument("--seed", type=int, help="randomise the run order with this seed (LHS/Sobol: the sample seed)")
    p.add_argument("--out", help="CSV file (default: stdout)")
    p.set_defaults(func=cmd_doe_design)
    p = doe.add_parser("analyze", help="regression + ANOVA of a design table")
    p.add_argument("table", metavar="TABLE.csv")
    p.add_argument("--response", required=True)
    p.add_argument("--factors", help="comma-separated factor columns (default: every varying numeric column)")
    p.add_argument("--model", default="linear", help='linear, interaction, quadratic, or terms "A + B + A*B + A^2"')
    p.add_argument("--coded", action="store_true", help="factor columns are already coded -1..+1")
    p.add_argument("--low", help="comma-separated low levels (default: column minima)")
    p.add_argument("--high", help="comma-separated high levels (default: column maxima)")
    p.add_argument("--reduce", type=float, metavar="ALPHA", help="backward elimination at this alpha (hierarchical)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_doe_analyze)

    sub.add_parser("geometries", help="list test geometries with conditions and responses").set_defaults(
        func=cmd_geometries)
    sub.add_parser("effects", help="list contact laws and physical effects with parameters").set_defaults(
        func=cmd_effects)
    return parser


def _terminate(signum, frame):  # SIGTERM (a kill, a batch system) behaves like Ctrl-C
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    import signal

    from .runs import batch, executors
    from .runs.batch import TooManyFailures
    args = build_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    if args.allow_large:  # through the environment, so that worker processes see it too
        from .study import ALLOW_LARGE
        os.environ[ALLOW_LARGE] = "1"
    try:
        if getattr(args, "executor", None):
            executors.choose("dask" if args.scheduler else args.executor, args.scheduler)
            batch.VERBOSE["on"] = args.verbose
        return args.func(args)
    except TooManyFailures as exc:
        print(f"stopped: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except StudyInvalid as exc:
        for problem in exc.problems:
            print(f"error: {problem}", file=sys.stderr)
        print(f"{len(exc.problems)} problem(s); nothing was run.", file=sys.stderr)
        return EXIT_INVALID
    except DemcalError as exc:
        print(f"error: {printable(exc)}", file=sys.stderr)
        return EXIT_INVALID
    except BrokenPipeError:  # output piped into `head` and the like: not an error
        sys.stderr.close()
        return EXIT_OK
    except UnsafeOutput as exc:  # a link planted in the study, a file where a folder belongs: the input
        print(f"error: {printable(exc)}; nothing was written there", file=sys.stderr)
        return EXIT_INVALID
    except OSError as exc:  # a full disk, a folder without write permission: one line, not a traceback
        where = f" ({printable(exc.filename)})" if getattr(exc, "filename", None) else ""
        print(f"error: {printable(exc.strerror or exc)}{where}; completed runs are kept", file=sys.stderr)
        return EXIT_RUN_FAILED
    except Exception as exc:  # a defect of demcal: one line, the traceback only when asked for
        if os.environ.get("DEMCAL_DEBUG"):
            raise
        print(f"error: internal error ({exc.__class__.__name__}: {printable(exc)}); completed runs are "
              "kept; DEMCAL_DEBUG=1 shows the traceback", file=sys.stderr)
        return EXIT_RUN_FAILED
    except KeyboardInterrupt:
        from .runs.runner import kill_all_running
        stopped = kill_all_running()
        print(f"interrupted: {stopped} running solver(s) stopped; completed runs are kept and the next call "
              "runs the rest", file=sys.stderr)
        return 130
    finally:
        executors.CHOICE.close()


if __name__ == "__main__":
    sys.exit(main())
