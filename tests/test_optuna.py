"""Optuna calibration: the objectives against hand-computed values, and real-solver runs: a tiny
calibration reaching its known answer, failed runs as FAIL trials, resume after a SIGKILL."""
from __future__ import annotations

import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import DROP_STUDY, demcal, write_study

from demcal.evaluation import objectives

HIDDEN_RESTITUTION_PW = 0.62  # made 0.6148 on this drop test (test_calibrate_real uses the same study)


def test_thesis_deviation_by_hand():
    # measured: peak (2, 4); simulated: peak (3, 5); x range over both 0..4, y range 0..5
    mx, my = [0, 1, 2, 3, 4], [0, 2, 4, 3, 2]
    sx, sy = [0, 1.5, 3], [0, 2.5, 5]
    d = objectives.thesis_deviation(sx, sy, mx, my, weights=(300, 10))
    assert d["d_scaled"] == pytest.approx(math.hypot(1 / 4, 1 / 5))
    # the measured curve on the simulated abscissae: 0, 3.0, 3.0 -> errors 0, 0.5, 2
    assert d["rmse"] == pytest.approx(math.sqrt((0 + 0.25 + 4) / 3))
    assert d["deviation"] == pytest.approx(300 * d["d_scaled"] + 10 * d["rmse"])


def test_curve_rmse_on_the_measured_abscissae_and_scalar_errors():
    # simulated y = x on 0..2; measured at 0, 1, 2, 3 (3 lies outside the simulated curve: left out)
    assert objectives.curve_rmse([0, 2], [0, 2], [0, 1, 2, 3], [0, 2, 2, 9]) == pytest.approx(math.sqrt(1 / 3))
    assert objectives.curve_rmse([0, 1], [0, 1], [5, 6], [0, 0]) == math.inf
    assert objectives.relative_error(9.0, 10.0) == pytest.approx(0.1)
    assert objectives.scaled_error(9.0, 10.0, 0.5) == pytest.approx(-2.0)


OPTUNA_DROP = "[study]\nname = \"optuna-drop\"\n" + DROP_STUDY.replace("[[tests]]", """[parameters]
restitution_pw = { low = 0.3, high = 0.8 }
friction_pw = { low = 0.2, high = 0.8 }
restitution_pp = 0.5
friction_pp = 0.5

[[tests]]""") + """timeout_s = 120

[tests.conditions]
drop_height_mm = 50.0

[tests.measurements]
restitution_velocity = { value = 0.6148, std = 0.01, n = 10 }

[calibration]
method = "optuna"
targets = ["drop.restitution_velocity"]
verify_replicates = 2

[calibration.optuna]
OPTIONS
"""


@pytest.mark.solver
@pytest.mark.browser
def test_tiny_optuna_calibration_reaches_the_hidden_restitution(tmp_path):
    study = write_study(tmp_path / "drop", OPTUNA_DROP.replace("OPTIONS", "trials = 30\nseed = 3"))
    summary = __import__("json").loads(demcal("calibrate", str(study), "--json", "--quiet", check=True).stdout)
    from demcal.calibrate.optuna_search import OptunaSummary
    assert not OptunaSummary.from_json(summary).undeclared()  # its record declares every field written
    assert abs(summary["calibrated"]["restitution_pw"] - HIDDEN_RESTITUTION_PW) < 0.03, summary["calibrated"]
    assert summary["verification"]["drop.restitution_velocity"]["within_uncertainty"]
    assert (study / "calibration" / "optuna.db").is_file()
    assert "within 1 measurement std" in summary["stopped"] or "trials" in summary["stopped"]
    from browser import look_at
    report = __import__("json").loads(demcal("report", str(study), "--json", "--quiet", check=True).stdout)
    assert {"optuna_history", "optuna_parallel", "optuna_importance", "parity"} <= set(report["figures"]), report
    assert "best_trials" in report["tables"]
    seen = look_at(study / "report" / "report.html", tmp_path / "report-optuna.png", height_px=5000)
    assert seen["loaded"] == seen["total"] == len(report["figures"]), seen


