"""What every command shares: option parsers, exit codes, small printers."""
from __future__ import annotations

import math
import sys
from pathlib import Path

from ..errors import DemcalError, Problem, StudyInvalid, printable
from ..numbers import NotANumber, parse_number

EXIT_OK, EXIT_RUN_FAILED, EXIT_INVALID = 0, 1, 2


def overrides(pairs: list[str], option: str = "--set") -> dict[str, float]:
    out, problems = {}, []
    for pair in pairs or []:
        name, sep, text = pair.partition("=")
        if not sep or not name.strip():
            problems.append(Problem(option, pair, "expected name=value", "name=number"))
            continue
        try:
            out[name.strip()] = parse_number(text, name.strip())
        except NotANumber as exc:
            problems.append(Problem(option, name.strip(), str(exc), "a finite number"))
    if problems:
        raise StudyInvalid(problems)
    return out


def regular_file(text: str, option: str) -> Path:
    """A data file named on the command line: it must exist and be a regular file (reading a pipe or a
    device would block, a folder cannot be read)."""
    path = Path(text)
    if not path.exists():
        raise DemcalError(f"{option} {printable(path)}: not found")
    if not path.is_file():
        raise DemcalError(f"{option} {printable(path)}: not a regular file (a folder, a pipe or a device)")
    return path


def positive_seconds(value: float | None) -> float | None:
    """--timeout: a finite number of seconds above zero (or absent: the test's own)."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise DemcalError(f"--timeout {value!r}: must be a finite number of seconds above 0 "
                          "(leave it out for the test's timeout_s)")
    return value


def units_of(geometry) -> dict[str, str]:
    return {o.name: o.unit for o in geometry.observables}


def say_overrides(args) -> None:
    """A study's own templates go into the solver's input: say so before anything is read, run or trusted."""
    from ..solvers import SOLVERS
    from ..templating import overrides
    folder = study_folder(args)
    for solver in SOLVERS:
        names = overrides(solver, folder)
        if not names:
            continue
        listed = ", ".join(printable(f"templates/{solver}/{n}") for n in names)
        print(f"note: this study replaces or adds {solver} templates: {listed}; {SOLVERS[solver].override_risk}: "
              "read them before running a study from someone else", file=sys.stderr)


def fmt(v: float) -> str:
    return f"{v:.4g}" if v == v else "nan"


def study_folder(args) -> Path:
    path = Path(args.study)
    return path.parent if path.suffix == ".toml" else path
