"""A run's result: its key, spec, responses (scalars and curves) or failure, and how it was reached."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .curve import Curve
from .failures import Failure
from .spec import RunSpec


def responses_to_json(responses: dict[str, Any]) -> dict[str, Any]:
    return {k: (v.to_json() if isinstance(v, Curve) else v) for k, v in responses.items()}


def responses_from_json(data: dict[str, Any]) -> dict[str, Any]:
    return {k: (Curve.from_json(v) if isinstance(v, dict) and v.get("curve") else v)
            for k, v in data.items()}


@dataclass
class RunResult:
    key: str
    spec: RunSpec
    solver_version: str
    responses: dict[str, Any] = field(default_factory=dict)
    failure: Failure | None = None
    cached: bool = False
    wall_time_s: float = 0.0
    run_dir: Path | None = None
    warnings: list[str] = field(default_factory=list)
    previous_failures: list[dict] = field(default_factory=list)
    corrections: list[dict] = field(default_factory=list)  # failure handlers that led to this run
    corrected_by: str | None = None  # a failed run: the key of the corrected run that worked

    @property
    def ok(self) -> bool:
        return self.failure is None

    def scalars(self) -> dict[str, float]:
        return {k: v for k, v in self.responses.items() if not isinstance(v, Curve)}

    def to_json(self) -> dict[str, Any]:
        return {
            "key": self.key, "ok": self.ok, "solver_version": self.solver_version,
            "spec": self.spec.to_json(), "responses": responses_to_json(self.responses),
            "failure": self.failure.to_json() if self.failure else None,
            "wall_time_s": self.wall_time_s, "warnings": self.warnings,
            "previous_failures": self.previous_failures, "corrections": self.corrections,
            "corrected_by": self.corrected_by,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any], run_dir: Path) -> "RunResult":
        return cls(
            key=data["key"], spec=RunSpec.from_json(data["spec"]), solver_version=data["solver_version"],
            responses=responses_from_json(data["responses"]),
            failure=Failure.from_json(data["failure"]) if data.get("failure") else None,
            wall_time_s=data.get("wall_time_s", 0.0), run_dir=run_dir,
            warnings=data.get("warnings", []), previous_failures=data.get("previous_failures", []),
            corrections=data.get("corrections", []), corrected_by=data.get("corrected_by"),
        )
