"""The hidden-effect benchmark: does `demcal diagnose` name the effect missing from a model when the
measurements were made outside demcal (hand-written decks, their own post-processing, model-form
differences a laboratory has)?

    .venv/bin/python benchmarks/diagnosis.py [--cases a,b] [--seeds 1,2,3] [--table]

(the project's environment: it imports demcal and tomlkit; each demcal command runs one solver run per
core.)

Each case folder in benchmarks/diagnosis_cases/ holds the study a user would write (the model without
the hidden effect), the measured sets made by the laboratory scripts (make_case.py; one set per noise
seed), and the truth (truth.json: the effect, or null for a case with nothing missing). For every case
and seed the whole loop runs through the command line, as a user would run it:

    calibrate -> compare -> diagnose -> add-effect TRUTH -> calibrate -> compare

and one record is appended to benchmarks/results/diagnosis.json at once (schema in docs/developing.md);
the loop's whole diagnosis (`demcal diagnose --json`: every candidate's refit, trends, probes and noise
bars) is written to benchmarks/results/diagnoses/CASE-sSEED.json as soon as it is made, so that a loop
stopped later keeps it and anyone can read the verdicts again without running anything. The
runs live in benchmarks/results/diagnosis-work/ (not committed): an interrupted benchmark, run again,
takes its finished records as they are and its runs from the store.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import tomlkit

from demcal.core.fileio import atomic_write
from demcal.diagnosis.verdict import leads

HERE = Path(__file__).resolve().parent
CASES = HERE / "diagnosis_cases"
RESULTS = HERE / "results" / "diagnosis.json"
WORK = HERE / "results" / "diagnosis-work"
DIAGNOSES = HERE / "results" / "diagnoses"
REPLICATES = "2"  # seeds of compare and diagnose (the suite's fast cases use the same)


def demcal(*args: str) -> dict:
    exe = Path(sys.executable).with_name("demcal")
    out = subprocess.run([str(exe), *args, "--json", "--quiet"], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"demcal {' '.join(args)} failed ({out.returncode}): {out.stderr.strip()[-2000:]}")
    return json.loads(out.stdout)


def study_with_measurements(case: Path, seed: int, folder: Path) -> None:
    """The case's study.toml with the measured set of noise seed `seed` written into its measurements."""
    doc = tomlkit.parse((case / "study.toml").read_text())
    measured = json.loads((case / "measured" / f"seed-{seed}.json").read_text())
    for test in doc["tests"]:
        for observable, m in measured.get(test["name"], {}).items():
            entry = tomlkit.inline_table()
            entry.update(m)
            test["measurements"][observable] = entry
    folder.mkdir(parents=True, exist_ok=True)
    for item in folder.iterdir():  # a fresh study each time; the run store stays
        if item.name != "runs":
            shutil.rmtree(item) if item.is_dir() else item.unlink()
    (folder / "study.toml").write_text(tomlkit.dumps(doc))


def runs_of(result: dict, key: str = "runs") -> int:
    """The solver runs a command used (`runs`, taken from the store or started) or started (`started`)."""
    runs = result.get("runs", {})
    if "runs" in runs:
        return int(runs[key])
    return sum(int(stage.get(key, 0)) for stage in runs.values())


def keep_diagnosis(case: str, seed: int, commit: str, diagnosis: dict) -> Path:
    """The loop's whole diagnosis, with the commit it ran on, written at once (replacing an earlier loop's)."""
    path = DIAGNOSES / f"{case}-s{seed}.json"
    atomic_write(path, json.dumps({"case": case, "seed": seed, "demcal_commit": commit, "diagnosis": diagnosis},
                                  indent=1) + "\n")
    return path


