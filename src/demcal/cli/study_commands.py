"""Commands on a study file without a calibration: validate, render, run, init, geometries, effects."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from ..core.fileio import atomic_write, output_folder
from ..errors import Problem, StudyInvalid
from .common import EXIT_OK, EXIT_RUN_FAILED, overrides, positive_seconds, say_overrides, units_of


def cmd_validate(args) -> int:
    from ..study import load
    say_overrides(args)
    study = load(args.study)
    print(f"{study.file}: valid")
    print(f"  model: {study.model.contact_law} + [{', '.join(study.model.effects) or 'no effects'}]")
    calibrated = [n for n, s in study.parameters.items() if s.calibrated]
    print(f"  parameters: {len(study.parameters)} ({len(calibrated)} with a calibration range: "
          f"{', '.join(calibrated) or 'none'})")
    for test in study.tests.values():
        print(f"  test {test.name}: {test.geometry} on {test.solver}, "
              f"{len(test.measurements)} measurement(s), {test.replicates} replicate(s)")
    for name in study.placeholders():
        print(f"warning: {study.file}: {name}: placeholder: replace with your measurement (value, std, n)",
              file=sys.stderr)
    from ..scaffold import set_in_file, unread_parameters
    for name in unread_parameters(study, set_in_file(study)):
        print(f"warning: {study.file}: parameters.{name}: no test of this study reads it (rendering each test "
              "with it changed leaves every file as it was)", file=sys.stderr)
    return EXIT_OK


def cmd_render(args) -> int:
    from ..runs.runner import render_files
    from ..study import load
    say_overrides(args)
    study = load(args.study)
    spec = study.spec(study.test(args.test).name, overrides(args.set), args.seed)
    files = render_files(spec, study.folder)
    out = output_folder(Path(args.out)) if args.out else output_folder(study.folder, "rendered", args.test)
    for name, text in {**files, "spec.json": json.dumps(spec.to_json(), indent=2)}.items():
        atomic_write(out / name, text)
    for name in files:
        print(out / name)
    return EXIT_OK


def cmd_run(args) -> int:
    from ..core.curve import Curve
    from ..core.result import responses_to_json
    from ..geometries import GEOMETRIES
    from ..runs.executors import Job, run_job
    from ..study import load
    say_overrides(args)
    study = load(args.study)
    test = study.test(args.test)
    spec = study.spec(test.name, overrides(args.set), args.seed)
    timeout = positive_seconds(args.timeout) or test.timeout_s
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
    units = units_of(GEOMETRIES[test.geometry])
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
            m = test.measurements.get(name)
            known = m is not None and hasattr(m, "value") and not m.placeholder
            extra = f"   measured {m.value:g} ± {m.std:g}" if known else ""
            print(f"  {name:28s} {value:12.6g} {units.get(name, '')}{extra}")
    return EXIT_OK


def cmd_init(args) -> int:
    from ..scaffold import geometry_list, write_study
    if args.list:
        print("\n".join(geometry_list()))
        return EXIT_OK
    if not args.dir or not args.geometry:
        raise StudyInvalid([Problem("init", "DIR --geometry", "a folder and a geometry are needed (or --list)",
                                    "demcal init DIR --geometry G [--solver S]")])
    path = write_study(Path(args.dir), args.geometry, args.solver)
    print(f"wrote {path}; replace its placeholder measurements, then: demcal validate {args.dir}; "
          f"demcal calibrate {args.dir}")
    return EXIT_OK


def cmd_geometries(args) -> int:
    from ..geometries import GEOMETRIES
    from ..solvers import solvers_running
    for g in GEOMETRIES.values():
        print(f"{g.name}  [{', '.join(solvers_running('geometries', g.name))}]  {g.description}")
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
    from ..model import CONTACT_LAWS, EFFECTS
    from ..solvers import solvers_running
    print("contact laws:")
    for law in CONTACT_LAWS.values():
        print(f"  {law.name}  [{', '.join(solvers_running('contact_laws', law.name))}]  {law.description}")
        for p in law.parameters:
            print(f"    {p.name:30s} {p.unit:6s} default {p.default:<8g} bounds {p.bounds_text()}")
    print("effects:")
    for e in EFFECTS.values():
        print(f"  {e.name}  [{', '.join(solvers_running('effects', e.name))}]  {e.physics}")
        for p in e.parameters:
            print(f"    {p.name:30s} {p.unit:6s} off = {e.off_values[p.name]:g}, default range "
                  f"{p.default_range[0]:g}-{p.default_range[1]:g}")
    return EXIT_OK