@pytest.mark.solver
def test_failed_runs_are_fail_trials_with_their_reason(tmp_path):
    """A timeout so short that every run fails: every trial is a FAIL trial with the reason, and the
    calibration ends with a clear message instead of a traceback."""
    import optuna
    text = OPTUNA_DROP.replace("OPTIONS", "trials = 4\nseed = 1").replace("timeout_s = 120", "timeout_s = 0.01")
    study = write_study(tmp_path / "drop", text.replace("verify_replicates = 2", "verify_replicates = 2\n"
                                                         "max_failed_fraction = 1.0"))
    result = demcal("calibrate", str(study), "--quiet")
    assert result.returncode == 2 and "every Optuna trial failed" in result.stderr, result.stderr
    stored = optuna.load_study(study_name="optuna-drop-base",
                               storage=f"sqlite:///{study / 'calibration' / 'optuna.db'}")
    assert len(stored.trials) == 4
    assert all(t.state.name == "FAIL" and "timeout" in t.user_attrs["failure"] for t in stored.trials)


OPEN_AT_ONCE = """
import sys, time
import optuna
from demcal.calibrate.optuna_search import open_storage
opener, url, start = sys.argv[1], sys.argv[2], float(sys.argv[3])
while time.time() < start:  # every process opens the new database in the same instant
    pass
storage = open_storage(url) if opener == "demcal" else optuna.storages.RDBStorage(url)
optuna.create_study(study_name="s", storage=storage, load_if_exists=True)
"""


def _open_at_once(opener: str, db, processes: int = 6) -> int:
    """How many of `processes` fail to open one fresh SQLite storage when all open it together."""
    start = time.time() + 3.0  # after every interpreter has imported optuna
    launched = [subprocess.Popen([sys.executable, "-c", OPEN_AT_ONCE, opener, f"sqlite:///{db}", str(start)],
                                 stderr=subprocess.PIPE) for _ in range(processes)]
    return sum(p.wait() != 0 for p in launched)


def test_processes_opening_a_new_storage_together_all_succeed(tmp_path):
    """Optuna's own first open races (optuna/optuna#1092): this made the killed-calibration test fail
    when its polling opened the database while the calibration created it. open_storage retries."""
    assert _open_at_once("demcal", tmp_path / "together.db") == 0


