"""The sections of a study file, each checked and parsed: material, sieve, measurements, tests, model,
parameters."""
from __future__ import annotations

import csv
import math
import re
from pathlib import Path
from typing import Any

from ..errors import did_you_mean
from ..geometries import GEOMETRIES
from ..model import CONTACT_LAWS, EFFECTS, Model
from ..params import ParameterDef
from ..solvers import SOLVERS, solvers_running
from .checker import Checker
from .definitions import (
    MATERIAL_FIELDS,
    PLACEHOLDER,
    Bound,
    CurveMeasurement,
    ParameterSetting,
    ScalarMeasurement,
    TestDef,
)


def parameter_bound(p: ParameterDef) -> Bound:
    return Bound(p.lower, p.upper, p.lower_open, p.upper_open)



def parse_material(ck: Checker, data: Any, where: str, particle: bool) -> dict | None:
    table = ck.table(data, where)
    if table is None:
        return None
    allowed = [k for k in MATERIAL_FIELDS if particle or k != "particle_radius_m"]
    ck.keys(table, where, allowed + (["sieve"] if particle else []), required=("density_kg_m3", "poisson_ratio") +
            (("particle_radius_m",) if particle else ()))
    out = {}
    if particle and "sieve" in table:
        sieve = parse_sieve(ck, table["sieve"], f"{where}.sieve")
        if sieve is None:
            return None
        out["sieve"] = sieve
    for key in allowed:
        if key in table:
            bound, unit = MATERIAL_FIELDS[key]
            out[key] = ck.number(table[key], f"{where}.{key}", bound, unit)
    if "youngs_modulus_Pa" not in table and "shear_modulus_Pa" not in table:
        ck.add(f"{where}.youngs_modulus_Pa", "give youngs_modulus_Pa or shear_modulus_Pa")
    if None in out.values():
        return None
    if "youngs_modulus_Pa" not in out and "shear_modulus_Pa" in out:
        out["youngs_modulus_Pa"] = 2.0 * out["shear_modulus_Pa"] * (1.0 + out["poisson_ratio"])
    out.pop("shear_modulus_Pa", None)  # E is what the solvers take; G is only a way to give it
    return out



def parse_sieve(ck: Checker, data: Any, where: str) -> dict | None:
    """A sieve table: sizes (mm) with the percentage passing each, and an optional magnification."""
    table = ck.table(data, where)
    if table is None:
        return None
    ck.keys(table, where, ("sizes_mm", "passing_percent", "scale"), required=("sizes_mm", "passing_percent"))
    sizes, passing = table.get("sizes_mm"), table.get("passing_percent")
    scale = ck.number(table.get("scale", 1.0), f"{where}.scale", Bound(0.0, lower_open=True))  # checked first:
    if not isinstance(sizes, list) or not isinstance(passing, list) or len(sizes) != len(passing) or len(sizes) < 2:
        ck.add(where, "sizes_mm and passing_percent must be lists of the same length (2 or more)")  # every problem
        return None
    sizes = [ck.number(v, f"{where}.sizes_mm[{i}]", Bound(0.0, lower_open=True), "mm") for i, v in enumerate(sizes)]
    passing = [ck.number(v, f"{where}.passing_percent[{i}]", Bound(0.0, 100.0), "%") for i, v in enumerate(passing)]
    if None in sizes or None in passing or scale is None:
        return None
    pairs = sorted(zip(sizes, passing))
    if len({s for s, _ in pairs}) != len(pairs) or any(b[1] < a[1] for a, b in zip(pairs, pairs[1:])):
        ck.add(where, "sizes must be distinct and the passing percentage must not fall as the size grows")
        return None
    if pairs[-1][1] != 100.0:
        ck.add(f"{where}.passing_percent", "the largest sieve must pass 100 %")
        return None
    return {"sizes_mm": [s for s, _ in pairs], "passing_percent": [p for _, p in pairs], "scale": scale}



