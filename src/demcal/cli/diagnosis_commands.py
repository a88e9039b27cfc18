"""compare, diagnose, add-effect, ladder and report."""
from __future__ import annotations

import json
from pathlib import Path

from .common import EXIT_OK, fmt, study_folder


def cmd_compare(args) -> int:
    from ..api import load
    from ..versions import current_version
    face = load(args.study)
    study = face.definition()
    result = face.compare(args.replicates, args.workers, args.quiet)
    if args.json:
        print(json.dumps(result.to_json(), default=float))
        return EXIT_OK
    t = result.totals
    print(f"compare {study.name} (version {current_version(study.folder)}, effects: "
          f"{', '.join(result.effects) or 'none'}); parameters from {result.parameters_from}")
    print(f"  {'element':44s} {'measured':>18s} {'simulated':>18s} {'rel.err':>8s} {'z':>7s}")
    for r in result.elements:
        flag = "  <-- fails" if abs(r.z) > 2 else ""
        print(f"  {r.element:44s} {fmt(r.measured):>9s} ± {fmt(r.measured_std):<6s} "
              f"{fmt(r.simulated):>9s} ± {fmt(r.simulated_std):<6s} {r.relative_error:8.1%} "
              f"{r.z:+7.2f} {r.unit}{flag}")
    for c in result.curves:
        if c.rmse is not None:
            print(f"  curve {c.test}.{c.observable}: RMSE {c.rmse:.4g} ({c.rmse_relative_to_peak:.1%} of "
                  f"the peak); departs most in '{c.worst_region}' (z {c.worst_region_z:+.2f})")
    for trend in result.trends:
        print(f"  trend: {trend.text}" + (" <-- a trend" if trend.trend else ""))
    print(f"  weighted error {t.weighted_error:.3g} (chi2 {t.chi2:.4g} over {t.elements} elements, "
          f"worst |z| {t.max_abs_z:.3g})")
    fails = result.where_it_fails
    print("  where it fails: " + (", ".join(f"{f.element} (z {f.z:+.1f})" for f in fails) if fails else
                                  "nowhere (every |z| <= 2)"))
    for f in result.failures:
        print(f"  failed run: {f}")
    for note in result.notes:
        print(f"  note: {note}")
    _print_diagnosis_footer(result.runs, study)
    return EXIT_OK


def cmd_diagnose(args) -> int:
    from ..api import load
    from ..diagnosis.output import signature_text, trend_difference_text
    face = load(args.study)
    study = face.definition()
    candidates = [c.strip() for c in args.candidates.split(",")] if args.candidates else None
    d = face.diagnose(args.replicates, candidates, args.workers, args.quiet)
    if args.json:
        print(json.dumps(d.to_json(), default=float))
        return EXIT_OK
    b = d.baseline
    print(f"diagnose {study.name} (effects: {', '.join(d.effects) or 'none'}): weighted error now "
          f"{d.weighted_error_now:.3g}; failing: {', '.join(d.failing) or 'none'}")
    print(f"  current parameters refitted (real runs): chi2 {d.chi2_now:.4g} -> {b.chi2_best:.4g} "
          f"({'converged' if b.converged else 'NOT converged'}; {b.runs['sensitivities']} + {b.runs['refit']} runs)")
    print(f"  {'rank':4s} {'effect':22s} {'error after':>11s} {'explains':>8s} {'beyond noise':>12s} {'trends':>7s} "
          f"{'runs':>5s}  fixes")
    for k, c in enumerate(d.candidates, 1):
        runs = c.runs["probes"] + c.runs["refit"]
        print(f"  {k:<4d} {c.effect:22s} {c.error_after:11.3g} {c.fraction_explained:8.0%} "
              f"{'yes' if c.beyond_noise else 'no':>12s} {'match' if c.matches_trends else 'WRONG':>7s} "
              f"{runs:5d}  {', '.join(c.fixes) or '-'}")
        print("       refitted: " + ", ".join(f"{n} = {v:.3g}" for n, v in {**c.parameters, **c.recalibrated}.items()))
        for t in c.trends:
            print(f"       trend {t.observable} over {t.condition}: seen {t.seen:+.3g} ± {t.seen_sd:.2g} "
                  f"{t.unit}, produced {t.produced:+.3g} ± {t.produced_sd:.2g}"
                  + (f", after its refit {t.after_refit:+.3g} ± {t.after_refit_sd:.2g}"
                     + (" (beyond 2 se)" if t.left_after_refit else "") if t.after_refit is not None else ""))
        if c.trend_bar is not None:
            print(f"       trends after its refit: chi2 {c.trend_chi2_after:.3g} (95 % bar {c.trend_bar:.3g}): "
                  + ("reproduced" if c.reproduces_trends else "left") + trend_difference_text(c.trend_difference)
                  + signature_text(c.signature_z))
    for p in d.indistinguishable:
        print(f"  {p.effects[0]} and {p.effects[1]} cannot be told apart with these tests (AIC gap "
              f"{p.aic_gap:.3g}, chi2 gap {p.chi2_gap:.3g}); would separate them: "
              f"{'; '.join(p.separating_tests) or 'no test in the library'}")
    for name, why in d.refused.items():
        print(f"  not a candidate: {name} ({why})")
    print(f"  {d.verdict}")
    _print_diagnosis_footer(d.runs, study)
    return EXIT_OK