@pytest.mark.solver
def test_a_killed_optuna_calibration_resumes_from_its_storage(tmp_path):
    import optuna
    study = write_study(tmp_path / "drop", OPTUNA_DROP.replace("OPTIONS", "trials = 24\nseed = 2\n"
                                                                "tolerance_z = 0.001"))
    db = study / "calibration" / "optuna.db"
    process = subprocess.Popen([sys.executable, "-m", "demcal.cli", "calibrate", str(study), "--quiet", "--workers", "1"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 600  # a wait for a state, not a time limit: a slow machine only waits longer
    completed = 0
    while time.monotonic() < deadline and completed < 6 and process.poll() is None:
        time.sleep(0.2)
        if db.is_file():
            try:
                completed = sum(1 for t in optuna.load_study(study_name="optuna-drop-base",
                                                             storage=f"sqlite:///{db}").trials
                                if t.state.name == "COMPLETE")
            except Exception:  # the study is being created
                completed = 0
    assert process.poll() is None, process.stderr.read().decode()
    process.send_signal(signal.SIGKILL)
    process.wait()
    before = {t.number: t.state.name for t in optuna.load_study(study_name="optuna-drop-base",
                                                                storage=f"sqlite:///{db}").trials}
    assert 6 <= sum(1 for s in before.values() if s == "COMPLETE") < 24

    summary = __import__("json").loads(demcal("calibrate", str(study), "--json", "--quiet", check=True).stdout)
    after = optuna.load_study(study_name="optuna-drop-base", storage=f"sqlite:///{db}").trials
    assert len([t for t in after if t.state.name in ("COMPLETE", "FAIL")]) == 24
    for number, state in before.items():  # the trials completed before the kill are kept as they were
        if state == "COMPLETE":
            assert after[number].state.name == "COMPLETE"
    interrupted = [n for n, s in before.items() if s == "RUNNING"]
    assert all(after[n].state.name == "FAIL" for n in interrupted)
    values = [t.params["restitution_pw"] for t in after if t.state.name == "COMPLETE"]
    assert len(values) == len(set(values)), "a point was tried twice (the resumed sampler repeated itself)"
    assert summary["runs"]["trials"]["started"] <= 24 - sum(1 for s in before.values() if s == "COMPLETE")
    assert np.isfinite(summary["objective"])


def test_surrogate_recovers_a_known_smooth_functions_optimum():
    """Train on 40 Latin-hypercube samples of a smooth two-output function; the search over the
    network must find the input that produces the target outputs (known: x* = (0.3, -0.5))."""
    from scipy.stats import qmc

    from demcal.calibrate.surrogate import fit_network, search

    def f(x):
        return np.column_stack([x[:, 0] ** 2 + 0.5 * x[:, 1], np.sin(1.5 * x[:, 0]) - x[:, 1]])
    X = qmc.scale(qmc.LatinHypercube(2, seed=4).random(40), [-1, -1], [1, 1])
    fit = fit_network(X, f(X), seed=0)
    assert min(fit["r_test"]) > 0.99 and fit["hidden_size"] in range(3, 13)
    x_true = np.array([[0.3, -0.5]])
    x_star, cost = search(fit["model"], f(x_true)[0], np.array([0.01, 0.01]), 2, seed=0)
    assert np.allclose(x_star, x_true[0], atol=0.05), x_star


SURROGATE_DROP = OPTUNA_DROP.replace('method = "optuna"', 'method = "surrogate"').replace(
    "[calibration.optuna]\nOPTIONS", "[calibration.surrogate]\nsamples = 16\niterations = 3")


@pytest.mark.solver
def test_tiny_surrogate_calibration_reaches_the_hidden_restitution(tmp_path):
    study = write_study(tmp_path / "drop", SURROGATE_DROP)
    summary = __import__("json").loads(demcal("calibrate", str(study), "--json", "--quiet", check=True).stdout)
    from demcal.calibrate.surrogate import SurrogateSummary
    assert not SurrogateSummary.from_json(summary).undeclared()
    assert abs(summary["calibrated"]["restitution_pw"] - HIDDEN_RESTITUTION_PW) < 0.03, summary
    assert summary["verification"]["drop.restitution_velocity"]["within_uncertainty"]
    assert summary["r_test"]["drop.restitution_velocity"] > 0.9


def test_a_sampler_whose_package_is_missing_is_refused_before_any_run(monkeypatch, tmp_path):
    """Optuna imports torch (gp) and cmaes only when it first samples, i.e. after solver runs would have
    started: demcal checks for them when it makes the sampler, before any trial."""
    import importlib.util

    from demcal.calibrate import optuna_search
    from demcal.errors import StudyInvalid
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name in ("torch", "cmaes")
                        else real(name, *a))
    for sampler, package in (("gp", "torch"), ("cmaes", "cmaes")):
        with pytest.raises(StudyInvalid) as info:
            optuna_search._sampler(sampler, 0)
        assert f"needs the package '{package}'" in str(info.value.problems[0])
    assert optuna_search._sampler("tpe", 0) is not None
    from demcal.study import load
    study = write_study(tmp_path / "drop", OPTUNA_DROP.replace("OPTIONS", 'sampler = "gp"'))
    with pytest.raises(StudyInvalid) as info:
        optuna_search.OptunaCalibration(load(study), quiet=True).run()
    assert "needs the package 'torch'" in str(info.value.problems[0])
    assert not (study / "runs").exists()  # nothing ran


def test_surrogate_store_design_takes_only_runs_of_this_model_and_test(tmp_path):
    """design = "store" trains on stored runs whose whole specification is this study's at some factor
    values: runs with other fixed parameters, another test or outside the ranges are left out."""
    import json

    from demcal.calibrate.surrogate import SurrogateCalibration
    from demcal.study import load
    folder = write_study(tmp_path / "drop", SURROGATE_DROP.replace("samples = 16", 'design = "store"'))
    study = load(folder)
    base = study.start_values()

    def stored(key: str, values: dict, ok: bool = True) -> None:
        run = study.store.run_dir(key)
        run.mkdir(parents=True)
        (run / "result.json").write_text(json.dumps({"spec": study.spec("drop", {**base, **values}).to_json(), "ok": ok}))
    for i in range(10):  # ten points of this model: kept
        stored(f"good{i}", {"restitution_pw": 0.35 + 0.04 * i, "friction_pw": 0.3 + 0.04 * i})
    stored("otherfixed", {"restitution_pw": 0.5, "friction_pw": 0.5, "friction_pp": 0.9})  # another fixed value
    stored("outside", {"restitution_pw": 0.95, "friction_pw": 0.5})  # outside the range
    stored("failed", {"restitution_pw": 0.6, "friction_pw": 0.6}, ok=False)
    design = SurrogateCalibration(study, quiet=True)._from_store()
    assert len(design) == 10
    assert np.all(np.abs(design) <= 1.0 + 1e-12)
