"""Run the four paper example studies end to end and print what each took.

    .venv/bin/python benchmarks/example_studies.py [--mode quick|full] [--studies wine-lees,mussel-shell,...]
                                                   [--fresh] [--workers N]

For each study: `demcal calibrate` of its study file(s) (Caragana: the DoE chain, then surrogate.toml on
the same store), `demcal compare` (every test, including the validation tests that are not targets),
then `demcal report`. Prints per study the wall time, the solver runs started, and the figures the
studies' READMEs quote (from calibration/summary.json and diagnosis/compare.json), so the READMEs'
tables can be checked against a fresh run. --fresh deletes the study's runs and outputs first (from an
empty store: the wall time is the real cost); without it the store is reused. The results go to
benchmarks/results/example_studies_<mode>.json: a run of some studies replaces their entries, keeps the rest.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEMCAL = [sys.executable, "-m", "demcal.cli"]
# study -> the study files to calibrate, in order (later files share the folder's run store)
STUDIES = {
    "wine-lees": ["study.toml"],
    "mussel-shell": ["study.toml"],
    "caragana": ["study.toml", "surrogate.toml"],
    "cemented-sand": ["study.toml"],
}
OUTPUTS = ("runs", "calibration", "diagnosis", "report", "versions", "surrogate")


def _run(args: list[str]) -> dict:
    done = subprocess.run(DEMCAL + args + ["--json", "--quiet"], capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"demcal {' '.join(args)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return json.loads(done.stdout)


def _started(summary: dict) -> int:
    return sum(stage.get("started", 0) for stage in summary.get("runs", {}).values())


def run_study(name: str, mode: str, fresh: bool, workers: list[str]) -> dict:
    folder = ROOT / "studies" / name / mode
    if fresh:
        for sub in OUTPUTS:
            shutil.rmtree(folder / sub, ignore_errors=True)
    t0 = time.perf_counter()
    rows = {"study": f"{name}/{mode}", "calibrations": []}
    started = 0
    for file in STUDIES[name]:
        path = folder / file
        t = time.perf_counter()
        summary = _run(["calibrate", str(path), *workers])
        started += _started(summary)
        rows["calibrations"].append({"file": file, "method": summary.get("method", "doe"),
                                     "wall_s": time.perf_counter() - t, "started": _started(summary),
                                     "calibrated": summary.get("calibrated"),
                                     "verification": summary.get("verification"), "stopped": summary.get("stopped")})
    last = folder / STUDIES[name][-1]
    comparison = _run(["compare", str(last), "--replicates", "2", *workers])
    started += comparison["runs"]["started"]
    report = _run(["report", str(last), *workers])
    started += report["solver_runs"]
    rows.update({"wall_s": time.perf_counter() - t0, "solver_runs_started": started,
                 "comparison": [{k: e[k] for k in ("element", "measured", "simulated", "relative_error", "z")}
                                for e in comparison["elements"]],
                 "report": str(Path(report["report"]).relative_to(ROOT)), "figures": len(report["figures"])})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--mode", choices=("quick", "full"), default="quick")
    parser.add_argument("--studies", default=",".join(STUDIES))
    parser.add_argument("--fresh", action="store_true", help="start from an empty store")
    parser.add_argument("--workers", type=int)
    args = parser.parse_args()
    workers = ["--workers", str(args.workers)] if args.workers else []
    results = []
    for name in args.studies.split(","):
        print(f"== {name} ({args.mode}) ...", flush=True)
        result = run_study(name, args.mode, args.fresh, workers)
        results.append(result)
        for c in result["calibrations"]:
            print(f"  calibrate {c['file']}: {c['wall_s']:.0f} s, {c['started']} solver runs started; "
                  f"calibrated {json.dumps(c['calibrated'])}")
            for target, v in (c["verification"] or {}).items():
                print(f"    verification {target}: measured {v['measured']:.6g}, simulated {v['simulated']:.6g} "
                      f"({100 * v['relative_error']:.2f} %, z {v['z']:+.2f})")
        for e in result["comparison"]:
            print(f"  compare {e['element']}: measured {e['measured']:.6g}, simulated {e['simulated']:.6g} "
                  f"({100 * e['relative_error']:.1f} %, z {e['z']:+.2f})")
        print(f"  total {result['wall_s']:.0f} s wall, {result['solver_runs_started']} solver runs started; "
              f"report {result['report']} ({result['figures']} figures)", flush=True)
    out = ROOT / "benchmarks" / "results" / f"example_studies_{args.mode}.json"
    # a run of some studies replaces their entries and keeps the others' from earlier runs
    earlier = json.loads(out.read_text()) if out.is_file() else []
    ran = {r["study"] for r in results}
    merged = [r for r in earlier if r["study"] not in ran] + results
    out.write_text(json.dumps(sorted(merged, key=lambda r: r["study"]), indent=2, default=float))
    print(f"written {out.relative_to(ROOT)} ({len(merged)} studies)")


if __name__ == "__main__":
    main()
