"""Calibration against its peers: demcal's methods, GrainLearning, ACCES and Optuna on three problems with
known answers, every tool counted by one rule and verified in one harness.

    .venv/bin/python benchmarks/peer_benchmark.py [--problems smoke,heap,bonded] [--methods ...]
                     [--points 1,2,3,4,5] [--peers-python .peers/bin/python] [--workers 2]
    .venv/bin/python benchmarks/peer_table.py        (the README's table, from the committed records only)

The peers pin their own numpy: install them once in their own environment,
    python3 -m venv .peers && .peers/bin/pip install grainlearning==2.0.5 coexist==0.3.2

Problems and hidden points: peer_problems.py. The tools and their settings: peer_tools.py (each setting
with the documentation or example it comes from).

Counting rule, the same for every tool: the solver runs the tool had run when it gave its own final
answer (GrainLearning's most probable point, ACCES's best, Optuna's best trial, demcal's calibrated
point; demcal's own verification stage is not counted, as no peer has one), counted as the runs in the
tool's own store, plus the runs of the harness's verification of that answer (`demcal compare` on
`verify_replicates` fresh seeds, the same for every tool). Success: every |z| <= 2 at that verification.
Also recorded: whether the tool stopped itself or ran out of budget, the answer's distance from the
hidden point in coded units (the box mapped to [-1, 1] per parameter), and, as a secondary figure, the
runs until the first evaluated point whose every observable was within 2 measurement std.

Resumable: each (problem, hidden point, method, seed) record is appended to
benchmarks/results/<problem>.json the moment it is finished; run again, the script skips the records it
has and takes every run a tool already did from the tool's store under benchmarks/results/peer-work/.
"""
from __future__ import annotations

import argparse
import functools
import json
import math
import shutil
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from peer_problems import HIDDEN_POINTS, PROBLEMS, RELATIVE_STD, Problem  # noqa: E402

RESULTS = HERE / "results"
WORK = RESULTS / "peer-work"
DEMCAL = Path(sys.executable).with_name("demcal")
PEER_TOOLS = ("grainlearning", "grainlearning-2x", "acces")  # run with --peers-python
OPTUNA_TOOLS = ("optuna-tpe", "optuna-cmaes")  # run with demcal's Python (Optuna is one of its libraries)
OPTUNA_TRIALS = 100
METHODS = ("demcal-doe", "demcal-least-squares", *PEER_TOOLS, *OPTUNA_TOOLS)
REFERENCE = "hidden-point"  # the hidden point itself, verified like an answer (peer_table.py shows it apart)


def demcal(*args: str, quiet: bool = True) -> dict:
    out = subprocess.run([str(DEMCAL), *args, "--json", *(["--quiet"] if quiet else [])], capture_output=True,
                         text=True)
    if out.returncode != 0:
        raise RuntimeError(f"demcal {' '.join(args)} failed ({out.returncode}): {out.stderr.strip()[-1500:]}")
    return json.loads(out.stdout)


def store_runs(folder: Path) -> list[dict]:
    """The runs of a study's store, oldest first (by completion)."""
    if not (folder / "runs").is_dir():
        return []
    return list(reversed(demcal("runs", str(folder), quiet=False)))


def measured_set(problem: Problem, k: int, hidden: dict[str, float]) -> dict[tuple[str, str], tuple[float, float]]:
    """(test, observable) -> (measured value, std) at hidden point k, measured on the problem's specimens
    (seeds 501, ...; peer_problems.py says how each observable is reported); the noise generator is
    seeded by k. Made once, kept in the work folder."""
    path = WORK / problem.name / f"measured-p{k}.json"
    if path.is_file():
        return {tuple(key.split("|")): tuple(v) for key, v in json.loads(path.read_text()).items()}
    from demcal.diagnosis.synthetic import specimens
    from demcal.study import load
    truth = WORK / problem.name / "truth"
    truth.mkdir(parents=True, exist_ok=True)
    (truth / "study.toml").write_text(problem.study_text(None, "demcal-least-squares"))
    study = load(truth)
    measured = specimens(study, {**study.parameter_values(), **hidden}, [(t, o) for t, o, _ in problem.observables],
                         replicates=problem.specimens)
    rng = np.random.default_rng(1000 + k)
    out = {}
    for t, o, std in problem.observables:
        values = measured[(t, o)]
        if len(values) < problem.specimens:
            raise RuntimeError(f"hidden point {k}: {problem.specimens - len(values)} specimen(s) of {t} failed")
        if std is not None:
            out[(t, o)] = (float(values.mean() + rng.normal(0.0, std)), float(std))
        else:  # each specimen with its preparation and instrument scatter; the laboratory's mean and std
            lab = values * (1.0 + rng.normal(0.0, RELATIVE_STD, len(values)))
            out[(t, o)] = (float(lab.mean()), float(lab.std(ddof=1)))
    path.write_text(json.dumps({"|".join(key): v for key, v in out.items()}, indent=1) + "\n")
    return out


