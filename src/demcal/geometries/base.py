"""The geometry contract: what a standard laboratory test needs and what it yields.

A geometry names the conditions it accepts (each with unit, default and
bounds: every procedural choice is a condition recorded in the run specification, never a hidden
constant), the effects it needs, the observables it reports, and turns a solver's raw output into
responses: scalars and curves.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Mapping

from ..core.curve import Curve
from ..core.raw import RawOutput


@dataclass(frozen=True)
class Condition:
    name: str
    unit: str
    default: Any
    description: str
    lower: float = -math.inf
    upper: float = math.inf
    integer: bool = False
    choices: tuple[str, ...] = ()  # a choice condition selects a template branch, never a value

    def check(self, value: Any) -> str | None:
        """Return a problem text, or None when value is allowed."""
        if self.choices:
            if value not in self.choices:
                return f"must be one of {', '.join(self.choices)}, got {value!r}"
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"must be a number ({self.unit}), got {type(value).__name__} {value!r}"
        if not math.isfinite(value):
            return f"must be finite, got {value!r}"
        if self.integer and int(value) != value:
            return f"must be a whole number, got {value!r}"
        if not (self.lower <= value <= self.upper):
            return f"must be within [{self.lower:g}, {self.upper:g}] {self.unit}, got {value!r}"
        return None

    def allowed_text(self) -> str:
        if self.choices:
            return ", ".join(self.choices)
        return f"[{self.lower:g}, {self.upper:g}] {self.unit}"


@dataclass(frozen=True)
class Observable:
    name: str
    unit: str
    description: str
    curve: bool = False


@dataclass(frozen=True)
class FinalState:
    """The file a run of this geometry leaves with its final particles, and what a picture colours them by
    (height_mm, broken_bonds or displacement_mm): the report renders it, ParaView opens it."""
    file: str
    colour_by: str
    caption: str


# conditions every geometry takes; opt-in: absent from a test's conditions (and its run's files) unless set
COMMON_CONDITIONS = (
    Condition("snapshots", "steps", 0, "write the particles every N solver steps for ParaView "
              "(RUN/snapshots.pvd, a time series of snapshot_STEP.vtk; 0: none)", lower=0, integer=True),
)

DENSE_PACKING = 0.64  # solid fraction of a random dense packing of spheres


class Geometry(ABC):
    """One standard test. Subclasses are registered with @register and hold no state."""

    name: str = ""
    description: str = ""
    required_effects: tuple[str, ...] = ()
    single_particle: bool = False  # no particle-particle contacts: between-particle effects are moot
    unsupported_effects: tuple[str, ...] = ()  # effects its templates cannot represent (a study error)
    timestep_condition: str | None = None  # the condition a failure handler may lower (halve the time step)
    moot_effects: tuple[str, ...] = ()  # effects that cannot change its responses (accepted, ignored)
    # effect -> observables it changes, declared from the test's physics (not measured); the diagnosis uses it
    # to name a test that would tell two effects apart
    reveals: Mapping[str, tuple[str, ...]] = {}
    conditions: tuple[Condition, ...] = ()
    observables: tuple[Observable, ...] = ()
    tiny_conditions: Mapping[str, Any] = {}  # the documented test-suite size
    # what `demcal init` puts in a new study: the measurements a laboratory reports first from this test
    # (default: its first scalar observable) and the parameters they calibrate (default: the contact
    # law's first)
    first_measurements: tuple[str, ...] = ()
    first_calibrated: tuple[str, ...] = ()
    final_state: FinalState | None = None  # what the report renders in 3-D (None: nothing worth a picture)

    def is_moot(self, effect: str) -> bool:
        """True when switching `effect` on cannot change this test's responses."""
        from ..model import EFFECTS
        return effect in self.moot_effects or (self.single_particle and EFFECTS[effect].between_particles_only)

    def condition(self, name: str) -> Condition:
        return self.accepted_conditions()[name]

    def accepted_conditions(self) -> dict[str, Condition]:
        """Every condition a study may set for this geometry: its own and the common ones."""
        return {c.name: c for c in self.conditions + COMMON_CONDITIONS}

    def defaults(self) -> dict[str, Any]:
        return {c.name: c.default for c in self.conditions}

    def template_name(self, solver: str) -> str:
        return f"{self.name}.j2"

    def observable_names(self) -> list[str]:
        return [o.name for o in self.observables]

    @abstractmethod
    def context(self, spec) -> dict[str, Any]:
        """Derived quantities the template needs (time step, domain size, record interval...)."""

    def specimen_volume_m3(self, spec) -> float | None:
        """The packed specimen's volume, for geometries whose particle count follows from their size."""
        return None

    def particle_estimate(self, spec) -> float | None:
        """About how many particles a run holds (the resource guard's input; None: a handful)."""
        if "particle_count" in spec.conds:
            return float(spec.conds["particle_count"])
        volume = self.specimen_volume_m3(spec)
        if volume is None:
            return None
        r = spec.mat["particle_radius_m"]
        return DENSE_PACKING * volume / (4.0 / 3.0 * math.pi * r**3)

    def extra_files(self, spec, ctx: Mapping[str, Any]) -> dict[str, str]:
        """Files besides the deck (meshes). Default: none."""
        return {}

    def warnings(self, responses: Mapping[str, Any]) -> list[str]:
        """Warnings about a completed run's quality (e.g. a poor quasi-static check)."""
        return []

    @abstractmethod
    def responses(self, raw: RawOutput, spec) -> dict[str, float | Curve]:
        """Observables from the run's RawOutput (the adapter's reading of its solver's files, core/raw.py).
        May raise ResponseError with a reason."""


class ConditionsView:
    """A run specification seen with some conditions replaced (for geometries that derive one test
    from another: tension from compression, shear from bending)."""

    def __init__(self, spec, **conditions):
        self._spec = spec
        self.conds = {**spec.conds, **conditions}

    def __getattr__(self, name):
        return getattr(self._spec, name)


class ResponseError(Exception):
    """The output exists but the response cannot be extracted (e.g. no heap formed)."""

    def __init__(self, reason: str, message: str):
        self.reason = reason
        super().__init__(message)


GEOMETRIES: dict[str, Geometry] = {}


def register(cls: type[Geometry]) -> type[Geometry]:
    GEOMETRIES[cls.name] = cls()
    return cls
