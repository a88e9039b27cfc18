"""The peer tools of the peer benchmark, each driving demcal's runner as a user would wire it by hand.

    python peer_tools.py TOOL INSTANCE.json      (TOOL: grainlearning, grainlearning-2x, acces, optuna-tpe,
                                                  optuna-cmaes)

GrainLearning (PyPI `grainlearning`) and ACCES (PyPI `coexist`) pin their own numpy, so they run in their
own virtual environment (peer_benchmark.py --peers-python); Optuna runs in demcal's. This file imports
nothing of demcal's: every point a tool asks for is run by `demcal batch` on the instance's study (its own
store, one seed per point and test: what a user of these tools runs), and logged, one JSON line per
point, to STUDY/evaluations.jsonl. The tool's own final answer is written to STUDY/answer.json; the
harness verifies it on fresh seeds.

INSTANCE.json: {"study", "demcal", "workers", "seed", "names", "low", "high", "observables" ([test,
observable] pairs), "measured", "std", "budget_points", "optuna_trials"}.
"""
from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from importlib import metadata
from math import log
from pathlib import Path


class BudgetSpent(Exception):
    """The tool asked for more points than the benchmark's budget."""


class Evaluations:
    """Points run through `demcal batch`; each point's observables and z = (simulated - measured) / std."""

    def __init__(self, instance: dict):
        self.i = instance
        self.study = Path(instance["study"])
        self.log = self.study / "evaluations.jsonl"

    def points(self) -> list[dict]:
        return [json.loads(line) for line in self.log.read_text().splitlines()] if self.log.exists() else []

    def run(self, points: list[list[float]]) -> list[list[float] | None]:
        if len(self.points()) + len(points) > self.i["budget_points"]:
            raise BudgetSpent  # nothing of a batch that would pass the budget is run
        table, out = self.study / f"points-{time.time_ns()}.csv", self.study / f"results-{time.time_ns()}.json"
        with open(table, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(self.i["names"])
            writer.writerows([[repr(float(v)) for v in p] for p in points])
        with open(out, "w") as handle:
            subprocess.run([self.i["demcal"], "batch", str(self.study), "--table", str(table), "--workers",
                            str(self.i["workers"]), "--json", "--quiet"], stdout=handle, stderr=subprocess.DEVNULL)
        rows = json.loads(out.read_text() or '{"rows": []}')["rows"]
        values = []
        for index, point in enumerate(points, start=1):
            mine = {r["test"]: r for r in rows if int(r["row"]) == index}
            try:
                v = [float(mine[t][o]) for t, o in self.i["observables"]]
            except (KeyError, TypeError, ValueError):
                v = None  # a failed run: the tool is told the point is as bad as can be
            z = self.z(v)
            values.append(v)
            with open(self.log, "a") as handle:
                handle.write(json.dumps({"point": [float(x) for x in point], "values": v, "z": z}) + "\n")
        table.unlink(missing_ok=True)
        out.unlink(missing_ok=True)
        return values

    def z(self, v: list[float] | None) -> list[float] | None:
        return None if v is None else [(a - m) / s for a, m, s in zip(v, self.i["measured"], self.i["std"])]

    def chi2(self, v: list[float] | None) -> float:
        z = self.z(v)
        return 1e12 if z is None else sum(x * x for x in z)

    def best(self) -> list[float]:
        """The evaluated point with the lowest sum of z^2 (for tools whose answer is their best evaluation)."""
        done = [p for p in self.points() if p["z"] is not None]
        return min(done, key=lambda p: sum(z * z for z in p["z"]))["point"]


def grainlearning(ev: Evaluations, scale: int) -> tuple[list[float], str]:
    """GrainLearning 2.0 as its DEM tutorial configures it (tutorials/physics_based/DEM_triaxial_compression/
    triax_calibration.py: num_samples = int(5 d ln d), num_iter 5, scale_cov_with_max, a Gaussian mixture
    of up to 5 components, tied covariance, slice sampling); `scale` 2 doubles the ensemble.
    inv_obs_weight is the inverse weight (the covariance is sigma x inv_obs_weight x obs^2), so (std /
    obs)^2 weighs each observable by its measurement std, as z does. Its stopping rule error_tol bounds the
    best sample's error, which for one-step data is the mean absolute error over the observables divided by
    the range of the observed values (BayesianCalibration.compute_errors); here it is that same error for
    a sample one measurement std off on every observable. The tutorial's 0.1 stopped it on its first
    ensemble (smoke problem, hidden point 1: after 16 points, at a point 12.9 stds off)."""
    import numpy as np
    from grainlearning import BayesianCalibration
    from grainlearning.dynamic_systems import DynamicSystem

    i = ev.i
    d, d_obs = len(i["names"]), len(i["measured"])
    state = {"spent": False}

    def callback(calib):
        try:
            got = ev.run([list(map(float, p)) for p in calib.system.param_data])
        except BudgetSpent:
            state["spent"] = True
            raise
        bad = [m * 10.0 + 1e3 for m in i["measured"]]
        calib.system.set_sim_data(np.array([[[x] for x in (v if v is not None else bad)] for v in got]))

    calibration = BayesianCalibration.from_dict({
        "num_iter": 5, "callback": callback,
        "error_tol": (sum(i["std"]) / d_obs) / ((max(i["measured"]) - min(i["measured"])) or 1.0),
        "system": {"system_type": DynamicSystem, "param_names": i["names"], "param_min": i["low"],
                   "param_max": i["high"], "num_samples": scale * int(5 * d * log(d)),
                   "obs_data": [[m] for m in i["measured"]], "ctrl_data": [1.0],
                   "obs_names": [f"{t}.{o}" for t, o in i["observables"]],
                   "inv_obs_weight": [(s / m) ** 2 if m else s ** 2 for s, m in zip(i["std"], i["measured"])],
                   "sim_name": "demcal"},
        "inference": {"Bayes_filter": {"scale_cov_with_max": True},
                      "sampling": {"max_num_components": 5, "covariance_type": "tied", "slice_sampling": True,
                                   "random_state": i["seed"]}},
        "save_fig": -1, "threads": 1})
    np.random.seed(i["seed"])
    try:
        calibration.run()
    except BudgetSpent:
        pass
    if state["spent"] and calibration.curr_iter == 0:
        return ev.best(), "budget"
    return [float(v) for v in calibration.get_most_prob_params()], "budget" if state["spent"] else "own rule"


ACCES_SCRIPT = '''
# ACCESS PARAMETERS START
import coexist
parameters = coexist.create_parameters(variables={names!r}, minimums={low!r}, maximums={high!r})
access_id = 0
# ACCESS PARAMETERS END
import json, sys
sys.path.insert(0, {here!r})
from peer_tools import Evaluations, BudgetSpent
ev = Evaluations(json.loads({instance!r}))
try:
    (v,) = ev.run([list(map(float, parameters["value"]))])
except BudgetSpent:
    v = None
error = ev.chi2(v)
'''


def acces(ev: Evaluations) -> tuple[list[float], str]:
    """ACCES (coexist 0.3) with its defaults (Access(script).learn(): num_solutions 8, target_sigma 0.1),
    error = sum of z^2 as its multi-observable examples combine errors; each evaluation one `demcal batch`
    call. It stops itself when CMA-ES's sigma falls below its target; at the budget it is stopped and its
    best evaluation is its answer."""
    i = ev.i
    script = ev.study / "acces_simulation.py"
    script.write_text(ACCES_SCRIPT.format(names=i["names"], low=i["low"], high=i["high"],
                                          here=str(Path(__file__).resolve().parent), instance=json.dumps(i)))
    driver = ev.study / "acces_driver.py"
    driver.write_text("import coexist\n"
                      f"access = coexist.Access({str(script)!r})\n"
                      f"access.learn(random_seed={i['seed']}, verbose=0)\n")
    process = subprocess.Popen([sys.executable, str(driver)], cwd=ev.study, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    while process.poll() is None:
        time.sleep(2.0)
        if len(ev.points()) >= i["budget_points"]:  # its next evaluation would be refused
            process.kill()
            process.wait()
            return ev.best(), "budget"
    return ev.best(), "own rule"


def optuna_search(ev: Evaluations, sampler_name: str) -> tuple[list[float], str]:
    """Optuna with its defaults, as a user wiring it to a solver by hand would: the sampler's default
    settings (seeded), objective the sum of z^2, study.optimize(n_trials=100) as Optuna's own first
    example; the best trial is the answer. It has no stopping rule of its own: the trials are its budget."""
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    i = ev.i
    sampler = {"tpe": optuna.samplers.TPESampler, "cmaes": optuna.samplers.CmaEsSampler}[sampler_name](
        seed=i["seed"])
    study = optuna.create_study(sampler=sampler)

    def objective(trial):
        point = [trial.suggest_float(n, lo, hi) for n, lo, hi in zip(i["names"], i["low"], i["high"])]
        (v,) = ev.run([point])
        return ev.chi2(v)

    try:
        study.optimize(objective, n_trials=i["optuna_trials"])
    except BudgetSpent:
        pass
    return [study.best_params[n] for n in i["names"]], "budget"


TOOLS = {
    "grainlearning": (lambda ev: grainlearning(ev, 1), "grainlearning"),
    "grainlearning-2x": (lambda ev: grainlearning(ev, 2), "grainlearning"),
    "acces": (acces, "coexist"),
    "optuna-tpe": (lambda ev: optuna_search(ev, "tpe"), "optuna"),
    "optuna-cmaes": (lambda ev: optuna_search(ev, "cmaes"), "optuna"),
}


def main() -> int:
    if len(sys.argv) != 3 or sys.argv[1] not in TOOLS:
        print(f"usage: peer_tools.py {{{','.join(TOOLS)}}} INSTANCE.json", file=sys.stderr)
        return 2
    run, package = TOOLS[sys.argv[1]]
    ev = Evaluations(json.loads(Path(sys.argv[2]).read_text()))
    answer, stopped_by = run(ev)
    (ev.study / "answer.json").write_text(json.dumps({
        "answer": dict(zip(ev.i["names"], map(float, answer))), "stopped_by": stopped_by,
        "points": len(ev.points()), "tool_version": f"{package} {metadata.version(package)}"}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
