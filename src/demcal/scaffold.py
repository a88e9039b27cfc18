"""`demcal init`: a commented study for one geometry that `demcal calibrate` takes as it stands once its
placeholder measurements are replaced; and the parameters a study sets that none of its tests reads.

Which parameters a test reads is measured, not declared: the test's deck is rendered with the parameter
changed, and a parameter whose change leaves every rendered file as it was is not read (the run key is
made from those files, so such a parameter cannot change a result either)."""
from __future__ import annotations

import tempfile
from pathlib import Path

import tomlkit

from .core.fileio import atomic_write, output_folder
from .errors import DemcalError, Problem, StudyInvalid, did_you_mean
from .geometries import COMMON_CONDITIONS, GEOMETRIES
from .model import CONTACT_LAWS, Model
from .runs.runner import render_files
from .solvers import SOLVERS, solvers_running
from .study import PLACEHOLDER, STUDY_FILE, load

MATERIALS = {  # starting points a user replaces with the real material
    "liggghts": {"density_kg_m3": 2500.0, "poisson_ratio": 0.3, "youngs_modulus_Pa": 5.0e6,
                 "particle_radius_m": 0.0015},
    "yade": {"density_kg_m3": 2200.0, "poisson_ratio": 0.26, "youngs_modulus_Pa": 1.0e9,
             "particle_radius_m": 0.0005},
}
UNITS = {"density_kg_m3": "kg/m^3", "poisson_ratio": "1", "youngs_modulus_Pa": "Pa", "particle_radius_m": "m"}
WALL = {"density_kg_m3": 7850.0, "poisson_ratio": 0.3, "youngs_modulus_Pa": 2.0e11}
OTHER_METHODS = ('method = "doe"  (Plackett-Burman screen, steepest ascent, Box-Behnken surface: the papers\' chain)',
                 'method = "optuna"  (Bayesian search; [calibration.optuna] trials, sampler)',
                 'method = "surrogate"  (a neural-network surrogate of the tests)')


def geometry_list() -> list[str]:
    """One line per geometry: its name, the solvers that run it, what it is."""
    return [f"{g.name:22s} [{', '.join(solvers_running('geometries', g.name))}]  {g.description}"
            for g in GEOMETRIES.values()]


def choose_solver(geometry_name: str, solver: str | None) -> str:
    """The solver asked for, or the only one that runs the geometry; every problem at once."""
    if geometry_name not in GEOMETRIES:
        raise StudyInvalid([Problem("--geometry", geometry_name, "unknown geometry"
                                    + did_you_mean(geometry_name, GEOMETRIES), ", ".join(GEOMETRIES))])
    running = solvers_running("geometries", geometry_name)
    if solver is None:
        if len(running) == 1:
            return running[0]
        raise StudyInvalid([Problem("--solver", "(not given)", f"geometry '{geometry_name}' runs on more than one "
                                    "solver: name one", ", ".join(running))])
    if solver not in SOLVERS:
        raise StudyInvalid([Problem("--solver", solver, "unknown solver" + did_you_mean(solver, SOLVERS),
                                    ", ".join(SOLVERS))])
    if solver not in running:
        raise StudyInvalid([Problem("--solver", solver, f"geometry '{geometry_name}' is not available on it",
                                    ", ".join(running))])
    return solver


def set_in_file(study) -> list[str]:
    """The parameters the study file sets itself (the others take their registry defaults)."""
    import tomllib
    return list(tomllib.loads(study.file.read_text()).get("parameters", {}))


def unread_parameters(study, names: list[str] | None = None) -> list[str]:
    """Of the study's parameters (or `names`), those no test reads: rendering every test with the parameter
    changed (by 10 %, or to a tenth of its default range when it is 0) leaves every file as it was."""
    values = study.parameter_values()  # what study.spec renders when nothing is overridden
    base = {name: render_files(study.spec(name, {}), study.folder) for name in study.tests}
    unread = []
    for name, p in study.model.parameter_defs.items():
        if names is not None and name not in names:
            continue
        value = values[name]
        candidates = [value * 1.1, value * 0.9] if value else [0.1 * p.default_range[1], 0.5]
        changed = next((v for v in candidates if v != value and p.admits(v)), None)
        if changed is None:
            continue
        if all(render_files(study.spec(test, {name: changed}), study.folder) == files for test, files in base.items()):
            unread.append(name)
    return unread


def _document(geometry_name: str, solver: str, law_name: str, drop: set[str]) -> tomlkit.TOMLDocument:
    geometry, law = GEOMETRIES[geometry_name], CONTACT_LAWS[law_name]
    model = Model(law.name, tuple(geometry.required_effects))
    calibrated = [n for n in geometry.first_calibrated if n in model.parameter_defs] or list(law.parameter_names[:1])
    scalars = [o for o in geometry.observables if not o.curve]
    measured = [o for o in scalars if o.name in geometry.first_measurements] or scalars[:1]
    doc = tomlkit.document()
    doc.add(tomlkit.comment(f"demcal study: {geometry_name} on {solver}, written by `demcal init`. Replace the"))
    doc.add(tomlkit.comment("material, the procedure (conditions) and every measurement marked \"placeholder\"; "
                            "`demcal validate`"))
    doc.add(tomlkit.comment("says what is left. `demcal geometries` and `demcal effects` list every condition and "
                            "parameter."))
    doc.add(tomlkit.nl())
    study = tomlkit.table()
    study["name"] = f"{geometry_name.replace('_', '-')}-study"
    study["description"] = "describe the material and the laboratory test"
    doc["study"] = study
    doc["material"], doc["wall"] = _material(solver)
    doc["model"] = _model(law, model)
    doc["parameters"] = _parameters(model, calibrated, drop)
    test = _test(geometry_name, solver, measured)
    tests = tomlkit.aot()
    tests.append(test)
    doc["tests"] = tests
    cal = tomlkit.table()
    cal.add("method", "least_squares")
    cal["method"].comment("or " + "; or ".join(OTHER_METHODS))
    cal.add("targets", [f"{test['name']}.{o.name}" for o in measured])
    cal.add("replicates", 2)
    cal["replicates"].comment("seeds per point (packings differ between seeds)")
    doc["calibration"] = cal
    return doc


