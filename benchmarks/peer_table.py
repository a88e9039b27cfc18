"""The README's peer-benchmark table, from the committed records only (benchmarks/results/<problem>.json).

    python3 benchmarks/peer_table.py

Counting rule (peer_benchmark.py): solver runs until the tool's own final answer, plus the runs of the
harness's verification of that answer on fresh seeds; success = every |z| <= 2 there.
"""
from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
PROBLEMS = ("smoke", "heap", "bonded")
DEFAULT = "demcal-doe"  # demcal's default method
HIDDEN_POINTS = 5  # peer_problems.HIDDEN_POINTS (not imported: this table needs only the records)
PEERS = ("grainlearning", "grainlearning-2x", "acces", "optuna-tpe", "optuna-cmaes")
REFERENCE = "hidden-point"  # peer_benchmark.REFERENCE: the hidden point itself, verified like an answer


def _median(values: list) -> str:
    got = [v for v in values if v is not None]
    return f"{statistics.median(got):g}" if got else "-"


def rows(records: list[dict]) -> dict[str, dict]:
    by: dict[str, list[dict]] = {}
    for r in records:
        by.setdefault(r["method"], []).append(r)
    out = {}
    for method, rs in by.items():
        out[method] = {"points": len(rs), "success": sum(r["success"] for r in rs),
                       "runs": statistics.median(r["runs"] for r in rs),
                       "own_rule": sum(r["stopped_by"] == "own rule" for r in rs),
                       "distance": statistics.median(r["distance_coded"] for r in rs),
                       "worst_z": statistics.median(r["verified_max_abs_z"] for r in rs),
                       "first_hit": _median([r["first_hit_runs"] for r in rs]),
                       "hits_found": sum(r["first_hit_runs"] is not None for r in rs)}
    return out


def goal(problem: str, table: dict[str, dict]) -> str:
    """The goal's check: demcal's default method against the best peer (most successes, then fewer runs)."""
    peers = [(m, table[m]) for m in PEERS if m in table]
    if DEFAULT not in table or not peers:
        return f"{problem}: not every method has run yet."
    name, best = max(peers, key=lambda mt: (mt[1]["success"], -mt[1]["runs"]))
    mine = table[DEFAULT]
    missing = [m for m in (DEFAULT, *PEERS) if m not in table or table[m]["points"] < HIDDEN_POINTS]
    if missing:
        return (f"{problem}: partial (of the methods the goal compares, {DEFAULT} and the peers: {', '.join(missing)} "
                f"not yet on all {HIDDEN_POINTS} hidden points); the goal is judged when each has run every point.")
    ok = mine["success"] >= best["success"] and mine["runs"] <= 0.5 * best["runs"]
    return (f"{problem}: {DEFAULT} verified on {mine['success']} of {mine['points']} hidden points with median "
            f"{mine['runs']:g} runs; the best peer, {name}, on {best['success']} of {best['points']} with "
            f"{best['runs']:g} (ratio {mine['runs'] / best['runs']:.2f}): goal {'met' if ok else 'NOT met'}.")


def reference(refs: list[dict]) -> str:
    """What the hidden points themselves reach in the harness: the ceiling a tool's answer is read against."""
    refs = sorted(refs, key=lambda r: r["hidden_point"])
    if not refs:
        return "The hidden points themselves: not verified yet."
    each = ", ".join(f"point {r['hidden_point']} {r['verified_max_abs_z']:.2f}" for r in refs)
    return (f"The hidden point itself, verified in the same harness, has every abs z <= 2 on "
            f"{sum(r['success'] for r in refs)} of {len(refs)} points (worst abs z: {each}).")


def table(problem: str, records: list[dict]) -> list[str]:
    refs = [r for r in records if r["method"] == REFERENCE]
    records = [r for r in records if r["method"] != REFERENCE]
    t = rows(records)
    lines = [f"**{problem}** ({len({r['hidden_point'] for r in records})} hidden points)", "",
             "| method | verified (every abs z <= 2) | runs, median | stopped itself | worst abs z, median | "
             "distance (coded), median | first hit, median runs (secondary) |",
             "|---|---|---|---|---|---|---|"]
    known = (DEFAULT, "demcal-least-squares", *PEERS)
    order = [m for m in known if m in t] + sorted(set(t) - set(known))
    for m in order:
        r = t[m]
        lines.append(f"| {m} | {r['success']} of {r['points']} | {r['runs']:g} | {r['own_rule']} of {r['points']} | "
                     f"{r['worst_z']:.2f} | {r['distance']:.2f} | {r['first_hit']} ({r['hits_found']} of "
                     f"{r['points']} found one) |")
    lines += ["", reference(refs)]
    if problem != "smoke":
        lines += ["", goal(problem, t)]
    return lines


def main() -> int:
    out = []
    for problem in PROBLEMS:
        path = RESULTS / f"{problem}.json"
        if path.is_file():
            out += table(problem, json.loads(path.read_text())) + [""]
    print("\n".join(out) if out else "no records yet (run benchmarks/peer_benchmark.py)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