def read_curve(ck: Checker, path: Path, x: str, y: str, where: str) -> tuple | None:
    try:
        with open(path, newline="") as handle:
            rows = [r for r in csv.reader(line for line in handle if not line.startswith("#")) if r]
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) else "not UTF-8 text"
        ck.add(where, f"cannot read '{path.name}': {why}", "a readable CSV file in the study folder")
        return None
    if not rows:
        ck.add(where, f"'{path.name}' is empty", f"a CSV with columns {x}, {y}")
        return None
    header = [h.strip() for h in rows[0]]
    missing = [c for c in (x, y) if c not in header]
    if missing:
        ck.add(where, f"'{path.name}' has no column {', '.join(missing)}", ", ".join(header))
        return None
    ix, iy = header.index(x), header.index(y)
    xs, ys = [], []
    for number, row in enumerate(rows[1:], start=2):
        try:
            xv, yv = float(row[ix]), float(row[iy])
        except (ValueError, IndexError):
            ck.add(where, f"'{path.name}' line {number}: not a number in {x} or {y}")
            return None
        if not (math.isfinite(xv) and math.isfinite(yv)):
            ck.add(where, f"'{path.name}' line {number}: non-finite value")
            return None
        xs.append(xv)
        ys.append(yv)
    if len(xs) < 2:
        ck.add(where, f"'{path.name}' has fewer than 2 data rows")
        return None
    return tuple(xs), tuple(ys)



def parse_measurements(ck: Checker, data: Any, where: str, geometry) -> dict:
    table = ck.table(data, where)
    out = {}
    if table is None:
        return out
    observables = {o.name: o for o in geometry.observables}
    for name, spec in table.items():
        at = f"{where}.{name}"
        if name not in observables:
            ck.add(at, f"'{geometry.name}' has no observable '{name}'" + did_you_mean(name, observables),
                   ", ".join(observables))
            continue
        entry = ck.table(spec, at)
        if entry is None:
            continue
        if observables[name].curve:
            ck.keys(entry, at, ("file", "x", "y", "std"), required=("file", "x", "y"))
            curve_std = None
            if "std" in entry:
                curve_std = ck.number(entry["std"], f"{at}.std", Bound(0.0, lower_open=True), "(unit of y)")
                if curve_std is None:
                    continue
            if not all(k in entry for k in ("file", "x", "y")):
                continue
            rel, x, y = (ck.string(entry[k], f"{at}.{k}") for k in ("file", "x", "y"))
            if None in (rel, x, y):
                continue
            path = ck.inside(rel, f"{at}.file")
            if path is None:
                continue
            if path.exists() and not path.is_file():
                ck.add(f"{at}.file", f"data file '{rel}' is not a regular file (a folder, a pipe or a device)",
                       "a CSV file inside the study folder")
                continue
            if not path.is_file():
                ck.add(f"{at}.file", f"data file '{rel}' not found", "a CSV file inside the study folder")
                continue
            curve = read_curve(ck, path, x, y, f"{at}.file")
            if curve:
                out[name] = CurveMeasurement(name, path, x, y, *curve, std=curve_std)
        else:
            ck.keys(entry, at, ("value", "std", "n"), required=("value", "std", "n"))
            if PLACEHOLDER in (entry.get("value"), entry.get("std")):  # `demcal init`'s: no measurement yet
                n = ck.number(entry.get("n", 1), f"{at}.n", Bound(1.0), integer=True)
                out[name] = ScalarMeasurement(name, math.nan, math.nan, n or 1, placeholder=True)
                continue
            value = ck.number(entry.get("value", 0.0), f"{at}.value")
            std = ck.number(entry.get("std", 0.0), f"{at}.std", Bound(0.0))
            n = ck.number(entry.get("n", 1), f"{at}.n", Bound(1.0), integer=True)
            if None not in (value, std, n) and all(k in entry for k in ("value", "std", "n")):
                out[name] = ScalarMeasurement(name, value, std, n)
    return out



