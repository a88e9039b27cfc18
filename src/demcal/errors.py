"""Errors a user sees. Validation problems are collected, never raised one at a time."""
from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Iterable


def printable(text: object) -> str:
    """Text with every control character escaped (a newline as \\n, ESC as \\x1b): an echoed key or
    value can neither split the one-line `FILE: FIELD: message` format nor drive the terminal."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in str(text))


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a study: where (file, field), what, and what is allowed."""

    file: str
    field: str
    message: str
    allowed: str = ""

    def __str__(self) -> str:
        text = f"{printable(self.file)}: {printable(self.field)}: {printable(self.message)}"
        if self.allowed:
            text += f" (allowed: {printable(self.allowed)})"
        return text


class StudyInvalid(Exception):
    """The study has problems; nothing was run or written."""

    def __init__(self, problems: Iterable[Problem]):
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


class DemcalError(Exception):
    """An error in using demcal that is not a study-file problem (bad CLI value, missing solver)."""


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ""
