"""`demcal init`: a commented, valid study for one geometry and solver, to be filled in."""
from __future__ import annotations

from pathlib import Path

from .core.fileio import atomic_write, output_folder
from .errors import Problem, StudyInvalid, did_you_mean
from .geometries import GEOMETRIES
from .model import CONTACT_LAWS, Model
from .solvers import SOLVERS, solvers_running
from .study import STUDY_FILE, load

MATERIALS = {  # starting points a user replaces with the real material
    "liggghts": {"density_kg_m3": 2500.0, "poisson_ratio": 0.3, "youngs_modulus_Pa": 5.0e6,
                 "particle_radius_m": 0.0015},
    "yade": {"density_kg_m3": 2200.0, "poisson_ratio": 0.26, "youngs_modulus_Pa": 1.0e9,
             "particle_radius_m": 0.0005},
}
UNITS = {"density_kg_m3": "kg/m^3", "poisson_ratio": "-", "youngs_modulus_Pa": "Pa", "particle_radius_m": "m"}


def _toml_value(value) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def study_text(geometry_name: str, solver: str) -> str:
    problems = []
    if geometry_name not in GEOMETRIES:
        problems.append(Problem("--geometry", geometry_name, "unknown geometry" + did_you_mean(geometry_name, GEOMETRIES),
                                ", ".join(GEOMETRIES)))
    if solver not in SOLVERS:
        problems.append(Problem("--solver", solver, "unknown solver" + did_you_mean(solver, SOLVERS), ", ".join(SOLVERS)))
    if problems:
        raise StudyInvalid(problems)
    geometry = GEOMETRIES[geometry_name]
    if geometry_name not in SOLVERS[solver].geometries:
        raise StudyInvalid([Problem("--solver", solver, f"geometry '{geometry_name}' is not available on it",
                                    ", ".join(solvers_running("geometries", geometry_name)))])
    law = CONTACT_LAWS[SOLVERS[solver].contact_laws[0]]
    model = Model(law.name, tuple(geometry.required_effects))
    lines = [
        f"# demcal study: {geometry_name} on {solver}. Written by `demcal init`; every value below is a",
        "# placeholder to replace with your material, procedure and measurements.",
        "# Units are in the names (SI unless a name says mm); `demcal geometries` and `demcal effects` list",
        "# every condition and parameter with its unit and allowed range.",
        "",
        "[study]",
        f'name = "{geometry_name}-study"',
        'description = "describe the material and the laboratory test"',
        "",
        "[material]  # intrinsic properties of the particles (fixed, not calibrated)",
    ]
    for key, value in MATERIALS[solver].items():
        lines.append(f"{key} = {_toml_value(value)}  # {UNITS[key]}")
    lines += ["# shear_modulus_Pa = ...  # give this instead of youngs_modulus_Pa if that is what you measured",
              "", "[wall]  # the test fixture's material (plates, cylinders, punches)",
              "density_kg_m3 = 7850.0", "poisson_ratio = 0.3", "youngs_modulus_Pa = 2.0e11", "",
              "[model]", f'contact_law = "{law.name}"  # {law.description}',
              f"effects = [{', '.join(_toml_value(e) for e in model.effects)}]  # see `demcal effects`", "",
              "[parameters]  # a number fixes a parameter; {low = .., high = ..} makes it calibrated"]
    for p in model.parameter_defs.values():
        if p.name in law.parameter_names[:1]:
            value = f"{{ low = {p.default_range[0]!r}, high = {p.default_range[1]!r} }}"
        else:
            value = repr(p.default)
        lines.append(f"{p.name} = {value}  # {p.unit}, {p.description}; bounds {p.bounds_text()}")
    lines += ["", "[[tests]]", f'name = "{geometry_name.replace("_", "-")}"', f'geometry = "{geometry_name}"',
              f'solver = "{solver}"', "replicates = 1  # seeds per parameter point", "",
              "[tests.conditions]  # the procedure: every choice that changes the result"]
    for c in geometry.conditions:
        lines.append(f"{c.name} = {_toml_value(c.default)}  # {c.unit}, {c.description}")
    scalar = next(o for o in geometry.observables if not o.curve)
    lines += ["", "[tests.measurements]  # scalars {value, std, n}; curves {file = \"data/x.csv\", x = .., y = ..}",
              f"{scalar.name} = {{ value = 1.0, std = 0.1, n = 5 }}  # {scalar.unit}: replace with your measurement", ""]
    return "\n".join(lines)


def write_study(folder: Path, geometry_name: str, solver: str) -> Path:
    text = study_text(geometry_name, solver)
    path = folder / STUDY_FILE
    if path.exists():
        raise StudyInvalid([Problem(str(path), "(file)", "already exists; not overwritten")])
    atomic_write(output_folder(folder) / STUDY_FILE, text)
    load(folder)  # the scaffold must itself be valid
    return path
