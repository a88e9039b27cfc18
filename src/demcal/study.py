"""The study file (`study.toml` in a study folder): loading and validation.

Validation reports every problem at once, each with the file, the field and what is allowed, and
happens before anything runs or is written. A valid study also renders every test's input once in
memory, so a geometry that cannot be built from its conditions is an error before any solver starts.
"""
from __future__ import annotations

import csv
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .core.spec import RunSpec
from .errors import Problem, StudyInvalid, did_you_mean
from .geometries import GEOMETRIES, ResponseError
from .model import CONTACT_LAWS, EFFECTS, Model
from .numbers import NotANumber
from .params import ParameterDef
from .runs.store import Store
from .solvers import SOLVERS

STUDY_FILE = "study.toml"
TOP_LEVEL = ("study", "material", "wall", "model", "parameters", "tests", "calibration")
STEEL = {"density_kg_m3": 7850.0, "poisson_ratio": 0.3, "youngs_modulus_Pa": 2.0e11}


@dataclass(frozen=True)
class Bound:
    lower: float
    upper: float = math.inf
    lower_open: bool = False
    upper_open: bool = False

    def admits(self, v: float) -> bool:
        low_ok = v > self.lower if self.lower_open else v >= self.lower
        high_ok = v < self.upper if self.upper_open else v <= self.upper
        return low_ok and high_ok

    def text(self, unit: str) -> str:
        lo, hi = ("(" if self.lower_open else "["), (")" if self.upper_open else "]")
        up = "inf" if math.isinf(self.upper) else f"{self.upper:g}"
        return f"{lo}{self.lower:g}, {up}{hi} {unit}".strip()


MATERIAL_FIELDS: dict[str, tuple[Bound, str]] = {
    "density_kg_m3": (Bound(0.0, lower_open=True), "kg/m^3"),
    "poisson_ratio": (Bound(-1.0, 0.5, lower_open=True, upper_open=True), ""),
    "youngs_modulus_Pa": (Bound(0.0, lower_open=True), "Pa"),
    "shear_modulus_Pa": (Bound(0.0, lower_open=True), "Pa"),
    "particle_radius_m": (Bound(0.0, lower_open=True), "m"),
}


@dataclass(frozen=True)
class ParameterSetting:
    name: str
    fixed: float | None = None
    low: float | None = None
    high: float | None = None
    log: bool = False
    start: float | None = None  # where a local calibration starts (add-effect sets it); default: the centre

    @property
    def calibrated(self) -> bool:
        return self.fixed is None

    def start_value(self) -> float:
        return self.start if self.start is not None else self.centre()

    def centre(self) -> float:
        if self.fixed is not None:
            return self.fixed
        if self.log and self.low > 0:
            return math.sqrt(self.low * self.high)
        return 0.5 * (self.low + self.high)


@dataclass(frozen=True)
class ScalarMeasurement:
    observable: str
    value: float
    std: float
    n: int


@dataclass(frozen=True)
class CurveMeasurement:
    observable: str
    file: Path
    x: str
    y: str
    x_values: tuple[float, ...]
    y_values: tuple[float, ...]
    std: float | None = None  # uncertainty of the measured y (its unit); None: 5 % of the peak is assumed

    def y_std(self) -> float:
        return self.std if self.std is not None else 0.05 * max(abs(v) for v in self.y_values)


@dataclass(frozen=True)
class TestDef:
    name: str
    geometry: str
    solver: str
    conditions: dict
    measurements: dict
    replicates: int = 1
    timeout_s: float = 3600.0


