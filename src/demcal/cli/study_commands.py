"""Commands on a study file without a calibration: validate, render, run, init, geometries, effects."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from ..core.fileio import atomic_write, output_folder
from ..errors import Problem, StudyInvalid
from .common import EXIT_INVALID, EXIT_OK, EXIT_RUN_FAILED, overrides, positive_seconds, say_overrides, units_of


def _validation(study) -> dict:
    """What validate reports on a valid study, as data (the text and the JSON are both made from it)."""
    from ..scaffold import set_in_file, unread_parameters
    warnings = [f"{name}: placeholder: replace with your measurement (value, std, n)" for name in study.placeholders()]
    warnings += [f"parameters.{name}: no test of this study reads it (rendering each test with it changed leaves "
                 "every file as it was)" for name in unread_parameters(study, set_in_file(study))]
    return {"file": str(study.file), "valid": True,
            "model": {"contact_law": study.model.contact_law, "effects": list(study.model.effects)},
            "parameters": sorted(study.parameters),
            "calibrated": [n for n, s in study.parameters.items() if s.calibrated],
            "tests": [{"name": t.name, "geometry": t.geometry, "solver": t.solver,
                       "measurements": sorted(t.measurements), "replicates": t.replicates}
                      for t in study.tests.values()],
            "warnings": warnings}


def cmd_validate(args) -> int:
    from ..study import load
    say_overrides(args)
    try:
        study = load(args.study)
    except StudyInvalid as exc:
        if not args.json:
            raise
        print(json.dumps({"file": args.study, "valid": False, "problems": [str(p) for p in exc.problems]}))
        return EXIT_INVALID
    v = _validation(study)
    if args.json:
        print(json.dumps(v))
        return EXIT_OK
    print(f"{v['file']}: valid")
    print(f"  model: {v['model']['contact_law']} + [{', '.join(v['model']['effects']) or 'no effects'}]")
    print(f"  parameters: {len(v['parameters'])} ({len(v['calibrated'])} with a calibration range: "
          f"{', '.join(v['calibrated']) or 'none'})")
    for t in v["tests"]:
        print(f"  test {t['name']}: {t['geometry']} on {t['solver']}, "
              f"{len(t['measurements'])} measurement(s), {t['replicates']} replicate(s)")
    for warning in v["warnings"]:
        print(f"warning: {v['file']}: {warning}", file=sys.stderr)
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
    if args.json:
        from ..core.spec import run_key
        from ..runs.runner import solver_version
        print(json.dumps({"test": args.test, "key": run_key(files, solver_version(spec)), "folder": str(out),
                          "files": [str(out / name) for name in files], "spec": str(out / "spec.json")}))
        return EXIT_OK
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


def _geometries() -> list[dict]:
    from ..geometries import GEOMETRIES
    from ..solvers import solvers_running
    return [{"name": g.name, "solvers": solvers_running("geometries", g.name), "description": g.description,
             "required_effects": list(g.required_effects),
             "conditions": [{"name": c.name, "default": c.default, "unit": c.unit, "description": c.description,
                             **({"choices": list(c.choices)} if c.choices else {})}
                            for c in g.accepted_conditions().values()],
             "tiny_conditions": dict(g.tiny_conditions),
             "responses": [{"name": o.name, "unit": o.unit, "curve": o.curve, "description": o.description}
                           for o in g.observables]} for g in GEOMETRIES.values()]


def cmd_geometries(args) -> int:
    geometries = _geometries()
    if args.json:
        print(json.dumps(geometries, default=str))
        return EXIT_OK
    for g in geometries:
        print(f"{g['name']}  [{', '.join(g['solvers'])}]  {g['description']}")
        if g["required_effects"]:
            print(f"  needs effects: {', '.join(g['required_effects'])}")
        print("  conditions:")
        for c in g["conditions"]:
            print(f"    {c['name']:28s} default {c['default']!s:>10} {c['unit']:5s} {c['description']}")
        if g["tiny_conditions"]:
            print("  tiny (test-suite) size: " + ", ".join(f"{k} = {v}" for k, v in g["tiny_conditions"].items()))
        print("  responses:")
        for o in g["responses"]:
            print(f"    {o['name']:28s} {o['unit']:5s} {'(curve) ' if o['curve'] else ''}{o['description']}")
    return EXIT_OK


def _effects() -> dict:
    from ..model import CONTACT_LAWS, EFFECTS
    from ..solvers import solvers_running
    return {"contact_laws": [{"name": law.name, "solvers": solvers_running("contact_laws", law.name),
                              "description": law.description,
                              "parameters": [{"name": p.name, "unit": p.unit, "default": p.default,
                                              "bounds": p.bounds_text()} for p in law.parameters]}
                             for law in CONTACT_LAWS.values()],
            "effects": [{"name": e.name, "solvers": solvers_running("effects", e.name), "physics": e.physics,
                         "parameters": [{"name": p.name, "unit": p.unit, "off": e.off_values[p.name],
                                         "default_range": list(p.default_range)} for p in e.parameters]}
                        for e in EFFECTS.values()]}


def cmd_effects(args) -> int:
    catalogue = _effects()
    if args.json:
        print(json.dumps(catalogue))
        return EXIT_OK
    print("contact laws:")
    for law in catalogue["contact_laws"]:
        print(f"  {law['name']}  [{', '.join(law['solvers'])}]  {law['description']}")
        for p in law["parameters"]:
            print(f"    {p['name']:30s} {p['unit']:6s} default {p['default']:<8g} bounds {p['bounds']}")
    print("effects:")
    for e in catalogue["effects"]:
        print(f"  {e['name']}  [{', '.join(e['solvers'])}]  {e['physics']}")
        for p in e["parameters"]:
            low, high = p["default_range"]
            print(f"    {p['name']:30s} {p['unit']:6s} off = {p['off']:g}, default range {low:g}-{high:g}")
    return EXIT_OK
