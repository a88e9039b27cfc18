"""Sample efficiency of demcal's calibration methods on a problem with a known answer.

    .venv/bin/python benchmarks/sample_efficiency.py [--seeds 3] [--methods doe,least_squares,tpe,cmaes,surrogate]

Problem: three parameters (restitution_pw, friction_pw, rolling_friction_pw) behind three observables
of two small real LIGGGHTS tests (a drop test's restitution, an inclined plane's sliding and rolling
onset angles). The "measurements" are the model at a hidden point (0.55, 0.35, 0.08), averaged over
seeds 501-503, plus Gaussian noise of the stated std. Each method starts from an empty store and runs
until its own stopping rule says every target is within its uncertainty (or its budget ends); the
table gives the solver runs it used and the final worst |z| at verification (new seeds), median and
range over --seeds repetitions with different method seeds (and noise draws).

The peer tools ACCES (coexist) and GrainLearning are not wired in yet: see the README's status.
"""
from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from studies import GLASS_BEADS, hertz_mindlin

HIDDEN = {"restitution_pw": 0.55, "friction_pw": 0.35, "rolling_friction_pw": 0.08}
STDS = {("drop", "restitution_velocity"): 0.01, ("incline", "sliding_onset_angle_deg"): 0.5,
        ("incline", "rolling_onset_angle_deg"): 0.5}

STUDY = """
[study]
name = "efficiency"
""" + GLASS_BEADS + hertz_mindlin('["rolling_resistance"]') + """[parameters]
restitution_pw = { low = 0.3, high = 0.8 }
friction_pw = { low = 0.2, high = 0.6 }
rolling_friction_pw = { low = 0.0, high = 0.2 }
restitution_pp = 0.5
friction_pp = 0.5
rolling_friction_pp = 0.0
[[tests]]
name = "drop"
geometry = "drop_test"
solver = "liggghts"
timeout_s = 120
[tests.conditions]
drop_height_mm = 20.0
[tests.measurements]
restitution_velocity = { value = DROP, std = 0.01, n = 10 }
[[tests]]
name = "incline"
geometry = "inclined_plane"
solver = "liggghts"
timeout_s = 120
[tests.conditions]
angle_step_deg = 0.5
max_angle_deg = 40.0
[tests.measurements]
sliding_onset_angle_deg = { value = SLIDING, std = 0.5, n = 5 }
rolling_onset_angle_deg = { value = ROLLING, std = 0.5, n = 5 }
[calibration]
targets = ["drop.restitution_velocity", "incline.sliding_onset_angle_deg", "incline.rolling_onset_angle_deg"]
verify_replicates = 2
METHOD
"""

METHODS = {
    "doe": 'method = "doe"\n[calibration.rsm]\ndesign = "box_behnken"',
    "least_squares": 'method = "least_squares"',
    "tpe": 'method = "optuna"\n[calibration.optuna]\nsampler = "tpe"\ntrials = 200\nseed = SEED',
    "cmaes": 'method = "optuna"\n[calibration.optuna]\nsampler = "cmaes"\ntrials = 200\nseed = SEED',
    "surrogate": 'method = "surrogate"\n[calibration.surrogate]\nsamples = 30\niterations = 4\nseed = SEED',
}


def measurements(root: Path, noise_seed: int) -> dict:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    from demcal.diagnosis.synthetic import synthetic_measurements
    from demcal.study import load
    folder = root / "truth"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "study.toml").write_text(STUDY.replace("DROP", "0.5").replace("SLIDING", "20").replace(
        "ROLLING", "5").replace("METHOD", 'method = "least_squares"'))
    truth = load(folder)
    return synthetic_measurements(truth, {**truth.parameter_values(), **HIDDEN}, STDS, noise_seed=noise_seed)


def run_method(root: Path, method: str, seed: int, measured: dict) -> dict:
    folder = root / f"{method}-{seed}"
    folder.mkdir(parents=True)
    text = STUDY.replace("DROP", f"{measured[('drop', 'restitution_velocity')]:.5f}")
    text = text.replace("SLIDING", f"{measured[('incline', 'sliding_onset_angle_deg')]:.4f}")
    text = text.replace("ROLLING", f"{measured[('incline', 'rolling_onset_angle_deg')]:.4f}")
    (folder / "study.toml").write_text(text.replace("METHOD", METHODS[method].replace("SEED", str(seed))))
    out = subprocess.run([sys.executable, "-m", "demcal.cli", "calibrate", str(folder), "--json", "--quiet"],
                         capture_output=True, text=True)
    if out.returncode != 0:
        return {"runs": None, "worst_z": None, "error": out.stderr.strip().splitlines()[-1:]}
    summary = json.loads(out.stdout)
    runs = sum(stage["runs"] for stage in summary["runs"].values())
    worst = max(abs(v["z"]) for v in summary["verification"].values())
    return {"runs": runs, "worst_z": worst, "calibrated": summary["calibrated"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--methods", default=",".join(METHODS))
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="demcal-efficiency-"))
    results = {m: [] for m in args.methods.split(",")}
    for seed in range(1, args.seeds + 1):
        measured = measurements(root / f"m{seed}", noise_seed=seed)
        print(f"seed {seed}: measured " + ", ".join(f"{t}.{o} {v:.4g}" for (t, o), v in measured.items()), flush=True)
        for method in results:
            r = run_method(root / f"m{seed}", method, seed, measured)
            results[method].append(r)
            print(f"  {method:14s} runs {r['runs']}, worst |z| at verification {r['worst_z']}", flush=True)
    print("\n| method | solver runs (median, range) | worst verified abs(z) (median, range) |\n|---|---|---|")
    for method, rs in results.items():
        runs = [r["runs"] for r in rs if r["runs"] is not None]
        zs = [r["worst_z"] for r in rs if r["worst_z"] is not None]
        if runs:
            print(f"| {method} | {statistics.median(runs):g} ({min(runs)}-{max(runs)}) | "
                  f"{statistics.median(zs):.2f} ({min(zs):.2f}-{max(zs):.2f}) |")
        else:
            print(f"| {method} | failed: {rs[0].get('error')} | |")
    shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
