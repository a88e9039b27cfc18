"""The floors of demcal: a module may import from its own floor's units only as LAYERS allows, and from
the floors below it, never from a floor above. Written once, here (the README's layout draws it).

Each unit is a package or a top-level module of demcal. Units on one floor are siblings: they may not
import each other unless SIBLINGS lets them (calibration and diagnosis stand on the evaluation layer and
never import each other).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "demcal"

LAYERS = [
    ["core"],  # plain data types and file IO: imports nothing of demcal
    ["errors", "numbers", "params", "bonds", "cohesion", "responses"],
    ["model", "templating"],
    ["geometries"],
    ["solvers"],
    ["runs"],
    ["study"],
    ["evaluation"],
    ["calibrate", "diagnosis"],
    ["versions", "scaffold"],
    ["report"],
    ["results"],  # the written contract of each command's result, read by the faces below
    ["api"],  # the Python face: the library calls the command line makes, results as objects
    ["cli", "__main__", "__init__"],
]
SIBLINGS: set[tuple[str, str]] = set()  # (importer, imported) allowed on one floor; none today


def floor_of(unit: str) -> int:
    for i, units in enumerate(LAYERS):
        if unit in units:
            return i
    raise AssertionError(f"{unit} is on no floor of LAYERS: add it")


def unit_of(path: Path) -> str:
    rel = path.relative_to(SRC)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def imported_units(path: Path, text: str) -> set[str]:
    """The demcal units the module at `path` imports in `text` (relative or absolute, at module level or
    inside a function)."""
    package = list(path.relative_to(SRC).parent.parts)
    out = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)] if node.level > 1 else package
                target = base + (node.module.split(".") if node.module else [])
                if not target:  # `from . import x` at the top: x is the unit
                    out.update(alias.name for alias in node.names)
                else:
                    out.add(target[0])
            elif node.module and node.module.split(".")[0] == "demcal":
                parts = node.module.split(".")
                out.update([parts[1]] if len(parts) > 1 else (a.name for a in node.names))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "demcal" and len(parts) > 1:
                    out.add(parts[1])
    return out


def violations(path: Path, text: str) -> list[str]:
    me = unit_of(path)
    wrong = []
    for other in sorted(imported_units(path, text) - {me, "__version__"}):
        if floor_of(other) > floor_of(me):
            wrong.append(f"{other} (floor {floor_of(other)}, above {me}'s {floor_of(me)})")
        elif floor_of(other) == floor_of(me) and (me, other) not in SIBLINGS:
            wrong.append(f"{other} (a sibling of {me} on floor {floor_of(me)})")
    return wrong


MODULES = sorted(SRC.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(SRC)))
def test_no_module_imports_a_floor_above_or_a_sibling(path):
    wrong = violations(path, path.read_text())
    assert not wrong, f"{path.relative_to(SRC)} imports " + "; ".join(wrong)


def test_the_rule_catches_an_upward_and_a_sibling_import():
    """The rule must be able to fail: core importing the study (inside a function too), calibration
    importing the diagnosis."""
    spec = SRC / "core" / "spec.py"
    assert violations(spec, spec.read_text() + "\ndef f():\n    from ..study import Study\n")
    ls = SRC / "calibrate" / "least_squares.py"
    assert violations(ls, ls.read_text() + "\nfrom demcal.diagnosis import compare\n")
    assert not violations(ls, ls.read_text())
