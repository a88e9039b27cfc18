"""Execution benchmarks: overhead, parallel efficiency, cache, load. Prints measured ratios.

    .venv/bin/python benchmarks/execution.py [--runs 10] [--load 200] [--repeats 3]

All runs are tiny inclined-plane tests on LIGGGHTS (about 0.5-1 s each), each point a different
friction so that nothing is cached unless the benchmark says so. The machine is noisy: each timing is
repeated and the median is quoted, and ratios are taken between runs made side by side.

- overhead: N decks rendered by demcal and run directly by the solver, one after another, versus the
  same N through `demcal batch --workers 1` (fresh store): ratio of wall times (goal <= 1.02).
- parallel efficiency: 8 runs with 1 worker versus 2 workers: T1 / (2 T2) (goal >= 0.95).
- cache: the same batch again: solver runs started (goal 0) and wall time.
- load: a batch of --load runs through the local executor and a Dask LocalCluster: completed =
  submitted, failures counted with reasons, peak memory (max RSS) of the orchestrating process.
- fault: the same --load runs through `demcal batch --workers 2`, once without faults and once while a
  chaos thread SIGKILLs random solver processes, SIGKILLs demcal itself twice (the batch is started
  again each time: the resume), removes a run folder while its solver runs, and cuts two finished
  result.json files in half; then the batch is run again until it completes. Reported: runs requested,
  completed, failed with a reason, lost (must be 0), re-run, wall time against the fault-free batch.
  The record is written to benchmarks/results/fault.json.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import resource
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

from demcal.runs.runner import processes_working_in
from studies import GLASS_BEADS, hertz_mindlin

REPO = Path(__file__).resolve().parents[1]

STUDY = """
[study]
name = "bench-incline"
""" + GLASS_BEADS + hertz_mindlin('["rolling_resistance"]') + """[parameters]
friction_pp = 0.5
friction_pw = { low = 0.1, high = 0.7 }
restitution_pp = 0.5
restitution_pw = 0.5
rolling_friction_pp = 0.0
rolling_friction_pw = 0.05
[[tests]]
name = "incline"
geometry = "inclined_plane"
solver = "liggghts"
timeout_s = 120
[tests.conditions]
angle_step_deg = 0.5
max_angle_deg = 45.0
hold_time_s = 0.04
"""


def make_study(root: Path) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "study.toml").write_text(STUDY)
    return root


def table(folder: Path, n: int, offset: int = 0) -> Path:
    path = folder / f"points-{n}-{offset}.csv"
    path.write_text("friction_pw\n" + "".join(f"{0.1 + 0.6 * (i + offset) / (n + offset + 1):.6f}\n"
                                                for i in range(n)))
    return path


def demcal(*args: str) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "demcal.cli", *args], check=True, capture_output=True)
    return time.perf_counter() - start


def overhead(root: Path, n: int) -> tuple[float, float]:
    """Direct solver runs of demcal-rendered decks vs the same runs through demcal batch (1 worker)."""
    from demcal.runs.runner import launch
    from demcal.solvers import SOLVERS
    from demcal.study import load
    study = make_study(root / "overhead")
    points = table(study, n)
    spec_study = load(study)
    adapter = SOLVERS["liggghts"]
    decks = []
    for i, line in enumerate(points.read_text().split()[1:]):
        spec = spec_study.spec("incline", {"friction_pw": float(line)})
        folder = root / "direct" / str(i)
        folder.mkdir(parents=True)
        from demcal.runs.runner import render_files
        for name, text in render_files(spec, study).items():
            (folder / name).write_text(text)
        decks.append(folder)
    start = time.perf_counter()
    for folder in decks:  # the solver alone, the same command and environment demcal uses
        code, _ = launch(adapter.command(folder), folder, adapter.environment(folder), 120)
        assert code == 0
    direct = time.perf_counter() - start
    shutil.rmtree(study / "runs", ignore_errors=True)
    through = demcal("batch", str(study), "--table", str(points), "--workers", "1", "--quiet")
    fixed = demcal("batch", str(study), "--table", str(points), "--workers", "1", "--quiet")  # all cached
    shutil.rmtree(root / "direct")
    return direct, through, fixed


def parallel(root: Path, repeats: int) -> list[tuple[float, float]]:
    out = []
    for r in range(repeats):
        study = make_study(root / f"parallel-{r}")
        points = table(study, 8, offset=100 + r)
        t1 = demcal("batch", str(study), "--table", str(points), "--workers", "1", "--quiet")
        shutil.rmtree(study / "runs")
        t2 = demcal("batch", str(study), "--table", str(points), "--workers", "2", "--quiet")
        fixed = demcal("batch", str(study), "--table", str(points), "--workers", "2", "--quiet")  # all cached
        out.append((t1, t2, fixed))
    return out


def solver_alone_parallel(root: Path, offset: int) -> tuple[float, float]:
    """The control: the same 8 decks run by the solver alone, one at a time and then two at a time."""
    from concurrent.futures import ThreadPoolExecutor

    from demcal.runs.runner import launch, render_files
    from demcal.solvers import SOLVERS
    from demcal.study import load
    study_dir = make_study(root / f"alone-{offset}")
    study = load(study_dir)
    adapter = SOLVERS["liggghts"]
    times = []
    for workers in (1, 2):
        folders = []
        for i in range(8):
            folder = root / f"alone-{offset}-{workers}" / str(i)
            folder.mkdir(parents=True)
            spec = study.spec("incline", {"friction_pw": 0.1 + 0.6 * (i + offset) / (9 + offset)})
            for name, text in render_files(spec, study_dir).items():
                (folder / name).write_text(text)
            folders.append(folder)
        start = time.perf_counter()
        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(lambda f: launch(adapter.command(f), f, adapter.environment(f), 120), folders))
        times.append(time.perf_counter() - start)
    return times[0], times[1]


def cache(root: Path) -> tuple[float, float, int]:
    study = make_study(root / "cache")
    points = table(study, 8, offset=300)
    first = demcal("batch", str(study), "--table", str(points), "--quiet")
    second = demcal("batch", str(study), "--table", str(points), "--quiet")
    import csv
    with open(study / "batch" / f"{points.stem}-results.csv") as handle:
        started = sum(1 for row in csv.DictReader(handle) if row["cached"] == "False")
    return first, second, started


def load_test(root: Path, n: int, executor: str) -> dict:
    """In this process, through the Python API, so that max RSS is the orchestrator's alone."""
    from demcal.runs import executors
    from demcal.runs.batch import run_many
    from demcal.study import load
    study_dir = make_study(root / f"load-{executor}")
    study = load(study_dir)
    specs = [study.spec("incline", {"friction_pw": 0.1 + 0.6 * i / n}) for i in range(n)]
    executors.choose(executor)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    results = run_many(specs, study.store, study.folder, [120.0] * n, workers=2, quiet=True)
    wall = time.perf_counter() - start
    executors.CHOICE.close()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    failed = Counter(r.failure.reason.name.lower() for r in results if not r.ok)
    return {"submitted": n, "completed": sum(1 for r in results if r.ok), "failed": dict(failed), "wall_s": wall,
            "peak_rss_mb": peak / 1024, "rss_before_mb": before / 1024}


