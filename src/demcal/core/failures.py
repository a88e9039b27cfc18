"""Failures are values (as in AiiDA's exit codes): a stable number, a name and a message."""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Reason(IntEnum):
    """Stable reason codes. Never renumber; add new ones at the end of their hundred."""

    SOLVER_NOT_FOUND = 100
    NONZERO_EXIT = 110
    SOLVER_ERROR = 120  # an error line in the solver's log
    TIMEOUT = 130
    INTERRUPTED = 140  # stopped by the user (Ctrl-C)
    OUTPUT_FLOOD = 150  # killed: the solver's output grew past DEMCAL_MAX_OUTPUT_MB
    MISSING_OUTPUT = 200
    PARSE_ERROR = 210
    NON_FINITE_RESPONSE = 220
    NO_RESPONSE = 230  # output present but the observable cannot be extracted
    LOST_PARTICLES = 300
    NOT_SETTLED = 310  # the settling loop hit its time limit
    RENDER_ERROR = 400


@dataclass(frozen=True)
class Failure:
    reason: Reason
    message: str
    log_tail: str = ""

    def to_json(self) -> dict:
        return {"code": int(self.reason), "reason": self.reason.name.lower(), "message": self.message,
                "log_tail": self.log_tail}

    @classmethod
    def from_json(cls, data: dict) -> "Failure":
        return cls(Reason(data["code"]), data["message"], data.get("log_tail", ""))

    def __str__(self) -> str:
        return f"{self.reason.name.lower()} ({int(self.reason)}): {self.message}"
