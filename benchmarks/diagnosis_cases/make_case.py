"""Make a case's measured sets with the laboratory's own scripts (never demcal's templates).

    python3 benchmarks/diagnosis_cases/make_case.py CASE [--seeds 1,2,3] [--workers 2]

CASE is a folder beside this file holding `case.toml`:

    [lab]                       # the laboratory's material: the truth, handed to its own script
    script = "heap_lab.py"
    args = { friction-pp = 0.5, cohesion-J-m3 = 6.0e4 }
    replicates = 3              # the laboratory's repeats of each test (their mean and std are reported)

    [[tests]]                   # the name of the test in the case's study.toml, the lab script's own args
    name = "heap_small"
    args = { cylinder-radius-mm = 15, particles = 400 }
    script = "heap_lab.py"      # optional: a test of another procedure (the material's args go to it too)
    [tests.observables]         # observable -> the smallest std the laboratory reports (its resolution)
    angle_of_repose_deg = 0.5

For each noise seed k the laboratory repeats every test with its own seeds (1000 k + 1, ...), and writes
`measured/seed-k.json` ({test: {observable: {value, std, n}}}) and `measured/seed-k.commands.txt` (the
command lines that made it). Each lab run is kept in `work/` (not committed) so that an interrupted
make resumes. The truth is in `truth.json`, apart from the study the diagnosis reads.
"""
from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def lab_command(case: Path, lab: dict, test: dict, seed: int, work: Path) -> list[str]:
    args = {**lab.get("args", {}), **test.get("args", {})}
    cmd = [sys.executable, str(HERE / test.get("script", lab["script"]))]
    for key, value in args.items():
        cmd += [f"--{key}", str(value)]
    return cmd + ["--seed", str(seed), "--work", str(work)]


def run_one(cmd: list[str], work: Path) -> dict:
    done = work / "result.json"
    if done.is_file():
        return json.loads(done.read_text())
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    done.write_text(json.dumps(result))
    return result


def make(case: Path, seeds: list[int], workers: int) -> None:
    spec = tomllib.loads((case / "case.toml").read_text())
    lab, tests = spec["lab"], spec["tests"]
    (case / "measured").mkdir(exist_ok=True)
    for k in seeds:
        jobs = []
        for test in tests:
            for j in range(1, lab["replicates"] + 1):
                seed = 1000 * k + j
                work = case / "work" / f"seed-{k}" / f"{test['name']}-{seed}"
                work.mkdir(parents=True, exist_ok=True)
                jobs.append((test, seed, lab_command(case, lab, test, seed, work), work))
        with ThreadPoolExecutor(workers) as pool:
            results = list(pool.map(lambda job: run_one(job[2], job[3]), jobs))
        measured = {}
        for test in tests:
            got = [r for (t, *_), r in zip(jobs, results) if t is test]
            measured[test["name"]] = {}
            for observable, resolution in test["observables"].items():
                values = np.array([r[observable] for r in got], float)
                values = values[np.isfinite(values)]
                std = max(float(np.std(values, ddof=1)) if len(values) > 1 else 0.0, resolution)
                measured[test["name"]][observable] = {"value": round(float(np.mean(values)), 4),
                                                      "std": round(std, 4), "n": int(len(values))}
        (case / "measured" / f"seed-{k}.json").write_text(json.dumps(measured, indent=1) + "\n")
        lines = [" ".join(["python3"] + [shlex.quote(c) for c in cmd[1:]]).replace(str(HERE) + "/", "")
                 for *_, cmd, _ in jobs]  # relative to this folder: no path of the machine that made it
        (case / "measured" / f"seed-{k}.commands.txt").write_text("\n".join(lines) + "\n")
        print(f"{case.name} seed {k}: {json.dumps(measured)}", flush=True)


def main() -> int:
    p = argparse.ArgumentParser(description="make a diagnosis case's measured sets with the laboratory scripts")
    p.add_argument("case")
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args()
    known = sorted(c.name for c in HERE.iterdir() if (c / "case.toml").is_file())
    if a.case not in known:
        p.error(f"CASE: no such case {a.case!r} (allowed: {', '.join(known)})")
    try:
        seeds = [int(v) for v in a.seeds.split(",")]
    except ValueError:
        p.error(f"--seeds: expected comma-separated whole numbers, got {a.seeds!r}")
    make(HERE / a.case, seeds, a.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
