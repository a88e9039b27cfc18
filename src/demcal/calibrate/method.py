"""The contract of a calibration method (`[calibration] method = ...`), as Optuna's samplers have one.

A method is constructed from a validated study (and how many solver runs may run at once), reads its
own sub-table of [calibration] (`config_key`), writes its tables to STUDY/calibration/ (of the current
model version), and `run(until)` returns a summary with at least: `parameters` (every parameter's
value), `calibrated` (the calibrated ones), `verification` (per target: measured, simulated, z,
within_uncertainty) when until == "verify", `runs` (per stage: runs, started, failed), `notes`, and
for the iterative methods `stopped` (which stopping rule ended it). summary.json holds the same.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

from ..study import Study


@dataclass
class CalibrationMethod(ABC):
    study: Study
    workers: int | None = None
    quiet: bool = False
    notes: list[str] = field(default_factory=list)
    config_key = ""  # the method's sub-table of [calibration]

    def __post_init__(self):
        self.config = self.study.calibration
        self.cfg = getattr(self.config, self.config_key) if self.config_key else {}
        self.out = self.study.outputs / "calibration"

    @abstractmethod
    def run(self, until: str = "verify") -> dict:
        """Calibrate; stop after stage `until` where the method has stages."""
