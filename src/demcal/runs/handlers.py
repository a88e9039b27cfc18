"""Failure handlers, in the style of custodian: each recognises one kind of failed run from its
failure reason (read from the solver's output by the adapter and the geometry) and proposes a bounded
correction; the corrected run goes through the store like any other, and the correction is recorded
in both runs' result.json (`corrected_by` on the failed one, `corrections` on the one that worked).
When no handler applies or the bound is reached, the failure stands, with its reason.

- HalveTimeStep: particles lost, a non-finite response (an explosion of kinetic energy ends as NaN)
  or an unstable integration -> halve the geometry's time-step condition (LIGGGHTS
  `timestep_rayleigh_fraction`, YADE `timestep_safety`), at most twice, never below its lower bound.
- LongerTimeout: a timeout -> run again with twice the time allowed, once.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

from ..core.failures import Reason
from ..core.result import RunResult
from ..core.spec import RunSpec
from ..geometries import GEOMETRIES

MAX_CORRECTIONS = 3  # per requested run, over all handlers


@dataclass(frozen=True)
class Correction:
    spec: RunSpec
    timeout_s: float
    change: str


class Handler(ABC):
    name: str = ""
    reasons: tuple[Reason, ...] = ()

    def applies(self, result: RunResult) -> bool:
        return result.failure is not None and result.failure.reason in self.reasons

    @abstractmethod
    def correct(self, spec: RunSpec, timeout_s: float, history: list[dict]) -> Correction | None:
        """A corrected run, or None when this handler has nothing left to try."""


class HalveTimeStep(Handler):
    name = "halve_time_step"
    reasons = (Reason.LOST_PARTICLES, Reason.NON_FINITE_RESPONSE, Reason.SOLVER_ERROR)
    max_halvings = 2

    def correct(self, spec, timeout_s, history):
        condition = GEOMETRIES[spec.geometry].timestep_condition
        if not condition or sum(1 for h in history if h["handler"] == self.name) >= self.max_halvings:
            return None
        conditions = spec.conds
        old = conditions[condition]
        new = old / 2.0
        if new < GEOMETRIES[spec.geometry].condition(condition).lower:
            return None
        conditions[condition] = new
        corrected = RunSpec.make(**{**spec.to_json(), "conditions": conditions})
        return Correction(corrected, timeout_s * 2.0, f"{condition} {old:g} -> {new:g} (timeout x2 for the "
                                                      "extra steps)")


class LongerTimeout(Handler):
    name = "longer_timeout"
    reasons = (Reason.TIMEOUT,)

    def correct(self, spec, timeout_s, history):
        if any(h["handler"] == self.name for h in history):
            return None
        return Correction(spec, timeout_s * 2.0, f"timeout {timeout_s:g} s -> {timeout_s * 2.0:g} s")


HANDLERS: list[Handler] = [HalveTimeStep(), LongerTimeout()]
