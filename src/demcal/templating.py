"""Jinja environments for solver templates: study overrides first, then demcal's own.

Values reach a deck only as checked numbers: the `num` filter formats a finite number at repr
precision and refuses anything else, and every `{{ }}` that prints a number goes through the same
check (finalize), so forgetting the filter cannot let a NaN or a string through.
"""
from __future__ import annotations

import numbers
from pathlib import Path

import jinja2
from jinja2.sandbox import SandboxedEnvironment

from .numbers import format_number


def default_template_root() -> Path:
    """demcal's own templates: inside the package, in a checkout and in a built wheel alike."""
    return Path(__file__).resolve().parent / "templates"


def _finalize(value):
    if isinstance(value, numbers.Number) and not isinstance(value, bool):
        return format_number(value)
    if isinstance(value, (str, jinja2.runtime.Undefined)):
        return value
    raise TypeError(f"template printed a {type(value).__name__}; only numbers and names may be printed")


def search_path(solver: str, study_dir: Path | None) -> list[Path]:
    paths = []
    if study_dir is not None and (study_dir / "templates" / solver).is_dir():
        paths.append(study_dir / "templates" / solver)
    paths.append(default_template_root() / solver)
    return paths


def environment(solver: str, study_dir: Path | None) -> jinja2.Environment:
    # sandboxed: a study's own template is data and must not reach Python (no `__globals__`, no
    # attribute of a function or module); a LIGGGHTS deck can still hold `shell`, and a YADE script
    # is Python the solver runs: `validate`, `render` and `run` name the overrides for that reason
    env = SandboxedEnvironment(
        loader=jinja2.FileSystemLoader([str(p) for p in search_path(solver, study_dir)]),
        undefined=jinja2.StrictUndefined, autoescape=False, keep_trailing_newline=True,
        trim_blocks=True, lstrip_blocks=True, finalize=_finalize,
    )
    env.filters["num"] = format_number
    return env


def overrides(solver: str, study_dir: Path | None) -> list[str]:
    """The study's own templates for a solver (each replaces demcal's of the same name, or adds one)."""
    if study_dir is None or not (study_dir / "templates" / solver).is_dir():
        return []
    root = study_dir / "templates" / solver
    return sorted(str(path.relative_to(root)) for path in root.rglob("*.j2"))