def _kill(pid: int) -> bool:
    try:
        os.kill(pid, signal.SIGKILL)
        return True
    except ProcessLookupError:
        return False


class Chaos(threading.Thread):
    """Faults while the batch runs: solver SIGKILLs every 1-3 s, a run folder removed mid-run, two finished
    result.json files cut in half. The kills of demcal itself are made by `fault`, which restarts it."""

    def __init__(self, store: Path, seed: int = 7):
        super().__init__(daemon=True)
        self.store, self.rng, self.stop = store, random.Random(seed), threading.Event()
        self.solver_kills = self.removed = 0
        self.corrupted: list[str] = []

    def run(self) -> None:
        while not self.stop.wait(self.rng.uniform(1.0, 3.0)):
            pids = processes_working_in(self.store)
            if pids and self.rng.random() < 0.6:
                self.solver_kills += _kill(self.rng.choice(pids))
            running = [p for p in self.store.glob("*.claim")]
            if running and not self.removed and self.rng.random() < 0.3:
                shutil.rmtree(self.store / running[0].name.removesuffix(".claim"), ignore_errors=True)
                self.removed += 1
            finished = sorted(self.store.glob("*/result.json"))
            if len(finished) > 20 and len(self.corrupted) < 2 and self.rng.random() < 0.3:
                path = self.rng.choice(finished)
                if path.parent.name not in self.corrupted:
                    whole = path.read_text()
                    path.write_text(whole[: len(whole) // 2])
                    self.corrupted.append(path.parent.name)


def _finished(store: Path) -> dict[str, int]:
    """Completed runs: key -> result.json's modification time (a re-run would change it)."""
    out = {}
    for path in store.glob("*/result.json"):
        if ".corrupt-" in path.parent.name:  # set aside by demcal, kept for inspection
            continue
        try:
            if json.loads(path.read_text())["ok"]:
                out[path.parent.name] = path.stat().st_mtime_ns
        except (OSError, ValueError, KeyError):
            continue
    return out


def _batch(study: Path, points: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "demcal.cli", "batch", str(study), "--table", str(points),
                             "--workers", "2", "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def fault(root: Path, n: int) -> dict:
    clean = make_study(root / "fault-free")
    points = table(clean, n, offset=700)
    start = time.perf_counter()
    _batch(clean, points).wait()
    fault_free = time.perf_counter() - start

    study = make_study(root / "faults")
    points = table(study, n, offset=700)
    store = study / "runs"
    chaos = Chaos(store)
    chaos.start()
    start = time.perf_counter()
    demcal_kills, interrupted, passes = 0, 0, 0
    kept: dict[str, int] = {}  # runs finished when demcal was killed: they must never run again
    for kill_at in (n // 5, n // 2):  # SIGKILL demcal itself twice, once a share of the runs has finished
        process = _batch(study, points)
        passes += 1
        while process.poll() is None and len(list(store.glob("*/result.json"))) < kill_at:
            time.sleep(0.05)
        if process.poll() is None:
            interrupted += len(list(store.glob("*.claim")))
            process.send_signal(signal.SIGKILL)
            process.wait()
            demcal_kills += 1
            kept.update(_finished(store))
        time.sleep(0.5)
        orphans = processes_working_in(store)
        assert not orphans, f"solvers outlived a SIGKILL of demcal: {orphans}"
    process = _batch(study, points)  # the resume, under the chaos thread still
    passes += 1
    process.wait()
    chaos.stop.set()
    chaos.join()
    code = None
    while code != 0 and passes < 8:  # then to completion: failed runs (killed solvers) are run again
        process = _batch(study, points)
        passes += 1
        code = process.wait()
    wall = time.perf_counter() - start
    import csv
    with open(study / "batch" / f"{points.stem}-results.csv") as handle:
        rows = list(csv.DictReader(handle))
    results = [json.loads(p.read_text()) for p in store.glob("*/result.json") if ".corrupt-" not in p.parent.name]
    rerun = sum(len(r.get("previous_failures", [])) for r in results) + len(list(store.glob("*.corrupt-*")))
    failed = Counter(r["reason"] for r in rows if r["ok"] != "True")
    now = _finished(store)
    lost = [k for k, mtime in kept.items() if k not in chaos.corrupted and now.get(k) != mtime]
    unaccounted = [r for r in rows if r["ok"] != "True" and not r["reason"]]
    return {"requested": n, "completed": sum(1 for r in rows if r["ok"] == "True"), "failed_with_reason": dict(failed),
            "lost": len(lost) + len(unaccounted) + (n - len(rows)), "re_run": rerun + interrupted + chaos.removed, "solver_kills": chaos.solver_kills,
            "demcal_kills": demcal_kills, "run_folders_removed": chaos.removed,
            "results_corrupted": len(chaos.corrupted), "batch_passes": passes, "wall_s": round(wall, 1),
            "fault_free_wall_s": round(fault_free, 1), "wall_ratio": round(wall / fault_free, 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=10, help="runs in the overhead comparison")
    parser.add_argument("--load", type=int, default=200, help="runs in the load test")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--only", default="overhead,parallel,cache,load,fault", help="comma-separated parts to run")
    args = parser.parse_args()
    args.only = args.only.split(",")
    root = Path(tempfile.mkdtemp(prefix="demcal-bench-exec-"))
    print(f"machine: {os.cpu_count()} cores; {sys.platform}; work in {root}")
    ratios, per_run = [], []
    for r in range(args.repeats if "overhead" in args.only else 0):
        direct, through, fixed = overhead(root / f"o{r}", args.runs)
        ratios.append(through / direct)
        per_run.append((through - fixed) / direct)
        print(f"overhead  repeat {r + 1}: {args.runs} runs direct {direct:.2f} s, through demcal batch {through:.2f} s "
              f"(ratio {through / direct:.3f}); the same batch all cached {fixed:.2f} s (start-up, study check, "
              f"table): ratio without it {(through - fixed) / direct:.3f}")
    if ratios:
        print(f"overhead: median ratio {statistics.median(ratios):.3f}, without the one-off start-up "
              f"{statistics.median(per_run):.3f} (goal <= 1.02)")
    if "parallel" in args.only:
        triples = parallel(root, args.repeats)
        eff = [t1 / (2 * t2) for t1, t2, _ in triples]
        eff_runs = [(t1 - f) / (2 * (t2 - f)) for t1, t2, f in triples]
        for (t1, t2, f), e, e2 in zip(triples, eff, eff_runs):
            print(f"parallel  8 runs: 1 worker {t1:.2f} s, 2 workers {t2:.2f} s, efficiency {e:.3f}; without the "
                  f"start-up ({f:.2f} s, all-cached batch) {e2:.3f}")
        print(f"parallel: median efficiency {statistics.median(eff):.3f} of ideal, without the one-off start-up "
              f"{statistics.median(eff_runs):.3f} (goal >= 0.95)")
        alone = [solver_alone_parallel(root, 500 + r) for r in range(args.repeats)]
        eff_alone = [a1 / (2 * a2) for a1, a2 in alone]
        for (a1, a2), e in zip(alone, eff_alone):
            print(f"control, the solver alone on the same decks: 1 at a time {a1:.2f} s, 2 at a time {a2:.2f} s, "
                  f"efficiency {e:.3f}")
        print(f"control: median efficiency of the solver alone {statistics.median(eff_alone):.3f}; demcal's without "
              f"start-up relative to it {statistics.median(eff_runs) / statistics.median(eff_alone):.3f}")
    if "cache" in args.only:
        first, second, started = cache(root)
        print(f"cache: first batch {first:.2f} s, second {second:.2f} s, solver runs started by the second: {started}")
    for executor in ("local", "dask") if "load" in args.only else ():
        r = load_test(root, args.load, executor)
        print(f"load ({executor}): submitted {r['submitted']}, completed {r['completed']}, failed {r['failed'] or 0}, "
              f"{r['wall_s']:.1f} s, peak RSS of the orchestrating process {r['peak_rss_mb']:.0f} MB")
    if "fault" in args.only:
        record = fault(root, args.load)
        print("fault: " + ", ".join(f"{k} {v}" for k, v in record.items()))
        out = REPO / "benchmarks" / "results" / "fault.json"
        out.write_text(json.dumps({"machine_cores": os.cpu_count(), **record}, indent=2) + "\n")
        print(f"fault record written to {out.relative_to(REPO)}")
    shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