def parse_tests(ck: Checker, data: Any, model: Model | None) -> dict[str, TestDef]:
    if not isinstance(data, list) or not data:
        ck.add("tests", "at least one [[tests]] table is required")
        return {}
    tests: dict[str, TestDef] = {}
    for index, raw in enumerate(data):
        where = f"tests[{index}]"
        table = ck.table(raw, where)
        if table is None:
            continue
        name = ck.string(table["name"], f"{where}.name") if "name" in table else None
        if name is not None:
            where = f"tests[{index}] ({name})"
            if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_-]*", name):
                ck.add(f"{where}.name", f"'{name}' is not a simple name", "letters, digits, _ and -")
            if name in tests:
                ck.add(f"{where}.name", f"duplicate test name '{name}'")
        ck.keys(table, where, ("name", "geometry", "solver", "conditions", "measurements", "replicates",
                               "timeout_s"), required=("name", "geometry", "solver"))
        geometry_name = ck.choice(table["geometry"], f"{where}.geometry", GEOMETRIES) if "geometry" in table else None
        solver = ck.choice(table["solver"], f"{where}.solver", SOLVERS) if "solver" in table else None
        if geometry_name is None or solver is None or name is None:
            continue
        geometry = GEOMETRIES[geometry_name]
        if geometry_name not in SOLVERS[solver].geometries:
            ck.add(f"{where}.solver", f"geometry '{geometry_name}' is not available on '{solver}'",
                   ", ".join(solvers_running("geometries", geometry_name)))
            continue
        if model is not None:
            if model.contact_law not in SOLVERS[solver].contact_laws:
                ck.add(f"{where}.solver", f"contact law '{model.contact_law}' is not available on '{solver}'",
                       ", ".join(solvers_running("contact_laws", model.contact_law)))
            for field_, message, allowed in model_problems(model, name, geometry_name, solver):
                ck.add(field_, message, allowed)
        conditions = geometry.defaults()
        given = ck.table(table.get("conditions", {}), f"{where}.conditions") or {}
        known = geometry.accepted_conditions()
        for key, value in given.items():
            at = f"{where}.conditions.{key}"
            if key not in known:
                ck.add(at, f"'{geometry_name}' has no condition '{key}'" + did_you_mean(key, known), ", ".join(known))
                continue
            problem = known[key].check(value)
            if problem:
                ck.add(at, problem, known[key].allowed_text())
            else:
                conditions[key] = int(value) if known[key].integer else value
        measurements = parse_measurements(ck, table.get("measurements", {}), f"{where}.measurements", geometry)
        replicates = ck.number(table.get("replicates", 1), f"{where}.replicates", Bound(1.0, 1000.0), integer=True)
        timeout = ck.number(table.get("timeout_s", 3600.0), f"{where}.timeout_s", Bound(0.0, lower_open=True), "s")
        tests[name] = TestDef(name, geometry_name, solver, conditions, measurements, replicates or 1,
                              timeout or 3600.0)
    return tests



def model_problems(model: Model, test: str, geometry_name: str, solver: str) -> list[tuple[str, str, str]]:
    """Why a model's effects cannot run in one test: (field, message, allowed) triples, empty if they can.
    Also decides which effects `demcal diagnose` may try."""
    geometry = GEOMETRIES[geometry_name]
    out = []
    for effect in model.effects:
        moot = geometry.single_particle and EFFECTS[effect].between_particles_only
        if effect not in SOLVERS[solver].effects and not moot:
            out.append(("model.effects", f"effect '{effect}' is not available on '{solver}' (test '{test}')",
                        ", ".join(solvers_running("effects", effect))))
        if effect in geometry.unsupported_effects:
            out.append(("model.effects", f"geometry '{geometry_name}' (test '{test}') cannot represent effect "
                        f"'{effect}': run it in a study without that effect", ""))
    if solver == "yade" and {"cohesion", "bonds"} <= set(model.effects):
        out.append(("model.effects", "on YADE, cohesion and bonds both use CohFrictMat's cohesion: switch on one", ""))
    for effect in geometry.required_effects:
        if effect not in model.effects:
            out.append(("model.effects", f"geometry '{geometry_name}' (test '{test}') needs effect '{effect}'", ""))
    return out



