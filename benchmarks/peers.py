"""The peer tools on benchmarks/sample_efficiency.py's problem, driving demcal's runner.

ACCES (PyPI `coexist`, CMA-ES) and GrainLearning (PyPI `grainlearning`, sequential Monte Carlo) pin
their own numpy, so they live in their own virtual environment and call demcal's runner through the
`demcal batch` command line (the same store, cache and solvers as demcal's own methods):

    python3 -m venv .peers && .peers/bin/pip install coexist grainlearning pandas
    .peers/bin/python benchmarks/peers.py [--seeds 3] [--demcal .venv/bin/demcal]

Counted for each tool: the solver runs until the first evaluated point whose every observable is
within its measurement std (|z| <= 1) — the most favourable count for the tool, since it does not wait
for the tool's own stopping rule; demcal's methods are counted to their own stopping rule. A tool that
reaches no such point within --budget runs is reported as such.
"""
from __future__ import annotations

import argparse
import csv
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from sample_efficiency import HIDDEN, STDS, STUDY  # noqa: E402

NAMES = list(HIDDEN)
LOW, HIGH = [0.3, 0.2, 0.0], [0.8, 0.6, 0.2]
OBSERVABLES = [("drop", "restitution_velocity"), ("incline", "sliding_onset_angle_deg"),
               ("incline", "rolling_onset_angle_deg")]