def run_demcal(problem: Problem, folder: Path, workers: int) -> tuple[dict, str, int]:
    """demcal's calibration: its answer, how it stopped, and its own verification stage's runs (not counted)."""
    summary = demcal("calibrate", str(folder), "--workers", str(workers))
    stopped = str(summary.get("stopped", "own rule"))
    spent = "budget" if ("budget" in stopped or "max_iterations" in stopped) else "own rule"
    own_verify = int(summary.get("runs", {}).get("verify", {}).get("runs", 0))
    return {n: float(summary["calibrated"][n]) for n in problem.names}, spent, own_verify


def run_peer(problem: Problem, method: str, folder: Path, measured: dict, seed: int, workers: int,
             python: str) -> tuple[dict, str, str]:
    instance = {"study": str(folder), "demcal": str(DEMCAL), "workers": workers, "seed": seed,
                "names": problem.names, "low": [lo for lo, _ in problem.box.values()],
                "high": [hi for _, hi in problem.box.values()],
                "observables": [[t, o] for t, o, _ in problem.observables],
                "measured": [measured[(t, o)][0] for t, o, _ in problem.observables],
                "std": [measured[(t, o)][1] for t, o, _ in problem.observables],
                "budget_points": problem.budget_points, "optuna_trials": OPTUNA_TRIALS}
    (folder / "instance.json").write_text(json.dumps(instance, indent=1) + "\n")
    (folder / "answer.json").unlink(missing_ok=True)
    # a tool restarts from its start, its runs coming back from the store: no log or ACCES history of a
    # previous attempt may count
    (folder / "evaluations.jsonl").unlink(missing_ok=True)
    for history in folder.glob("access_seed*"):
        shutil.rmtree(history)
    out = subprocess.run([python, str(HERE / "peer_tools.py"), method, str(folder / "instance.json")],
                         capture_output=True, text=True)
    if out.returncode != 0 or not (folder / "answer.json").is_file():
        raise RuntimeError(f"{method} failed ({out.returncode}): {out.stderr.strip()[-1500:]}")
    answer = json.loads((folder / "answer.json").read_text())
    return answer["answer"], answer["stopped_by"], answer["tool_version"]


def first_hit(problem: Problem, runs: list[dict], measured: dict) -> int | None:
    """Runs until the first point whose every observable (its mean over the seeds run so far) is within 2
    measurement std: a secondary count. It counts no simulation scatter (a point the tools run once has
    none), where the verification's z does, so an answer can verify although no point was a first hit."""
    seen: dict[tuple, dict[tuple[str, str], list[float]]] = {}
    for n, run in enumerate(runs, start=1):
        point = tuple(round(float(run["parameters"].get(p, math.nan)), 12) for p in problem.names)
        values = seen.setdefault(point, {})
        for t, o, _ in problem.observables:
            if run["test"] == t and o in run.get("responses", {}):
                values.setdefault((t, o), []).append(float(run["responses"][o]))
        if len(values) == len(problem.observables) and all(
                abs(np.mean(v) - measured[key][0]) <= 2.0 * measured[key][1] for key, v in values.items()):
            return n
    return None


def verify(problem: Problem, folder: Path, measured: dict, method: str, answer: dict) -> dict:
    """The harness's verification: every parameter fixed at the answer, `demcal compare` on fresh seeds."""
    check = folder / "verify"
    shutil.rmtree(check, ignore_errors=True)  # its runs are this verification's only
    check.mkdir()
    (check / "study.toml").write_text(problem.study_text(measured, method, answer=answer))
    comparison = demcal("compare", str(check), "--replicates", str(problem.verify_replicates))
    z = {e["element"]: float(e["z"]) for e in comparison["elements"]}
    return {"z": z, "runs": len(store_runs(check)), "max_abs_z": max(abs(v) for v in z.values())}


@functools.cache
def versions() -> dict:
    """demcal's version and commit and the solvers' Debian versions: one read per benchmark run."""
    out = {"demcal": metadata.version("demcal"),
           "commit": subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                    cwd=HERE).stdout.strip()}
    for package in ("liggghts", "yade"):
        got = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", package], capture_output=True, text=True)
        out[package] = got.stdout.strip() or "not installed"
    return out


def one(problem: Problem, k: int, hidden: dict, method: str, seed: int, workers: int, python: str) -> dict:
    measured = measured_set(problem, k, hidden)
    folder = WORK / problem.name / f"p{k}-{method}-s{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "study.toml").write_text(problem.study_text(measured, method))
    start = time.time()
    own_verify = 0
    if method.startswith("demcal-"):
        answer, stopped_by, own_verify = run_demcal(problem, folder, workers)
        tool_version = f"demcal {metadata.version('demcal')}"
    else:
        tool_python = python if method in PEER_TOOLS else sys.executable
        answer, stopped_by, tool_version = run_peer(problem, method, folder, measured, seed, workers, tool_python)
    runs = store_runs(folder)
    checked = verify(problem, folder, measured, method, answer)
    to_answer = len(runs) - own_verify
    return record(problem, k, hidden, method, seed, answer, checked, to_answer, stopped_by, start, tool_version,
                  first_hit_runs=first_hit(problem, runs, measured))