@dataclass(frozen=True)
class CalibrationConfig:
    """[calibration]: the papers' chain, screen -> ascent -> rsm -> verify."""

    method: str = "doe"  # doe (the papers' chain) or least_squares (local, finite-difference Levenberg-Marquardt)
    targets: tuple[tuple[str, str], ...] = ()  # (test, observable) with scalar measurements
    factors: tuple[str, ...] = ()  # calibrated parameters to screen (default: all with a range)
    replicates: int = 1  # seeds per design point
    verify_replicates: int = 3
    workers: int = 0  # 0 = one per core
    screening: dict = field(default_factory=lambda: {"design": "plackett_burman", "runs": 0, "centre": 1,
                                                      "alpha": 0.1, "generators": ""})
    ascent: dict = field(default_factory=lambda: {"step": 0.5, "max_steps": 6})
    rsm: dict = field(default_factory=lambda: {"design": "box_behnken", "face": "face_centred", "centre": 3,
                                               "alpha": 0.05, "model": "quadratic"})
    max_failed_fraction: float = 0.5  # more failed runs than this in one batch stop the calibration
    least_squares: dict = field(default_factory=lambda: {"step": 0.2, "trust": 0.5, "max_iterations": 20,
                                                         "tolerance_z": 1.0, "max_runs": 400})
    optuna: dict = field(default_factory=lambda: {"sampler": "tpe", "seed": 0, "trials": 50, "storage": "",
                                                  "curve_objective": "rmse", "w1": 300.0, "w2": 10.0,
                                                  "tolerance_z": 1.0, "max_runs": 2000, "patience": 0,
                                                  "seed_trials": 0})
    surrogate: dict = field(default_factory=lambda: {"design": "latin_hypercube", "samples": 30, "centre": 3,
                                                     "seed": 0, "iterations": 3, "tolerance_z": 1.0})


CALIBRATION_METHODS = ("doe", "least_squares", "optuna", "surrogate")
OPTUNA_SAMPLERS = ("tpe", "cmaes", "gp", "random", "qmc")
SCREENING_DESIGNS = ("plackett_burman", "full_factorial", "fractional_factorial")
RSM_DESIGNS = ("box_behnken", "central_composite")
CCD_FACES = ("face_centred", "inscribed", "circumscribed")


@dataclass
class Study:
    folder: Path
    name: str
    description: str
    material: dict
    wall: dict
    model: Model
    parameters: dict[str, ParameterSetting]
    tests: dict[str, TestDef]
    calibration: CalibrationConfig | None = None
    notes: list[str] = field(default_factory=list)
    output_dir: Path | None = None  # where calibration/ and diagnosis/ live (an archived version: versions/vN)
    source: Path | None = None  # the study file when it is not STUDY/study.toml (a second file sharing the store)

    @property
    def file(self) -> Path:
        return self.source or self.folder / STUDY_FILE

    @property
    def outputs(self) -> Path:
        return self.output_dir or self.folder

    def with_effect(self, effect: str) -> "Study":
        """This study with one more effect switched on, its parameters fixed at their "off" values."""
        from dataclasses import replace
        model = Model(self.model.contact_law, self.model.effects + (effect,))
        extra = {n: ParameterSetting(n, fixed=v) for n, v in EFFECTS[effect].off_values.items()}
        return replace(self, model=model, parameters={**self.parameters, **extra})

    def start_values(self) -> dict[str, float]:
        """Fixed values, and for calibrated parameters their start (or range centre)."""
        return {n: s.start_value() for n, s in self.parameters.items()}

    @property
    def store(self) -> Store:
        return Store(self.folder / "runs")

    def test(self, name: str) -> TestDef:
        if name not in self.tests:
            raise StudyInvalid([Problem(str(self.file), "--test", f"no test named '{name}'"
                                        + did_you_mean(name, self.tests), ", ".join(self.tests))])
        return self.tests[name]

    def parameter_values(self, overrides: dict[str, float] | None = None) -> dict[str, float]:
        """Fixed values and range centres (geometric for log ranges), then the overrides."""
        values = {n: s.centre() for n, s in self.parameters.items()}
        defs = self.model.parameter_defs
        problems = []
        for name, value in (overrides or {}).items():
            if name not in defs:
                problems.append(Problem("--set", name, "not a parameter of this model" + did_you_mean(name, defs),
                                        ", ".join(defs)))
            elif not defs[name].admits(value):
                problems.append(Problem("--set", name, f"{value!r} is outside physical bounds",
                                        defs[name].bounds_text()))
            else:
                values[name] = value
        if problems:
            raise StudyInvalid(problems)
        return values

    def spec(self, test_name: str, overrides: dict[str, float] | None = None, seed: int = 1) -> RunSpec:
        test = self.test(test_name)
        return RunSpec.make(
            solver=test.solver, geometry=test.geometry,
            contact_law=self.model.contact_law, effects=self.model.effects, material=self.material,
            wall=self.wall, parameters=self.parameter_values(overrides), conditions=test.conditions, seed=seed)


