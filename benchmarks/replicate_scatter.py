"""Does the scatter between a laboratory's specimens carry the signature of an effect that adds randomness?

A material whose bond strengths scatter (or whose particles spread in size) should scatter more from
specimen to specimen than a model without it. This reads the diagnosis benchmark's stores (run
benchmarks/diagnosis.py first; nothing is run here) and prints, per case and element, the laboratory's
coefficient of variation (std / mean over its specimens) beside the model's seed-to-seed one: at the
baseline model (pooled over every point of the store, as compare pools it) and with the candidate effect
switched on, per probed magnitude of its parameter (pooled over the points at that magnitude).

    python3 benchmarks/replicate_scatter.py [--cases bonded_scatter,bonded_plain] [--effect bond_strength_scatter]

Writes benchmarks/results/replicate_scatter.json.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

from demcal.evaluation.elements import elements
from demcal.evaluation.scatter import store_groups
from demcal.model import EFFECTS, Model
from demcal.study import load

HERE = Path(__file__).resolve().parent
WORK = HERE / "results" / "diagnosis-work"


def _cov_by_level(groups: dict, e, parameter: str | None) -> dict[float, tuple[float, int]]:
    """The model's seed CoV of element e, pooled (root mean square) over the store's points (`groups`, from
    store_groups) of each level of `parameter` (one level, 0, for the baseline), with the number of points."""
    out: dict[float, list[float]] = {}
    for runs in groups.get(e.test, []):
        v = np.array([e.simulated(r.responses) for r in runs], float)
        v = v[np.isfinite(v)]
        if len(v) < 2 or not np.mean(v):
            continue
        level = round(float(dict(runs[0].spec.parameters).get(parameter, 0.0)) if parameter else 0.0, 3)
        out.setdefault(level, []).append(float(np.std(v, ddof=1) / abs(np.mean(v))))
    return {k: (math.sqrt(float(np.mean(np.square(c)))), len(c)) for k, c in sorted(out.items())}


def _levels(d: dict[float, tuple[float, int]]) -> str:
    return ", ".join(f"{k:g}: {c:.3f} ({n})" for k, (c, n) in d.items()) or "-"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cases", default="bonded_scatter,bonded_plain,bonded_moment")
    p.add_argument("--effect", default="bond_strength_scatter", choices=sorted(EFFECTS))
    a = p.parse_args()
    parameter = next(iter(EFFECTS[a.effect].off_values))
    records = []
    for folder in sorted(WORK.glob("*-s*")):
        case, seed = folder.name.rsplit("-s", 1)
        if case not in a.cases.split(",") or not (folder / "study.toml").is_file():
            continue
        current = load(folder)
        first = folder / "versions" / "v1" / "study.toml"  # the model the diagnosis started from
        base_effects = (tuple(tomllib.loads(first.read_text())["model"].get("effects", [])) if first.is_file()
                        else current.model.effects)
        base = replace(current, model=Model(current.model.contact_law, base_effects))
        variant = replace(base, model=Model(base.model.contact_law, base_effects + (a.effect,)))
        groups = {"baseline": store_groups(base), a.effect: store_groups(variant)}  # the store read once each
        for e in elements(base):
            if not e.measured:
                continue
            row = {"case": case, "seed": int(seed), "element": e.name, "lab_cov": e.measured_std / abs(e.measured),
                   "baseline": _cov_by_level(groups["baseline"], e, None),
                   a.effect: _cov_by_level(groups[a.effect], e, parameter)}
            records.append(row)
            print(f"{case} {seed} {e.name:38s} lab {row['lab_cov']:.3f} | model {_levels(row['baseline'])} | "
                  f"{parameter} {_levels(row[a.effect])}")
    out = HERE / "results" / "replicate_scatter.json"
    out.write_text(json.dumps([{**r, "baseline": {str(k): v for k, v in r["baseline"].items()},
                                a.effect: {str(k): v for k, v in r[a.effect].items()}} for r in records], indent=1))
    print(f"wrote {out.relative_to(HERE.parent)} ({len(records)} rows); CoV by level: CoV (points pooled)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
