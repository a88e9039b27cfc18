"""The study's typed model: material, parameters, measurements, tests, the calibration table, Study."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..core.spec import RunSpec
from ..errors import Problem, StudyInvalid, did_you_mean
from ..model import EFFECTS, Model
from ..runs.store import Store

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
    placeholder: bool = False  # written by `demcal init`: no measurement yet (value and std are nan)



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
    """[calibration]: the method, its targets and factors, the batch settings, every method's sub-tables."""

    method: str = "doe"  # an entry of study/methods.py: doe (the papers' chain), least_squares, optuna, surrogate
    targets: tuple[tuple[str, str], ...] = ()  # (test, observable) with scalar measurements
    factors: tuple[str, ...] = ()  # calibrated parameters to screen (default: all with a range)
    replicates: int = 1  # seeds per design point
    verify_replicates: int = 3
    workers: int = 0  # 0 = one per core
    max_failed_fraction: float = 0.5  # more failed runs than this in one batch stop the calibration
    tables: dict = field(default_factory=dict)  # sub-table of [calibration] -> its settings (study/methods.py)

    def table(self, key: str) -> dict:
        """The settings of one sub-table ("screening", "least_squares", ...), defaults filled in."""
        return self.tables[key]


# the value `demcal init` writes where a measurement belongs: validate warns, calibrate and compare refuse
PLACEHOLDER = "placeholder"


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

    def placeholders(self) -> list[str]:
        """The measurements still to be made ("test.observable"), as `demcal init` left them."""
        return [f"{t.name}.{name}" for t in self.tests.values() for name, m in t.measurements.items()
                if getattr(m, "placeholder", False)]

    def require_measurements(self) -> None:
        """Refuse to compare a model with measurements that are placeholders still."""
        if self.placeholders():
            raise StudyInvalid([Problem(str(self.file), f"tests.{p.replace('.', '.measurements.', 1)}",
                                        "placeholder: replace it with your measurement before calibrating or "
                                        "comparing", "{ value = <your mean>, std = <its standard deviation>, "
                                        "n = <specimens> }") for p in self.placeholders()])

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