class _Checker:
    """Collects problems for one file; every helper returns None on a problem."""

    def __init__(self, file: Path, folder: Path):
        self.file, self.folder = str(file), folder
        self.problems: list[Problem] = []

    def add(self, field_: str, message: str, allowed: str = "") -> None:
        self.problems.append(Problem(self.file, field_, message, allowed))

    def table(self, data: Any, where: str) -> dict | None:
        if not isinstance(data, dict):
            self.add(where, f"must be a table, got {type(data).__name__}")
            return None
        return data

    def keys(self, data: dict, where: str, allowed, required=()) -> None:
        allowed = list(allowed)
        for key in data:
            if key not in allowed:
                self.add(f"{where}.{key}" if where else key, "unknown key" + did_you_mean(key, allowed),
                         ", ".join(allowed))
        for key in required:
            if key not in data:
                self.add(f"{where}.{key}" if where else key, "required field is missing")

    def number(self, value: Any, where: str, bound: Bound | None = None, unit: str = "",
               integer: bool = False) -> float | None:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.add(where, f"must be a number, got {type(value).__name__} {value!r}",
                     bound.text(unit) if bound else "a finite number")
            return None
        if not math.isfinite(value):
            self.add(where, f"must be finite, got {value!r}", bound.text(unit) if bound else "a finite number")
            return None
        if integer and int(value) != value:
            self.add(where, f"must be a whole number, got {value!r}")
            return None
        if bound and not bound.admits(value):
            self.add(where, f"{value!r} is outside physical bounds", bound.text(unit))
            return None
        return int(value) if integer else float(value)

    def string(self, value: Any, where: str) -> str | None:
        if not isinstance(value, str):
            self.add(where, f"must be a string, got {type(value).__name__} {value!r}")
            return None
        return value

    def choice(self, value: Any, where: str, choices) -> str | None:
        text = self.string(value, where)
        if text is None:
            return None
        if text not in choices:
            self.add(where, f"unknown value '{text}'" + did_you_mean(text, choices), ", ".join(choices))
            return None
        return text

    def inside(self, relative: str, where: str) -> Path | None:
        """A data file path, resolved inside the study folder (no escaping with .. or links)."""
        path = (self.folder / relative).resolve()
        root = self.folder.resolve()
        if path != root and root not in path.parents:
            self.add(where, f"'{relative}' points outside the study folder", "a path inside the study folder")
            return None
        return path


def _parameter_bound(p: ParameterDef) -> Bound:
    return Bound(p.lower, p.upper, p.lower_open, p.upper_open)


def _material(ck: _Checker, data: Any, where: str, particle: bool) -> dict | None:
    table = ck.table(data, where)
    if table is None:
        return None
    allowed = [k for k in MATERIAL_FIELDS if particle or k != "particle_radius_m"]
    ck.keys(table, where, allowed + (["sieve"] if particle else []), required=("density_kg_m3", "poisson_ratio") +
            (("particle_radius_m",) if particle else ()))
    out = {}
    if particle and "sieve" in table:
        sieve = _sieve(ck, table["sieve"], f"{where}.sieve")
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


def _sieve(ck: _Checker, data: Any, where: str) -> dict | None:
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


def _read_curve(ck: _Checker, path: Path, x: str, y: str, where: str) -> tuple | None:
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


def _measurements(ck: _Checker, data: Any, where: str, geometry) -> dict:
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
            curve = _read_curve(ck, path, x, y, f"{at}.file")
            if curve:
                out[name] = CurveMeasurement(name, path, x, y, *curve, std=curve_std)
        else:
            ck.keys(entry, at, ("value", "std", "n"), required=("value", "std", "n"))
            value = ck.number(entry.get("value", 0.0), f"{at}.value")
            std = ck.number(entry.get("std", 0.0), f"{at}.std", Bound(0.0))
            n = ck.number(entry.get("n", 1), f"{at}.n", Bound(1.0), integer=True)
            if None not in (value, std, n) and all(k in entry for k in ("value", "std", "n")):
                out[name] = ScalarMeasurement(name, value, std, n)
    return out


