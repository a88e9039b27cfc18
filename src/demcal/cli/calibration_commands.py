"""calibrate (each method's summary printed) and uncertainty."""
from __future__ import annotations

import json
import sys

from ..errors import Problem, StudyInvalid
from .common import EXIT_OK, EXIT_RUN_FAILED


def cmd_calibrate(args) -> int:
    from ..calibrate.least_squares import LeastSquaresCalibration
    from ..calibrate.optuna_search import OptunaCalibration
    from ..calibrate.surrogate import SurrogateCalibration
    from ..calibrate.workflow import Calibration
    from ..study import load
    methods = {"doe": (Calibration, print_doe_summary),  # [calibration] method -> engine, summary printer
               "least_squares": (LeastSquaresCalibration, print_least_squares_summary),
               "optuna": (OptunaCalibration, print_optuna_summary),
               "surrogate": (SurrogateCalibration, print_surrogate_summary)}
    study = load(args.study)
    if study.calibration is None:
        raise StudyInvalid([Problem(str(study.file), "calibration", "the study has no [calibration] table",
                                    "targets = [\"test.observable\"], see README")])
    from ..calibrate.anova import ModelError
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
    print_verification_and_runs(summary)


def print_least_squares_summary(summary: dict) -> None:
    print(f"calibration of {summary['study']} (least squares): targets {', '.join(summary['targets'])}")
    print(f"  {summary['iterations']} iteration(s); stopped: {summary['stopped']}")
    if "predicted_chi2_next" in summary:
        print(f"  chi2 {summary['chi2']:.4g}; the linear model's next step would reach {summary['predicted_chi2_next']:.4g} "
              f"(sensitivities measured {summary['jacobian_measurements']}x, Broyden-updated "
              f"{summary['broyden_updates']}x)")
    for name, value in summary["calibrated"].items():
        print(f"    {name:32s} {value:12.5g}")
    print_verification_and_runs(summary)


def print_optuna_summary(summary: dict) -> None:
    print(f"calibration of {summary['study']} (optuna, {summary['sampler']}): targets {', '.join(summary['targets'])}")
    print(f"  {summary['trials']} trial(s), {summary['failed_trials']} failed; stopped: {summary['stopped']}; best trial "
          f"{summary['best_trial']} (objective {summary['objective']:.4g}); storage {summary['storage']}")
    for name, value in summary["calibrated"].items():
        print(f"    {name:32s} {value:12.5g}")
    print_verification_and_runs(summary)


def print_surrogate_summary(summary: dict) -> None:
    print(f"calibration of {summary['study']} (surrogate, {summary['design']} design): targets "
          f"{', '.join(summary['targets'])}")
    print(f"  {summary['rounds']} round(s); stopped: {summary['stopped']}; network hidden size {summary['hidden_size']}; "
          "R train/test " + ", ".join(f"{n} {summary['r_train'][n]:.3f}/{summary['r_test'][n]:.3f}"
                                     for n in summary["r_train"]))
    for name, value in summary["calibrated"].items():
        print(f"    {name:32s} {value:12.5g}")
    print_verification_and_runs(summary)


def print_verification_and_runs(summary: dict) -> None:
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


def cmd_uncertainty(args) -> int:
    from ..calibrate.uncertainty import parameter_uncertainty
    from ..study import load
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