def one(case: Path, seed: int, commit: str) -> dict:
    truth = json.loads((case / "truth.json").read_text())
    folder = WORK / f"{case.name}-s{seed}"
    study_with_measurements(case, seed, folder)
    start, stages, started = time.time(), {}, {}  # solver runs per step of the loop, in order

    def step(name: str, result: dict) -> dict:
        stages[name], started[name] = runs_of(result), runs_of(result, "started")
        return result

    step("calibrate", demcal("calibrate", str(folder)))
    before = step("compare", demcal("compare", str(folder), "--replicates", REPLICATES))
    diagnosis = step("diagnose", demcal("diagnose", str(folder), "--replicates", REPLICATES))
    keep_diagnosis(case.name, seed, commit, diagnosis)
    after = before
    if truth["effect"]:
        subprocess.run([str(Path(sys.executable).with_name("demcal")), "add-effect", str(folder), truth["effect"]],
                       check=True, capture_output=True)
        step("calibrate_after", demcal("calibrate", str(folder)))
        after = step("compare_after", demcal("compare", str(folder), "--replicates", REPLICATES))
    runs = sum(stages.values())
    ranked = [c["effect"] for c in diagnosis["candidates"]]
    first = diagnosis["candidates"][0] if diagnosis["candidates"] else {}
    return {"case": case.name, "seed": seed, "null": truth["effect"] is None, "truth": truth["effect"],
            "ranked": ranked, "beyond_noise_first": bool(first and leads(first)),
            "verdict_kind": diagnosis["verdict_kind"], "verdict": diagnosis["verdict"],
            "max_abs_z_before": before["totals"]["max_abs_z"], "max_abs_z_after": after["totals"]["max_abs_z"],
            "weighted_error_before": before["totals"]["weighted_error"],
            "weighted_error_after": after["totals"]["weighted_error"],
            "diagnosis_runs": runs_of(diagnosis), "runs": runs, "runs_by_step": stages,
            # fewer started than used: the loop took runs from an earlier loop's store (those of the same run
            # keys), and its wall time is not a loop's
            "runs_started": sum(started.values()), "runs_started_by_step": started,
            "wall_s": round(time.time() - start, 1),
            "demcal_commit": commit}


def first(record: dict) -> bool:
    """The truth ranked first and beyond noise (a confident verdict or a tie it heads)."""
    return record["ranked"][:1] == [record["truth"]] and record["beyond_noise_first"]


def hit(record: dict) -> bool:
    """A null case judged "nothing"; an effect case judged "missing" with the truth first."""
    if record["null"]:
        return record["verdict_kind"] == "nothing"
    return record["verdict_kind"] == "missing" and first(record)


def fresh_loop(record: dict) -> bool:
    """The loop started at least half of the runs it used (records without the count: it did)."""
    return record.get("runs_started", record["runs"]) * 2 >= record["runs"]


def on_current_code(records: list[dict]) -> int:
    """How many records ran on the code as it stands: nothing under src/ changed between their commit and
    HEAD (a later commit that changed only the benchmark or the docs leaves a record current)."""
    same: dict[str, bool] = {}
    for c in {r["demcal_commit"] for r in records}:
        out = subprocess.run(["git", "diff", "--quiet", c, "HEAD", "--", "src"], cwd=HERE.parent,
                             capture_output=True, check=False)
        same[c] = out.returncode == 0  # 1: src/ differs; 128: a commit git does not know
    return sum(same[r["demcal_commit"]] for r in records)


