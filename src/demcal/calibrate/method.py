"""The contract of a calibration method (`[calibration] method = ...`), as Optuna's samplers have one.

A method's settings are declared at the study floor (study/methods.py: its entry, named by `settings`);
its engine is listed once in calibrate/registry.py. A method is constructed from a validated study (and
how many solver runs may run at once), reads its own sub-table of [calibration] (named after it, `cfg`), writes
its tables to STUDY/calibration/ (of the current model version), and `run(until)` returns a summary with
at least: `parameters` (every parameter's value), `calibrated` (the calibrated ones), `verification`
(per target: measured, simulated, z, within_uncertainty) when until == "verify", `runs` (per stage:
runs, started, failed), `notes`, and for the iterative methods `stopped` (which stopping rule ended it).
summary.json holds the same.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

from ..study import Study
from ..study.methods import MethodSettings


@dataclass
class CalibrationMethod(ABC):
    study: Study
    workers: int | None = None
    quiet: bool = False
    notes: list[str] = field(default_factory=list)
    settings: ClassVar[MethodSettings]  # what it reads from [calibration] (study/methods.py)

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
    def describe(summary: dict) -> list[str]:
        """The summary's method-specific lines for a terminal (the verification and runs follow)."""


def value_lines(summary: dict) -> list[str]:
    """One line per calibrated parameter, as every method's terminal summary shows them."""
    return [f"    {name:32s} {value:12.5g}" for name, value in summary["calibrated"].items()]