def _material(solver: str) -> tuple[tomlkit.items.Table, tomlkit.items.Table]:
    material = tomlkit.table()
    material.comment("the particles' intrinsic properties (fixed, not calibrated)")
    for key, value in MATERIALS[solver].items():
        material.add(key, value)
        material[key].comment(UNITS[key])
    wall = tomlkit.table()
    wall.comment("the fixture's material (plates, cylinders, punches)")
    for key, value in WALL.items():
        wall.add(key, value)
    return material, wall


def _model(law, model: Model) -> tomlkit.items.Table:
    m = tomlkit.table()
    m.add("contact_law", law.name)
    m["contact_law"].comment(law.description)
    m.add("effects", list(model.effects))
    m["effects"].comment("see `demcal effects`")
    return m


def _parameters(model: Model, calibrated: list[str], drop: set[str]) -> tomlkit.items.Table:
    params = tomlkit.table()
    params.comment("a number fixes a parameter; { low = .., high = .. } calibrates it")
    for p in model.parameter_defs.values():
        if p.name in drop:
            continue
        if p.name in calibrated:
            entry = tomlkit.inline_table()
            entry.update({"low": p.default_range[0], "high": p.default_range[1]})
            params.add(p.name, entry)
        else:
            params.add(p.name, p.default)
        params[p.name].comment(f"{p.unit}, {p.description}")
    return params


def _test(geometry_name: str, solver: str, measured) -> tomlkit.items.Table:
    geometry = GEOMETRIES[geometry_name]
    test = tomlkit.table()
    test.add("name", geometry_name.replace("_", "-"))
    test.add("geometry", geometry_name)
    test.add("solver", solver)
    conditions = tomlkit.table()
    conditions.comment("the procedure: every choice that changes the result")
    for c in geometry.conditions:
        conditions.add(c.name, c.default)
        conditions[c.name].comment(f"{c.unit}, {c.description}" if c.unit else c.description)
    for c in COMMON_CONDITIONS:  # opt-in: shown, not set (setting one makes other runs)
        conditions.add(tomlkit.comment(f"{c.name} = {c.default}  # {c.unit}, {c.description}"))
    test.add("conditions", conditions)
    measurements = tomlkit.table()
    measurements.comment("scalars { value, std, n }; curves { file = \"data/x.csv\", x = .., y = .. }")
    for o in measured:
        entry = tomlkit.inline_table()
        entry.update({"value": PLACEHOLDER, "std": PLACEHOLDER, "n": 1})
        measurements.add(o.name, entry)
        measurements[o.name].comment(f"{o.unit}: your mean, its standard deviation and the number of specimens")
    test.add("measurements", measurements)
    return test


def _trial(text: str, fill: bool = False):
    """The study `text` loaded from a scratch folder (its placeholders filled with numbers when `fill`)."""
    with tempfile.TemporaryDirectory() as scratch:
        if fill:
            doc = tomlkit.parse(text)
            for test in doc["tests"]:
                for entry in test["measurements"].values():
                    entry.update({"value": 1.0, "std": 0.1, "n": 5})
            text = tomlkit.dumps(doc)
        (Path(scratch) / STUDY_FILE).write_text(text)
        return load(scratch)


def study_text(geometry_name: str, solver: str | None = None) -> str:
    """The study for one geometry: of the solver's contact laws the one whose parameters the test reads
    most of, and only the parameters it reads."""
    solver = choose_solver(geometry_name, solver)
    best = None
    for law in SOLVERS[solver].contact_laws:
        try:
            study = _trial(tomlkit.dumps(_document(geometry_name, solver, law, set())), fill=True)
        except (DemcalError, StudyInvalid):  # a law this geometry cannot take on this solver
            continue
        unread = set(unread_parameters(study))
        unread_law = len(unread & set(CONTACT_LAWS[law].parameter_names))
        if best is None or unread_law < best[0]:
            best = (unread_law, law, unread)
    if best is None:
        raise StudyInvalid([Problem("--geometry", geometry_name, f"no contact law of {solver} takes this geometry",
                                    ", ".join(SOLVERS[solver].contact_laws))])
    _, law, unread = best
    return tomlkit.dumps(_document(geometry_name, solver, law, unread))


def write_study(folder: Path, geometry_name: str, solver: str | None = None) -> Path:
    text = study_text(geometry_name, solver)
    path = folder / STUDY_FILE
    if path.exists():
        raise StudyInvalid([Problem(str(path), "(file)", "already exists; not overwritten")])
    _trial(text, fill=True)  # the scaffold must be valid once its measurements are in
    atomic_write(output_folder(folder) / STUDY_FILE, text)
    return path