def _median(values: list):
    """The upper median (a value of the list, as the table shows records' values)."""
    return sorted(values)[len(values) // 2]


def _pair(record: dict, key: str, digits: int) -> str:
    return f"{record[key + '_before']:.{digits}f} -> {record[key + '_after']:.{digits}f}"


def table(records: list[dict]) -> str:
    lines = ["| case | truth | seeds | hits | truth first, beyond noise | verdicts | truth's rank | max abs z before -> "
             "after | weighted error before -> after | runs (median) | wall s (median) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    by: dict[str, list[dict]] = {}
    for r in records:
        by.setdefault(r["case"], []).append(r)
    for case, rs in sorted(by.items()):
        rs = sorted(rs, key=lambda r: r["seed"])  # the sets in order, whatever order their records came in
        ranks = [str(r["ranked"].index(r["truth"]) + 1) if r["truth"] in r["ranked"] else "-" for r in rs]
        fresh = [r["wall_s"] for r in rs if fresh_loop(r)]
        wall = f"{_median(fresh):.0f}" if fresh else "-"
        firsts = "-" if rs[0]["null"] else str(sum(first(r) for r in rs))
        lines.append(f"| {case} | {rs[0]['truth'] or 'nothing'} | {len(rs)} | {sum(hit(r) for r in rs)} | {firsts} | "
                     f"{', '.join(r['verdict_kind'] for r in rs)} | {', '.join(ranks)} | "
                     f"{', '.join(_pair(r, 'max_abs_z', 1) for r in rs)} | "
                     f"{', '.join(_pair(r, 'weighted_error', 2) for r in rs)} | "
                     f"{_median([r['runs'] for r in rs])} | {wall} |")
    effect = [r for r in records if not r["null"]]
    null = [r for r in records if r["null"]]
    lines += ["", f"Hidden effect ranked first, beyond noise, verdict 'missing': {sum(map(hit, effect))} of {len(effect)}; "
              f"ranked first and beyond noise (a tie included): {sum(map(first, effect))} of {len(effect)}; "
              f"'nothing missing' on null cases: {sum(map(hit, null))} of {len(null)}; null cases with an effect "
              f"named (false positives): "
              f"{sum(1 for r in null if r['verdict_kind'] in ('missing', 'indistinguishable'))} of {len(null)}; "
              f"confident wrong answers: "
              f"{sum(1 for r in effect if r['verdict_kind'] == 'missing' and r['ranked'][:1] != [r['truth']])}. "
              f"Wall times: the median over loops that started at least half their runs; "
              f"{sum(not fresh_loop(r) for r in records)} of {len(records)} records took most of their runs from an "
              f"earlier loop's store (a re-run on a later commit) and are left out of it. "
              f"{on_current_code(records)} of {len(records)} records ran on the code as it stands (src/ unchanged "
              f"since their commit)."]
    return "\n".join(lines)


def _seeds(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated whole numbers, got {text!r}") from None


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cases", help="comma-separated case folders (default: every case with measured sets)")
    p.add_argument("--seeds", default="1,2,3", type=_seeds, help="comma-separated measured-set numbers")
    p.add_argument("--table", action="store_true", help="print the table of the committed records and stop")
    a = p.parse_args()
    records = json.loads(RESULTS.read_text()) if RESULTS.is_file() else []
    if a.table:
        print(table(records))
        return 0
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=HERE).stdout.strip()
    known = sorted(c.name for c in CASES.iterdir() if (c / "truth.json").is_file())
    asked = a.cases.split(",") if a.cases else known
    unknown = [c for c in asked if c not in known]
    if unknown:
        print(f"error: --cases: no such case {', '.join(unknown)} (allowed: {', '.join(known)})", file=sys.stderr)
        return 2
    cases = [CASES / c for c in asked]
    for case in cases:
        for seed in a.seeds:
            if not (case / "measured" / f"seed-{seed}.json").is_file():
                print(f"{case.name} seed {seed}: no measured set (make it with make_case.py)", flush=True)
                continue
            if any(r["case"] == case.name and r["seed"] == seed and r["demcal_commit"] == commit for r in records):
                continue
            try:
                record = one(case, seed, commit)
            except RuntimeError as e:
                print(f"{case.name} seed {seed}: {e}", flush=True)
                continue
            records = [r for r in records if not (r["case"] == case.name and r["seed"] == seed)] + [record]
            atomic_write(RESULTS, json.dumps(records, indent=1) + "\n")  # each finished record at once
            print(f"{case.name} seed {seed}: {record['verdict_kind']}, ranked {record['ranked']}, "
                  f"{record['runs']} runs, {record['wall_s']:.0f} s", flush=True)
    print(table(records))
    return 0


if __name__ == "__main__":
    sys.exit(main())