def _tests(ck: _Checker, data: Any, model: Model | None) -> dict[str, TestDef]:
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
        if solver not in geometry.solvers:
            ck.add(f"{where}.solver", f"geometry '{geometry_name}' is not available on '{solver}'",
                   ", ".join(geometry.solvers))
            continue
        if model is not None:
            if solver not in CONTACT_LAWS[model.contact_law].solvers:
                ck.add(f"{where}.solver", f"contact law '{model.contact_law}' is not available on '{solver}'",
                       ", ".join(CONTACT_LAWS[model.contact_law].solvers))
            for field_, message, allowed in model_problems(model, name, geometry_name, solver):
                ck.add(field_, message, allowed)
        conditions = geometry.defaults()
        given = ck.table(table.get("conditions", {}), f"{where}.conditions") or {}
        known = {c.name: c for c in geometry.conditions}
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
        measurements = _measurements(ck, table.get("measurements", {}), f"{where}.measurements", geometry)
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
        if solver not in EFFECTS[effect].solvers and not moot:
            out.append(("model.effects", f"effect '{effect}' is not available on '{solver}' (test '{test}')",
                        ", ".join(EFFECTS[effect].solvers)))
        if effect in geometry.unsupported_effects:
            out.append(("model.effects", f"geometry '{geometry_name}' (test '{test}') cannot represent effect "
                        f"'{effect}': run it in a study without that effect", ""))
    if solver == "yade" and {"cohesion", "bonds"} <= set(model.effects):
        out.append(("model.effects", "on YADE, cohesion and bonds both use CohFrictMat's cohesion: switch on one", ""))
    for effect in geometry.required_effects:
        if effect not in model.effects:
            out.append(("model.effects", f"geometry '{geometry_name}' (test '{test}') needs effect '{effect}'", ""))
    return out


def _model(ck: _Checker, data: Any) -> Model | None:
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


def _parameters(ck: _Checker, data: Any, model: Model | None) -> dict[str, ParameterSetting]:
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
        bound = _parameter_bound(p)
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


def load(path: str | Path, folder: Path | None = None, output_dir: Path | None = None) -> Study:
    """Load and validate a study folder (or its study.toml). Raises StudyInvalid listing every problem.
    `folder` overrides the study folder (data files, store) for an archived version's study.toml.
    A study file with another name (STUDY/surrogate.toml) shares the folder's data and run store and keeps
    its outputs in STUDY/<its name>/ (a second calibration method on the same runs)."""
    path = Path(path)
    file = path if path.suffix == ".toml" else path / STUDY_FILE
    folder = folder or (path.parent if path.suffix == ".toml" else path)
    source = None
    if file.name != STUDY_FILE and output_dir is None:
        source, output_dir = file, folder / file.stem
    ck = _Checker(file, folder)
    if file.exists() and not file.is_file():
        raise StudyInvalid([Problem(str(file), "(file)", "not a regular file (a folder, a pipe or a device)",
                                    "a folder holding study.toml, or the study.toml file")])
    try:
        data = tomllib.loads(file.read_text())
    except FileNotFoundError:
        raise StudyInvalid([Problem(str(file), "(file)", "no study file here", "a folder holding study.toml")])
    except RecursionError:
        raise StudyInvalid([Problem(str(file), "(syntax)", "tables or arrays nested too deeply to read",
                                    "a study file nested a few levels, as the examples")])
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyInvalid([Problem(str(file), "(file)", f"cannot read: {exc}")])
    except tomllib.TOMLDecodeError as exc:
        raise StudyInvalid([Problem(str(file), "(syntax)", f"not valid TOML: {exc}")])
    ck.keys(data, "", TOP_LEVEL, required=("material", "model", "tests"))
    meta = ck.table(data.get("study", {}), "study") or {}
    ck.keys(meta, "study", ("name", "description"))
    name = ck.string(meta.get("name", folder.resolve().name), "study.name") or folder.resolve().name
    description = ck.string(meta.get("description", ""), "study.description") or ""
    material = _material(ck, data.get("material", {}), "material", particle=True) if "material" in data else None
    wall = _material(ck, data["wall"], "wall", particle=False) if "wall" in data else dict(STEEL)
    model = _model(ck, data.get("model", {})) if "model" in data else None
    parameters = _parameters(ck, data.get("parameters", {}), model)
    tests = _tests(ck, data.get("tests"), model)
    if material and "sieve" in material and model and "size_distribution" not in model.effects:
        ck.add("material.sieve", "a sieve table needs the size_distribution effect in model.effects")
    calibration = _calibration(ck, data["calibration"], parameters, tests) if "calibration" in data else None
    _template_overrides(ck, folder)
    if ck.problems:
        raise StudyInvalid(ck.problems)
    study = Study(folder, name, description, material, wall, model, parameters, tests, calibration,
                  output_dir=output_dir, source=source)
    _resource_guard(study, ck)
    if ck.problems:  # before the dry render: a huge specimen would take minutes to build even in memory
        raise StudyInvalid(ck.problems)
    _dry_render(study, ck)
    if ck.problems:
        raise StudyInvalid(ck.problems)
    return study


