"""calibrate (each method's summary printed) and uncertainty."""
from __future__ import annotations

import json
import sys

from .common import EXIT_OK, EXIT_RUN_FAILED


def cmd_calibrate(args) -> int:
    from ..api import load
    from ..calibrate.anova import ModelError
    from ..calibrate.registry import ENGINES
    face = load(args.study)
    study = face.definition()
    try:
        summary = face.calibrate(args.stage, args.workers, args.quiet)
    except ModelError as exc:  # the runs are kept in the store: a larger design reuses them
        print(f"error: {study.file}: calibration: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    engine = ENGINES[study.calibration.method]  # calibrate() refused a study without one
    if args.json:
        print(json.dumps(summary.to_json(), default=float))
        return EXIT_OK
    for line in engine.describe(summary):
        print(line)
    print_verification_and_runs(summary)
    print(f"  tables: {study.outputs / 'calibration'}")
    return EXIT_OK


def print_verification_and_runs(summary) -> None:
    for name, v in (summary.verification or {}).items():
        if v.curve_objective:
            print(f"  verify {name}: curve {v.curve_objective} {v.simulated:.4g}, scaled by the curve's std "
                  f"{v.z:.3g}, {'within' if v.within_uncertainty else 'OUTSIDE'} 2 std")
            continue
        sim_std = f" ± {v.simulated_std:.3g}" if v.simulated_std is not None else ""
        z = f", z {v.z:+.2f}" if v.z is not None else ""
        print(f"  verify {name}: simulated {v.simulated:.5g}{sim_std} ({v.replicates} seeds) vs measured "
              f"{v.measured:.5g} ± {v.measured_std:.3g}: relative error {v.relative_error:.2%}{z}, "
              f"{'within' if v.within_uncertainty else 'OUTSIDE'} the uncertainty")
    for stage, r in summary.runs.items():
        points = f"{r['points']} points, " if "points" in r else ""
        print(f"  runs {stage:7s}: {points}{r['runs']} solver runs ({r['started']} started now, "
              f"{r['runs'] - r['started']} cached, {r['failed']} failed)")
    for note in summary.notes:
        print(f"  note: {note}")


def cmd_uncertainty(args) -> int:
    from ..api import load
    face = load(args.study)
    study = face.definition()
    result = face.uncertainty(args.replicates, args.workers, args.quiet)
    if args.json:
        print(json.dumps(result.to_json(), default=float))
        return EXIT_OK
    print(f"parameter uncertainty of {study.name} (at {result.parameters_from})")
    names = list(result.parameters)
    for name, p in result.parameters.items():
        print(f"  {name:32s} {p.value:12.5g} ± {p.std:.3g}" + ("" if p.identified else
                                                             f"   NOT identified: {p.why}"))
    if len(names) > 1:
        print("  correlation: " + "; ".join(f"{a}/{b} {result.correlation[a][b]:+.2f}"
                                            for i, a in enumerate(names) for b in names[i + 1:]))
    print(f"  runs: {result.runs.runs} ({result.runs.started} started now)")
    return EXIT_OK
