"""The contract of a calibration method (`[calibration] method = ...`), as Optuna's samplers have one.

A method's settings are declared at the study floor (study/methods.py: its entry, named by `settings`);
its engine is listed once in calibrate/registry.py. A method is constructed from a validated study (and
how many solver runs may run at once), reads its own sub-table of [calibration] (named after it, `cfg`), writes
its tables to STUDY/calibration/ (of the current model version), and `run(until)` returns a summary with
at least the fields of CalibrationSummary: `parameters` (every parameter's value) and `calibrated` (the
calibrated ones) once it has chosen a point, `verification` (per target: measured, simulated, z,
within_uncertainty) when until == "verify", `runs` (per stage: runs, started, failed), `notes`; its own
fields are declared by its `summary_type`, a CalibrationSummary of its own (for the iterative methods
`stopped`: which stopping rule ended it). summary.json holds the same.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

from ..core.record import Record, optional_field
from ..study import Study
from ..study.methods import MethodSettings


@dataclass(frozen=True, repr=False)
class Verified(Record):
    """One target at the chosen point, on seeds the calibration did not use."""
    measured: float  # in the target's unit (NaN for a curve)
    measured_std: float
    simulated: float | None  # the mean over the replicates (a curve: its objective)
    simulated_std: float | None  # None where the method has no seed scatter for it
    replicates: int
    relative_error: float | None
    z: float | None
    within_uncertainty: bool
    curve_objective: str | None = optional_field()  # a curve target: rmse or thesis


@dataclass(frozen=True, repr=False)
class CalibrationSummary(Record):
    """What every method's summary has (module text)."""
    KIND: ClassVar[str] = "calibration"
    ROWS: ClassVar[str] = "calibrated"
    study: str
    targets: list[str]  # "test.observable"
    factors: list[str]  # the calibrated parameters
    runs: dict[str, dict]  # per stage: runs, started, failed (the DoE chain: and points)
    notes: list[str]
    parameters: dict[str, float] | None = optional_field()  # every parameter, once a point is chosen
    calibrated: dict[str, float] | None = optional_field()
    verification: dict[str, Verified] | None = optional_field()  # until = "verify"


@dataclass
class CalibrationMethod(ABC):
    study: Study
    workers: int | None = None
    quiet: bool = False
    notes: list[str] = field(default_factory=list)
    settings: ClassVar[MethodSettings]  # what it reads from [calibration] (study/methods.py)
    summary_type: ClassVar[type[CalibrationSummary]]  # the fields of its summary
    # files of calibration/ (fnmatch patterns) it keeps across calibrations, resumable state, not tables
    state_files: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self):
        self.config = self.study.calibration
        # a method with one sub-table of [calibration] names it after itself: read into self.cfg
        name = self.settings.name
        self.cfg = self.config.table(name) if name in self.settings.tables else {}
        self.out = self.study.outputs / "calibration"

    @abstractmethod
    def run(self, until: str = "verify") -> dict:
        """Calibrate; stop after stage `until` where the method has stages."""

    @staticmethod
    @abstractmethod
    def describe(summary: CalibrationSummary) -> list[str]:
        """The summary's method-specific lines for a terminal (the verification and runs follow)."""


def value_lines(summary: CalibrationSummary) -> list[str]:
    """One line per calibrated parameter, as every method's terminal summary shows them."""
    return [f"    {name:32s} {value:12.5g}" for name, value in (summary.calibrated or {}).items()]