def _template_overrides(ck: _Checker, folder: Path) -> None:
    """Template overrides are the study's own files: a link that leads out of the study folder is refused."""
    templates = folder / "templates"
    if not templates.is_dir():
        return
    root = folder.resolve()
    for path in sorted(templates.rglob("*")):
        if root not in path.resolve().parents:
            ck.add(f"templates/{path.relative_to(templates)}", "points outside the study folder",
                   "template files inside the study folder")


ALLOW_LARGE = "DEMCAL_ALLOW_LARGE"  # set by `demcal --allow-large`: a big run is the user's explicit choice
MEMORY_SHARE = 0.5  # a run may take at most this share of the machine's memory without --allow-large


def machine_memory_B() -> float:
    return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def _resource_guard(study: Study, ck: _Checker) -> None:
    """Estimate each test's particles and memory from its conditions (at the largest radius spread nothing
    changes much: the mean radius decides) and refuse what this machine cannot hold."""
    if os.environ.get(ALLOW_LARGE):
        return
    from .geometries import GEOMETRIES
    from .solvers import SOLVERS
    limit = MEMORY_SHARE * machine_memory_B()
    for name, test in study.tests.items():
        spec = study.spec(name)
        particles = GEOMETRIES[test.geometry].particle_estimate(spec)
        if particles is None:
            continue
        memory = particles * SOLVERS[test.solver].memory_per_particle_B
        if memory > limit:
            ck.add(f"tests ({name}).conditions",
                   f"about {particles:.3g} particles, about {memory / 1e9:.3g} GB of memory: more than "
                   f"{MEMORY_SHARE:.0%} of this machine's {machine_memory_B() / 1e9:.3g} GB",
                   "a smaller or coarser specimen (fewer particles, a larger particle_radius_m); or "
                   "`demcal --allow-large ...` to run it anyway")


def _dry_render(study: Study, ck: _Checker) -> None:
    """Render every test once in memory at the range centres: catches impossible geometries early."""
    from .runs.runner import render_files
    for name in study.tests:
        try:
            render_files(study.spec(name), study.folder)
        except (ResponseError, NotANumber, TypeError) as exc:
            ck.add(f"tests ({name}).conditions", f"cannot build the test: {exc}")
        except Exception as exc:  # a broken template override is still the study's problem
            ck.add(f"tests ({name})", f"cannot render the input: {exc.__class__.__name__}: {exc}")


def _sub(ck: _Checker, table: dict, key: str, defaults: dict, rules: dict) -> dict:
    """A sub-table of [calibration] with defaults; rules: key -> (kind, arg)."""
    given = ck.table(table.get(key, {}), f"calibration.{key}") or {}
    ck.keys(given, f"calibration.{key}", defaults)
    out = dict(defaults)
    for name, value in given.items():
        if name not in rules:
            continue
        kind, arg = rules[name]
        at = f"calibration.{key}.{name}"
        if kind == "choice":
            checked = ck.choice(value, at, arg)
        elif kind == "string":
            checked = ck.string(value, at)
        else:
            checked = ck.number(value, at, arg, integer=(kind == "int"))
        if checked is not None:
            out[name] = checked
    return out


