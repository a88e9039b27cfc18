"""How far did each hidden effect move the laboratory's measurements? Nothing is run here.

Each case of the diagnosis benchmark with an effect hidden in it has a null twin: a case of the same
laboratory script, the same tests (names and arguments) and the same material without the effect (its
lab arguments are the effect case's minus the effect's own). Both were measured on the same specimen
seeds (1000 k + j for set k), so set k of the effect case against set k of its twin is the effect's
imprint on what the laboratory reports, seed luck largely shared. Per element:

    d = (mean_effect - mean_null) / sqrt(std_effect^2 + std_null^2)

in the unit of the diagnosis's z (a specimen's scatter, as `compare` judges by), and the ratio of the two
replicate stds (an effect that adds randomness scatters the specimens more). An imprint within a few
d everywhere is one a calibration of the other parameters can absorb within noise; no diagnosis that
reads these means can then name the effect. The table sets the imprint beside the diagnosis's verdict
(benchmarks/results/diagnosis.json).

    python3 benchmarks/imprint.py

Writes benchmarks/results/imprint.json (one record per case and set) and prints the table.
"""
from __future__ import annotations

import json
import math
import statistics
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
CASES = HERE / "diagnosis_cases"
RECORDS = HERE / "results" / "diagnosis.json"
OUT = HERE / "results" / "imprint.json"


def _case(folder: Path) -> dict:
    spec = tomllib.loads((folder / "case.toml").read_text())
    truth = json.loads((folder / "truth.json").read_text())
    tests = {t["name"]: (t.get("script", spec["lab"]["script"]), t.get("args", {})) for t in spec["tests"]}
    return {"name": folder.name, "script": spec["lab"]["script"], "args": spec["lab"].get("args", {}),
            "tests": tests, "effect": truth.get("effect"),
            "sets": sorted(int(p.stem.split("-")[1]) for p in (folder / "measured").glob("seed-*.json"))}


def twin_of(case: dict, nulls: list[dict]) -> dict | None:
    """The null case of the same script and tests whose material is the effect case's without the effect's
    own arguments (the fewest extra arguments, when several qualify)."""
    fits = [n for n in nulls if n["script"] == case["script"] and n["tests"] == case["tests"]
            and all(case["args"].get(k) == v for k, v in n["args"].items())]
    return min(fits, key=lambda n: len(case["args"]) - len(n["args"])) if fits else None


def imprint(case: dict, twin: dict, k: int) -> dict | None:
    def measured(c: dict) -> dict:
        return json.loads((CASES / c["name"] / "measured" / f"seed-{k}.json").read_text())
    if k not in twin["sets"]:
        return None
    a, b = measured(case), measured(twin)
    elements = {}
    for test, observables in a.items():
        for observable, m in observables.items():
            n = b.get(test, {}).get(observable)
            if n is None:
                continue
            sd = math.hypot(m["std"], n["std"])
            elements[f"{test}.{observable}"] = {
                "effect": m["value"], "null": n["value"], "difference": m["value"] - n["value"],
                "d": (m["value"] - n["value"]) / sd if sd > 0 else math.nan,
                "std_ratio": m["std"] / n["std"] if n["std"] > 0 else math.nan}
    finite = {e: v["d"] for e, v in elements.items() if math.isfinite(v["d"])}
    largest = max(finite, key=lambda e: abs(finite[e]))
    return {"case": case["name"], "seed": k, "truth": case["effect"], "twin": twin["name"],
            "elements": elements, "largest": largest, "max_abs_d": abs(finite[largest]),
            "sum_d2": sum(v * v for v in finite.values()), "compared": len(finite)}


def _diagnosed(records: list[dict], case: str, seed: int) -> str:
    """The latest record's verdict and whether it was a hit (the truth first, verdict 'missing')."""
    mine = [r for r in records if r["case"] == case and r["seed"] == seed]
    if not mine:
        return "not run"
    r = mine[-1]
    hit = r["verdict_kind"] == "missing" and r["ranked"][:1] == [r["truth"]]
    first = r["ranked"][0] if r["ranked"] else "-"
    return f"{r['verdict_kind']} (first: {first}){' hit' if hit else ''}"


def table(rows: list[dict], records: list[dict]) -> str:
    out = ["| case | set | null twin | largest imprint | d | sum d^2 (elements) | replicate std ratio, median | "
           "diagnosis |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        e = r["elements"][r["largest"]]
        ratios = sorted(v["std_ratio"] for v in r["elements"].values() if math.isfinite(v["std_ratio"]))
        median = statistics.median(ratios) if ratios else math.nan
        out.append(f"| {r['case']} | {r['seed']} | {r['twin']} | {r['largest']}: {e['effect']:.4g} vs {e['null']:.4g} | "
                   f"{e['d']:+.2f} | {r['sum_d2']:.1f} ({r['compared']}) | {median:.2f} | "
                   f"{_diagnosed(records, r['case'], r['seed'])} |")
    judged = [(r, _diagnosed(records, r["case"], r["seed"])) for r in rows]
    kinds = (("hits", lambda r, d: d.endswith(" hit")),
             ("ties with the truth first", lambda r, d: d == f"indistinguishable (first: {r['truth']})"),
             ("misses", lambda r, d: d.startswith(("nothing", "outside", "missing")) and not d.endswith(" hit")))
    for label, kind in kinds:
        group = [r for r, d in judged if kind(r, d)]
        if group:
            d = sorted(r["max_abs_d"] for r in group)
            out.append(f"\n{label} ({len(group)}): largest |d| {d[0]:.2f} to {d[-1]:.2f}, sum d^2 "
                       f"{min(r['sum_d2'] for r in group):.1f} to {max(r['sum_d2'] for r in group):.1f}")
    return "\n".join(out)


def main() -> int:
    cases = [_case(p) for p in sorted(CASES.iterdir()) if (p / "case.toml").is_file() and (p / "truth.json").is_file()]
    nulls = [c for c in cases if c["effect"] is None]
    rows = []
    for case in cases:
        twin = None if case["effect"] is None else twin_of(case, nulls)
        if twin is None:
            continue
        rows += [r for k in case["sets"] if (r := imprint(case, twin, k)) is not None]
    OUT.write_text(json.dumps(rows, indent=1) + "\n")
    records = json.loads(RECORDS.read_text()) if RECORDS.is_file() else []
    print(table(rows, records))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