def _print_diagnosis_footer(runs, study) -> None:
    print(f"  runs: {runs.runs} ({runs.started} started now); tables: {study.outputs / 'diagnosis'}")


def cmd_add_effect(args) -> int:
    from ..api import load
    change = load(study_folder(args)).add_effect(args.effect, args.range)
    print(f"effect {change.effect} switched on: version {change.version} (the previous version is kept in "
          f"{change.archived})")
    for name, entry in change.parameters.items():
        print(f"  {name}: " + ", ".join(f"{k} = {v}" for k, v in entry.items()))
    for name, start in change.starts.items():
        print(f"  {name}: starts from {start['start']:.5g} ({start['from']})")
    print("  next: demcal calibrate, then demcal compare / demcal ladder")
    return EXIT_OK


def cmd_ladder(args) -> int:
    from ..api import load
    result = load(study_folder(args)).ladder(args.replicates, args.workers, args.quiet)
    if args.json:
        print(json.dumps(result.to_json(), default=float))
        return EXIT_OK
    print(f"error ladder of {result.study}")
    print(f"  {'v':>2s}  {'effects':32s} {'params':>6s} {'weighted error':>14s} {'worst |z|':>9s} {'AIC':>9s} "
          f"{'BIC':>9s} {'runs':>5s}")
    for v in result.versions:
        runs = v.calibration_runs + v.compare_runs + v.diagnosis_runs
        print(f"  {v.version:>2d}  {', '.join(v.effects) or '(none)':32s} {v.calibrated_parameters:>6d} "
              f"{v.weighted_error:14.3g} {v.max_abs_z:9.3g} {v.aic:9.4g} {v.bic:9.4g} {runs:>5d}"
              + ("" if v.calibrated else "  (not calibrated)"))
    names = sorted({n for v in result.versions for n in v.z})
    for name in names:
        print(f"      z {name:40s} " + "  ".join(f"v{v.version} {v.z.get(name, float('nan')):+6.2f}"
                                                for v in result.versions))
    return EXIT_OK


def cmd_report(args) -> int:
    from ..api import load
    face = load(args.study)
    study = face.definition()
    result = face.report(runs=not args.no_runs, workers=args.workers, quiet=args.quiet)
    if args.json:
        print(json.dumps(result.to_json()))
        return EXIT_OK
    folder = Path(result.report).parent
    print(f"report {study.name}: {len(result.figures)} figures, {len(result.tables)} tables "
          f"(CSV + Markdown), {len(result.vtk)} VTK files; {result.solver_runs} solver runs started")
    print(f"  open {result.report}  (self-contained: opens offline)")
    print(f"  figures and tables in {folder}/")
    return EXIT_OK