class Evaluations:
    """Points evaluated through `demcal batch`; keeps the order to find the first success."""

    def __init__(self, demcal: str, study: Path, measured: dict, log: Path):
        self.demcal, self.study, self.measured, self.log = demcal, study, measured, log

    def run(self, points: list[list[float]], tag: str) -> list[list[float] | None]:
        table = self.study / f"points-{tag}.csv"
        with open(table, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(NAMES)
            writer.writerows(points)
        out = self.study / f"results-{tag}.csv"
        subprocess.run([self.demcal, "batch", str(self.study), "--table", str(table), "--out", str(out), "--quiet"],
                       capture_output=True)
        rows = list(csv.DictReader(open(out)))
        values = []
        for i in range(len(points)):
            mine = {r["test"]: r for r in rows if int(r["row"]) == i + 1}
            try:
                v = [float(mine[t][o]) for t, o in OBSERVABLES]
            except (KeyError, ValueError):
                v = None
            values.append(v)
            z = None if v is None else [(a - self.measured[k]) / STDS[k] for a, k in zip(v, OBSERVABLES)]
            with open(self.log, "a") as handle:
                handle.write(json.dumps({"point": points[i], "values": v, "z": z}) + "\n")
        return values


def runs_to_success(log: Path) -> int | None:
    n = 0
    for line in log.read_text().splitlines():
        n += len(OBSERVABLES) - 1  # two tests per point: drop + incline
        z = json.loads(line)["z"]
        if z is not None and all(abs(v) <= 1.0 for v in z):
            return n
    return None


def grainlearning(ev: Evaluations, seed: int, budget: int) -> int | None:
    import numpy as np
    from grainlearning import BayesianCalibration
    from grainlearning.dynamic_systems import DynamicSystem
    np.random.seed(seed)
    state = {"k": 0}

    def callback(calib):
        samples = calib.system.param_data
        got = ev.run([list(map(float, p)) for p in samples], f"gl-{seed}-{state['k']}")
        state["k"] += 1
        data = np.array([[[x] for x in (v if v is not None else [1e9] * 3)] for v in got])
        calib.system.set_sim_data(data)
        if runs_to_success(ev.log) is not None or 2 * sum(1 for _ in ev.log.open()) >= budget:
            raise StopIteration

    calibration = BayesianCalibration.from_dict({
        "num_iter": 50, "callback": callback, "error_tol": 0.0,
        "system": {"system_type": DynamicSystem, "param_names": NAMES, "param_min": LOW, "param_max": HIGH,
                   "num_samples": 15, "obs_data": [[ev.measured[k]] for k in OBSERVABLES], "ctrl_data": [1],
                   "obs_names": [o for _, o in OBSERVABLES], "inv_obs_weight": [1 / STDS[k] ** 2 for k in OBSERVABLES],
                   "sim_name": "demcal"},
        "inference": {"Bayes_filter": {"ess_target": 0.3}, "sampling": {"max_num_components": 2, "random_state": seed}},
        "save_fig": -1})
    try:
        calibration.run()
    except StopIteration:
        pass
    return runs_to_success(ev.log)


ACCES_SCRIPT = '''
# ACCESS PARAMETERS START
import coexist
parameters = coexist.create_parameters(variables={names!r}, minimums={low!r}, maximums={high!r})
access_id = 0
# ACCESS PARAMETERS END
import json, sys
sys.path.insert(0, {here!r})
from peers import Evaluations
ev = Evaluations({demcal!r}, __import__("pathlib").Path({study!r}), {{tuple(k.split("|")): v for k, v in
                 json.loads({measured!r}).items()}}, __import__("pathlib").Path({log!r}))
(v,) = ev.run([list(map(float, parameters["value"]))], "acces-" + str(access_id))
measured = json.loads({measured!r})
error = 1e9 if v is None else sum(((a - measured[k]) / s) ** 2 for a, k, s in zip(v, {keys!r}, {stds!r}))
'''


def acces(ev: Evaluations, seed: int, budget: int) -> int | None:
    keys = [f"{t}|{o}" for t, o in OBSERVABLES]
    script = ev.study / "acces_sim.py"
    script.write_text(ACCES_SCRIPT.format(names=NAMES, low=LOW, high=HIGH, here=str(HERE), demcal=ev.demcal,
                                          study=str(ev.study), measured=json.dumps({f"{t}|{o}": v for (t, o), v in
                                                                                    ev.measured.items()}),
                                          log=str(ev.log), keys=keys, stds=[STDS[k] for k in OBSERVABLES]))
    driver = ev.study / "acces_driver.py"
    driver.write_text(f"import coexist\ncoexist.Access({str(script)!r}).learn(num_solutions=8, target_sigma=0.05, "
                      f"random_seed={seed}, verbose=0)\n")
    process = subprocess.Popen([sys.executable, str(driver)], cwd=ev.study, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    while process.poll() is None:  # ACCES runs until its own sigma target: stop it at the first success
        time.sleep(1.0)
        if ev.log.exists() and (runs_to_success(ev.log) is not None or 2 * len(ev.log.read_text().splitlines())
                                >= budget):
            process.kill()
    return runs_to_success(ev.log) if ev.log.exists() else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--budget", type=int, default=600, help="solver runs after which a tool counts as failed")
    parser.add_argument("--demcal", default=str(HERE.parent / ".venv" / "bin" / "demcal"))
    parser.add_argument("--tools", default="acces,grainlearning")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="demcal-peers-"))
    tools = {"acces": acces, "grainlearning": grainlearning}
    counts = {t: [] for t in args.tools.split(",")}
    for seed in range(1, args.seeds + 1):
        measured = json.loads(subprocess.run([str(HERE.parent / ".venv" / "bin" / "python"), "-c",
                                              "import json, sys; sys.path.insert(0, %r); import sample_efficiency as s; "
                                              "from pathlib import Path; import tempfile; "
                                              "m = s.measurements(Path(tempfile.mkdtemp()), %d); "
                                              "print(json.dumps({'|'.join(k): v for k, v in m.items()}))"
                                              % (str(HERE), seed)], capture_output=True, text=True,
                                             check=True).stdout)
        measured = {tuple(k.split("|")): v for k, v in measured.items()}
        for tool in counts:
            study = root / f"{tool}-{seed}"
            study.mkdir()
            text = STUDY.replace("DROP", f"{measured[('drop', 'restitution_velocity')]:.5f}")
            text = text.replace("SLIDING", f"{measured[('incline', 'sliding_onset_angle_deg')]:.4f}")
            text = text.replace("ROLLING", f"{measured[('incline', 'rolling_onset_angle_deg')]:.4f}")
            (study / "study.toml").write_text(text.replace("METHOD", 'method = "least_squares"'))
            ev = Evaluations(args.demcal, study, measured, study / "evaluations.jsonl")
            n = tools[tool](ev, seed, args.budget)
            counts[tool].append(n)
            print(f"seed {seed}: {tool} reached every |z| <= 1 after {n} solver runs", flush=True)
    print("\n| tool | solver runs to the first point within the stds (median, range) |\n|---|---|")
    for tool, ns in counts.items():
        ok = [n for n in ns if n is not None]
        text = f"{statistics.median(ok):g} ({min(ok)}-{max(ok)})" if ok else "none within budget"
        print(f"| {tool} | {text}; {len(ns) - len(ok)} of {len(ns)} never within {args.budget} runs |")
    shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