def parse_model(ck: Checker, data: Any) -> Model | None:
    table = ck.table(data, "model")
    if table is None:
        return None
    ck.keys(table, "model", ("contact_law", "effects"), required=("contact_law",))
    law = ck.choice(table.get("contact_law", ""), "model.contact_law", CONTACT_LAWS) if "contact_law" in table else None
    effects = table.get("effects", [])
    if not isinstance(effects, list):  # the contact law still stands: its parameters are checked too
        ck.add("model.effects", "must be a list of effect names, e.g. [\"rolling_resistance\"]", ", ".join(EFFECTS))
        effects = []
    names = []
    for i, effect in enumerate(effects):
        name = ck.choice(effect, f"model.effects[{i}]", EFFECTS)
        if name in names:
            ck.add(f"model.effects[{i}]", f"effect '{name}' listed twice")
        elif name:
            names.append(name)
    return Model(law, tuple(names)) if law else None



def parse_parameters(ck: Checker, data: Any, model: Model | None) -> dict[str, ParameterSetting]:
    table = ck.table(data, "parameters") or {}
    if model is None:
        return {}
    defs = model.parameter_defs
    out = {}
    for name, value in table.items():
        at = f"parameters.{name}"
        if name not in defs:
            owner = next((e.name for e in EFFECTS.values() if name in e.off_values), None)
            if owner:
                ck.add(at, f"belongs to effect '{owner}', which is not switched on in model.effects")
            else:
                ck.add(at, "not a parameter of this model" + did_you_mean(name, defs), ", ".join(defs))
            continue
        p = defs[name]
        bound = parameter_bound(p)
        if isinstance(value, dict):
            ck.keys(value, at, ("low", "high", "log", "start"), required=("low", "high"))
            low = ck.number(value.get("low", 0.0), f"{at}.low", bound, p.unit)
            high = ck.number(value.get("high", 0.0), f"{at}.high", bound, p.unit)
            log = value.get("log", p.log_scale)
            if not isinstance(log, bool):
                ck.add(f"{at}.log", f"must be true or false, got {log!r}")
                continue
            usable = low is not None and high is not None and "low" in value and "high" in value
            if usable and low >= high:
                ck.add(at, f"low ({low:g}) must be below high ({high:g})")
                usable = False
            if usable and log and low <= 0:
                ck.add(f"{at}.log", "a log-scaled range needs low > 0")
                usable = False
            start = None
            if "start" in value:  # checked against what is good of the range (and the physical bounds)
                lo_ok, hi_ok = (v is not None and k in value for v, k in ((low, "low"), (high, "high")))
                if lo_ok and hi_ok and low >= high:
                    lo_ok = hi_ok = False
                start_bound = Bound(low if lo_ok else bound.lower, high if hi_ok else bound.upper,
                                    bound.lower_open and not lo_ok, bound.upper_open and not hi_ok)
                start = ck.number(value["start"], f"{at}.start", start_bound, p.unit)
            if not usable or ("start" in value and start is None):
                continue
            out[name] = ParameterSetting(name, low=low, high=high, log=log, start=start)
        else:
            fixed = ck.number(value, at, bound, p.unit)
            if fixed is not None:
                out[name] = ParameterSetting(name, fixed=fixed)
    for name, p in defs.items():  # unset parameters take their registry default
        out.setdefault(name, ParameterSetting(name, fixed=p.default))
    return out
