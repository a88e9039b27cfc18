"""What the kept diagnoses saw besides the means' misfit, per measured set. Nothing is run here.

Two signals a diagnosis could use when the plain model fits the means within noise: a residual trend
across a condition (heap size, beam height) beyond its standard error, and the laboratory's replicates
scattering beyond the model's seeds (a strength scatter or a size spread adds randomness). Before either
may name an effect, its false-positive rate on the null sets has to be known: this table shows, for every
loop whose whole diagnosis was kept (benchmarks/results/diagnoses/, written by benchmarks/diagnosis.py),
the baseline's misfit, the largest residual trend in its unit against its standard error (a trend beyond
2 of them is what `compare` and `diagnose` call significant), and the replicate scatter's excess chi2
against its 99 % bar, beside the truth and the verdict.

Where the loop's run store is still on the machine (benchmarks/results/diagnosis-work/CASE-sSEED, not
committed), the table adds the same excess chi2 with the model's scatter measured at each hypothesis's
confirmed point instead of pooled over the store: the baseline's and each candidate's best point, run on
the diagnosis's confirmation seeds, where every hypothesis fits the means as well as it can, so that a
scatter that grows with the level of a response does not pass for an effect's (the probes' scatter, at
the calibrated point, did: spread.py). An effect that adds randomness should bring that excess down
where the plain model leaves it; the column shows whether any did.

    .venv/bin/python benchmarks/signals.py

Writes benchmarks/results/signals.json (one record per kept diagnosis; a set whose store is not on this
machine keeps the confirmed-point figures an earlier run of this script wrote for the same loop).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from demcal.diagnosis.spread import replicate_scatter
from demcal.evaluation.elements import elements
from demcal.evaluation.scatter import pool
from demcal.runs.listing import rows
from demcal.study.loader import load

HERE = Path(__file__).resolve().parent
DIAGNOSES = HERE / "results" / "diagnoses"
CASES = HERE / "diagnosis_cases"
WORK = HERE / "results" / "diagnosis-work"
OUT = HERE / "results" / "signals.json"


def _trend(diagnosis: dict) -> tuple[str, bool]:
    """The largest seen residual trend across a condition, as text, and whether any is significant (the
    seen trend is the calibrated point's, the same in every candidate's row: the first one that has it)."""
    rows = next((c["trends"] for c in diagnosis["candidates"] if c.get("trends")), [])
    if not rows:
        return "-", False
    t = max(rows, key=lambda r: abs(r["seen"]) / r["seen_sd"] if r["seen_sd"] > 0 else 0.0)
    text = (f"{t['observable']} {t['seen']:+.2f} +- {t['seen_sd']:.2f} {t['unit']} "
            f"({t['condition']} {t['from']:g} -> {t['to']:g})")
    return text, any(r["significant"] for r in rows)


def _confirmed_runs(runs: list, point: dict, effects: set[str], seeds: set[int]) -> list:
    """The store's finished (test, run) pairs on the confirmation seeds at one hypothesis's point (its
    parameter values to 1e-9, relative) with exactly these effects switched on."""
    return [(test, r) for test, r in runs if r.spec.seed in seeds and set(r.spec.effects) == effects
            and all(name in r.spec.params and math.isclose(r.spec.params[name], value, rel_tol=1e-9, abs_tol=1e-12)
                    for name, value in point.items())]


def at_confirmed(case: str, seed: int, d: dict) -> dict[str, tuple[float, float]] | None:
    """Per hypothesis (the baseline, each candidate confirmed on fresh seeds), the replicate scatter's excess
    chi2 with the model's scatter over its confirmation runs, and its 99 % bar (None: the loop's store is
    not on this machine)."""
    folder = WORK / f"{case}-s{seed}"
    if not (folder / "runs").is_dir():
        return None
    study = load(folder / "study.toml")
    items = elements(study)
    runs = [(row.test, row.result) for row in rows(study) if row.result is not None and row.result.ok]
    seeds = set(d["confirm_seeds"])
    out = {}
    for name, effect, h in ([("baseline", None, d["baseline"])]
                            + [(c["effect"], c["effect"], c) for c in d["candidates"]]):
        point = {**d["parameters"], **h["recalibrated"], **(h.get("parameters") or {})}
        mine = _confirmed_runs(runs, point, set(d["effects"]) | ({effect} if effect else set()), seeds)
        if len(mine) < 2 * len(study.tests):
            continue
        std, dof = np.zeros(len(items)), np.zeros(len(items), int)
        for i, e in enumerate(items):
            values = np.array([e.simulated(r.responses) for test, r in mine if test == e.test], float)
            std[i], dof[i], _ = pool([values], math.nan)
        s = replicate_scatter(items, std, dof)
        out[name] = (s["chi2"], s["bar"])
    return out


def row(kept: dict) -> dict:
    d = kept["diagnosis"]
    truth = json.loads((CASES / kept["case"] / "truth.json").read_text())["effect"]
    trend, significant = _trend(d)
    s = d.get("scatter") or {}
    return {"case": kept["case"], "seed": kept["seed"], "truth": truth, "verdict": d["verdict_kind"],
            "first": d["candidates"][0]["effect"] if d["candidates"] else None,
            "chi2": d["chi2_now"], "dof": d["dof"], "within_noise": d["within_noise"],
            "trend": trend, "trend_significant": significant,
            "scatter_chi2": s.get("chi2"), "scatter_bar": s.get("bar"), "scatter_excess": bool(s.get("excess")),
            "at_confirmed": at_confirmed(kept["case"], kept["seed"], d),
            "demcal_commit": kept["demcal_commit"]}


def _confirmed_text(at: dict[str, tuple[float, float]] | None) -> str:
    if at is None:
        return "(store not here)"
    return ", ".join(f"{name} {chi2:.1f}{' excess' if chi2 > bar else ''}" for name, (chi2, bar) in at.items()) or "-"


def main() -> None:
    records = [row(json.loads(p.read_text())) for p in sorted(DIAGNOSES.glob("*.json"))]
    earlier = {(r["case"], r["seed"], r["demcal_commit"]): r for r in json.loads(OUT.read_text())} if OUT.exists() else {}
    for r in records:
        if r["at_confirmed"] is None:
            r["at_confirmed"] = earlier.get((r["case"], r["seed"], r["demcal_commit"]), {}).get("at_confirmed")
    OUT.write_text(json.dumps(records, indent=1) + "\n")
    print("| case | set | truth | verdict (first) | chi2 at the calibrated point (dof) | largest residual trend "
          "| beyond 2 sd | scatter excess chi2 / 99 % bar | the same at each confirmed point (excess: beyond its 99 % bar) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in records:
        scatter = "-" if r["scatter_chi2"] is None else f"{r['scatter_chi2']:.1f} / {r['scatter_bar']:.1f}"
        print(f"| {r['case']} | {r['seed']} | {r['truth'] or 'nothing'} | {r['verdict']} ({r['first'] or '-'}) | "
              f"{r['chi2']:.1f} ({r['dof']}) | {r['trend']} | {'yes' if r['trend_significant'] else 'no'} | "
              f"{scatter}{' excess' if r['scatter_excess'] else ''} | {_confirmed_text(r['at_confirmed'])} |")
    null = [r for r in records if r["truth"] is None]
    missed = [r for r in records if r["truth"] is not None and r["verdict"] == "nothing"]
    for name, group in (("null sets", null), ("effect sets judged 'nothing'", missed)):
        print(f"\n{name}: {len(group)}; a residual trend beyond 2 sd in "
              f"{sum(r['trend_significant'] for r in group)}, the replicates' scatter in excess in "
              f"{sum(r['scatter_excess'] for r in group)}", end="")
    print()


if __name__ == "__main__":
    main()