def _calibration(ck: _Checker, data: Any, parameters: dict, tests: dict) -> CalibrationConfig | None:
    table = ck.table(data, "calibration")
    if table is None:
        return None
    base = CalibrationConfig()
    ck.keys(table, "calibration", ("method", "targets", "factors", "replicates", "verify_replicates", "workers",
                                   "screening", "ascent", "rsm", "least_squares", "optuna", "surrogate",
                                   "max_failed_fraction"),
            required=("targets",))
    method = ck.choice(table.get("method", "doe"), "calibration.method", CALIBRATION_METHODS) or "doe"
    targets = []
    raw_targets = table.get("targets", [])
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
                   if isinstance(v, ScalarMeasurement) or method == "optuna"]  # optuna also fits whole curves
        if observable in tests[test].measurements and observable not in scalars:
            ck.add(at, f"'{text}' is a measured curve; method '{method}' fits scalars only",
                   "method = \"optuna\" fits whole curves; or target a scalar of the test")
            continue
        if observable not in scalars:
            ck.add(at, f"test '{test}' has no scalar measurement '{observable}'" + did_you_mean(observable, scalars),
                   ", ".join(f"{test}.{m}" for m in scalars) or "add a measurement to the test first")
            continue
        targets.append((test, observable))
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
    alpha = Bound(0.0, 0.5, lower_open=True)
    screening = _sub(ck, table, "screening", base.screening, {
        "design": ("choice", SCREENING_DESIGNS), "runs": ("int", Bound(0.0, 1000.0)),
        "centre": ("int", Bound(0.0, 50.0)), "alpha": ("number", alpha), "generators": ("string", None)})
    ascent = _sub(ck, table, "ascent", base.ascent, {
        "step": ("number", Bound(0.0, 5.0, lower_open=True)), "max_steps": ("int", Bound(1.0, 50.0))})
    rsm = _sub(ck, table, "rsm", base.rsm, {
        "design": ("choice", RSM_DESIGNS), "face": ("choice", CCD_FACES), "centre": ("int", Bound(1.0, 50.0)),
        "alpha": ("number", alpha), "model": ("choice", ("linear", "interaction", "quadratic"))})
    least = _sub(ck, table, "least_squares", base.least_squares, {
        "step": ("number", Bound(0.01, 1.0)), "trust": ("number", Bound(0.02, 2.0)),
        "max_iterations": ("int", Bound(1.0, 100.0)), "tolerance_z": ("number", Bound(0.0, 10.0, lower_open=True)),
        "max_runs": ("int", Bound(1.0, 1e6))})
    optuna_cfg = _sub(ck, table, "optuna", base.optuna, {
        "sampler": ("choice", OPTUNA_SAMPLERS), "seed": ("int", Bound(0.0, 2.0**31)),
        "trials": ("int", Bound(1.0, 1e6)), "storage": ("string", None),
        "curve_objective": ("choice", ("rmse", "thesis")), "w1": ("number", Bound(0.0)), "w2": ("number", Bound(0.0)),
        "tolerance_z": ("number", Bound(0.0, 10.0, lower_open=True)), "max_runs": ("int", Bound(1.0, 1e7)),
        "patience": ("int", Bound(0.0, 1e6)), "seed_trials": ("int", Bound(0.0, 1e5))})
    surrogate_cfg = _sub(ck, table, "surrogate", base.surrogate, {
        "design": ("choice", ("latin_hypercube", "sobol", "central_composite", "store")),
        "samples": ("int", Bound(4.0, 1e5)), "centre": ("int", Bound(0.0, 50.0)), "seed": ("int", Bound(0.0, 2.0**31)),
        "iterations": ("int", Bound(1.0, 100.0)), "tolerance_z": ("number", Bound(0.0, 10.0, lower_open=True))})
    ints = {}
    for key, low in (("replicates", 1.0), ("verify_replicates", 1.0), ("workers", 0.0)):
        ints[key] = ck.number(table.get(key, getattr(base, key)), f"calibration.{key}", Bound(low, 1000.0),
                              integer=True)
    failed = ck.number(table.get("max_failed_fraction", base.max_failed_fraction), "calibration.max_failed_fraction",
                       Bound(0.0, 1.0))
    return CalibrationConfig(method, tuple(targets), tuple(factors), ints["replicates"] or 1,
                             ints["verify_replicates"] or 1, ints["workers"] or 0, screening, ascent, rsm,
                             failed if failed is not None else base.max_failed_fraction, least, optuna_cfg,
                             surrogate_cfg)