def record(problem: Problem, k: int, hidden: dict, method: str, seed: int, answer: dict, checked: dict,
           to_answer: int, stopped_by: str, start: float, tool_version: str, **extra) -> dict:
    """One record of results/<problem>.json: an answer, its verification and the runs to it."""
    return {"problem": problem.name, "hidden_point": k, "hidden_coded": problem.coded(hidden).round(4).tolist(),
            "method": method, "seed": seed, "runs": to_answer + checked["runs"], "runs_to_answer": to_answer,
            "verification_runs": checked["runs"], "stopped_by": stopped_by,
            "verified_max_abs_z": checked["max_abs_z"], "verified_z": checked["z"],
            "success": bool(checked["max_abs_z"] <= 2.0),
            "distance_coded": float(np.linalg.norm(problem.coded(answer) - problem.coded(hidden))),
            **extra, "answer": answer, "wall_s": round(time.time() - start, 1), "tool_version": tool_version,
            **versions()}


def reference(problem: Problem, k: int, hidden: dict) -> dict:
    """The hidden point itself verified in the same harness: what the best answer can reach on fresh
    seeds against the measured set (its noise and its specimens' luck included). Not a tool: no runs
    to an answer, never in a method's row."""
    measured = measured_set(problem, k, hidden)
    folder = WORK / problem.name / f"p{k}-{REFERENCE}"
    folder.mkdir(parents=True, exist_ok=True)
    start = time.time()
    checked = verify(problem, folder, measured, REFERENCE, hidden)
    return record(problem, k, hidden, REFERENCE, 0, hidden, checked, 0, "-", start, "-", first_hit_runs=None,
                  measured={"|".join(key): v for key, v in measured.items()})


def save(path: Path, records: list[dict]) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(records, indent=1) + "\n")
    tmp.replace(path)  # each finished record at once


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--problems", default=",".join(PROBLEMS))
    p.add_argument("--methods", default=",".join(METHODS))
    p.add_argument("--points", default="1,2,3,4,5", help="hidden points, 1-based")
    p.add_argument("--seed", type=int, default=1, help="the stochastic tools' seed")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--peers-python", default=str(HERE.parent / ".peers" / "bin" / "python"))
    a = p.parse_args()
    for name in a.problems.split(","):
        if name not in PROBLEMS:
            print(f"error: --problems: no problem {name!r} (allowed: {', '.join(PROBLEMS)})", file=sys.stderr)
            return 2
    for method in a.methods.split(","):
        if method not in METHODS:
            print(f"error: --methods: no method {method!r} (allowed: {', '.join(METHODS)})", file=sys.stderr)
            return 2
    allowed = [str(k) for k in range(1, HIDDEN_POINTS + 1)]
    for point in a.points.split(","):
        if point.strip() not in allowed:
            print(f"error: --points: no hidden point {point!r} (allowed: {', '.join(allowed)})", file=sys.stderr)
            return 2
    if any(m in PEER_TOOLS for m in a.methods.split(",")) and not Path(a.peers_python).is_file():
        print(f"error: --peers-python: {a.peers_python} does not exist (make it: python3 -m venv .peers && "
              ".peers/bin/pip install grainlearning==2.0.5 coexist==0.3.2)", file=sys.stderr)
        return 2
    for name in a.problems.split(","):
        problem = PROBLEMS[name]
        path = RESULTS / f"{name}.json"
        hidden = problem.hidden_points()
        for k in (int(v) for v in a.points.split(",")):
            records = json.loads(path.read_text()) if path.is_file() else []
            if not any(r["hidden_point"] == k and r["method"] == REFERENCE for r in records):
                try:
                    ref = reference(problem, k, hidden[k - 1])
                except RuntimeError as e:
                    print(f"{name} point {k}: {e}", flush=True)
                    continue
                save(path, records + [ref])
                print(f"{name} point {k}: the hidden point itself verifies with max |z| "
                      f"{ref['verified_max_abs_z']:.2f}", flush=True)
            for method in a.methods.split(","):
                records = json.loads(path.read_text()) if path.is_file() else []
                if any(r["hidden_point"] == k and r["method"] == method and r["seed"] == a.seed for r in records):
                    continue
                try:
                    done = one(problem, k, hidden[k - 1], method, a.seed, a.workers, a.peers_python)
                except RuntimeError as e:
                    print(f"{name} point {k} {method}: {e}", flush=True)
                    continue
                save(path, records + [done])
                print(f"{name} point {k} {method}: {done['runs']} runs ({done['stopped_by']}), verified max |z| "
                      f"{done['verified_max_abs_z']:.2f}, distance {done['distance_coded']:.2f}, "
                      f"{done['wall_s']:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
