"""The checker: collects every problem of one file (file, field, message, what is allowed)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ..errors import Problem, did_you_mean
from .definitions import Bound


class Checker:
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



def parse_subtable(ck: Checker, table: dict, key: str, settings: dict) -> dict:
    """A sub-table of [calibration] with defaults; settings: key -> Setting (study/methods.py)."""
    given = ck.table(table.get(key, {}), f"calibration.{key}") or {}
    ck.keys(given, f"calibration.{key}", settings)
    out = {name: s.default for name, s in settings.items()}
    for name, value in given.items():
        if name not in settings:
            continue
        s, at = settings[name], f"calibration.{key}.{name}"
        if s.kind == "choice":
            checked = ck.choice(value, at, s.allowed)
        elif s.kind == "string":
            checked = ck.string(value, at)
        else:
            checked = ck.number(value, at, s.allowed, integer=(s.kind == "int"))
        if checked is not None:
            out[name] = checked
    return out
