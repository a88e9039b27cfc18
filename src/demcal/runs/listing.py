"""What the store holds, for people: `demcal runs` (one row per finished or failed run, filtered) and
`demcal show` (one run's spec, responses and files). Read-only: a damaged folder is listed as such,
never moved or repaired here (that happens when the run is next asked for)."""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from ..core.result import RunResult
from .store import CorruptRun, Store

KEY = re.compile(r"^[0-9a-f]{24}$")


@dataclass
class Row:
    key: str
    test: str  # the study's test whose geometry and conditions the run has ("-": none of today's)
    result: RunResult | None  # None: damaged or unfinished
    state: str  # "ok", the failure's reason, "unfinished" or "damaged"

    def to_json(self) -> dict:
        r = self.result
        return {"key": self.key, "test": self.test, "state": self.state,
                "geometry": r.spec.geometry if r else None, "solver": r.spec.solver if r else None,
                "seed": r.spec.seed if r else None, "parameters": r.spec.params if r else {},
                "responses": r.scalars() if r else {}, "wall_time_s": r.wall_time_s if r else None,
                "failure": r.failure.message if r and r.failure else None}


def _test_of(result: RunResult, signatures: dict[str, tuple]) -> str:
    mine = (result.spec.solver, result.spec.geometry, result.spec.conditions)
    return next((name for name, sig in signatures.items() if sig == mine), "-")


def rows(study) -> list[Row]:
    """Every run folder of the study's store, newest first."""
    store: Store = study.store
    signatures = {}
    for name in study.tests:
        spec = study.spec(name)
        signatures[name] = (spec.solver, spec.geometry, spec.conditions)
    out = []
    folders = [p for p in store.root.iterdir() if p.is_dir() and KEY.match(p.name)] if store.root.is_dir() else []
    for folder in sorted(folders, key=lambda p: p.stat().st_mtime, reverse=True):
        try:
            result = store.load(folder.name)
        except CorruptRun:
            out.append(Row(folder.name, "-", None, "damaged"))
            continue
        if result is None:
            out.append(Row(folder.name, "-", None, "unfinished"))
            continue
        state = "ok" if result.ok else result.failure.reason.name.lower()
        out.append(Row(folder.name, _test_of(result, signatures), result, state))
    return out


def matches(row: Row, test: str | None, where: dict[str, float], failed: bool) -> bool:
    if test is not None and row.test != test:
        return False
    if failed and row.state == "ok":
        return False
    if where:
        if row.result is None:
            return False
        params = row.result.spec.params
        return all(name in params and math.isclose(params[name], value, rel_tol=1e-9, abs_tol=1e-12)
                   for name, value in where.items())
    return True


def files_of(run_dir: Path) -> list[tuple[str, int]]:
    return sorted((p.name, p.stat().st_size) for p in run_dir.iterdir() if p.is_file())
