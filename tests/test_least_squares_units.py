"""Least squares' logic on a stand-in for the solver (the optimiser's bookkeeping, not a geometry)."""
from __future__ import annotations

import hashlib
import statistics
from types import SimpleNamespace

import numpy as np

from demcal.calibrate.least_squares import LeastSquaresCalibration
from demcal.study import load

from conftest import write_study

STUDY = """
[study]
name = "scattering-heaps"
[material]
density_kg_m3 = 2500.0
poisson_ratio = 0.3
youngs_modulus_Pa = 5.0e6
particle_radius_m = 0.0015
[model]
contact_law = "hertz_mindlin"
[parameters]
friction_pp = { low = 0.2, high = 0.8 }
friction_pw = 0.5
restitution_pp = 0.5
restitution_pw = 0.5
[[tests]]
name = "heap_a"
geometry = "angle_of_repose"
solver = "liggghts"
[tests.conditions]
particle_count = 200
cylinder_radius_mm = 13.0
[tests.measurements]
angle_of_repose_deg = { value = 24.0, std = 0.5, n = 5 }
[[tests]]
name = "heap_b"
geometry = "angle_of_repose"
solver = "liggghts"
[tests.conditions]
particle_count = 200
cylinder_radius_mm = 14.0
[tests.measurements]
angle_of_repose_deg = { value = 32.0, std = 0.5, n = 5 }
[calibration]
method = "least_squares"
targets = ["heap_a.angle_of_repose_deg", "heap_b.angle_of_repose_deg"]
replicates = 2
"""
BEST = 0.8  # coded friction_pp of the least-squares optimum: the two heaps' measurements disagree by 8 deg
SLOPE, SCATTER = 10.0, 2.0  # deg per coded unit of friction_pp; deg of one run's seed scatter


class _Heaps:
    """Stands in for the evaluator: the heap angle rises SLOPE deg per coded unit of friction_pp from 20 deg
    at the range centre, and each run scatters by SCATTER deg (a seeded draw per point and seed)."""
    pool_scope = None  # least squares sets its own scope

    def __init__(self, salt: int):
        self.salt, self.count, self.points = salt, SimpleNamespace(runs=0), []

    def noise(self, coded: float, seed: int, test: str) -> float:
        digest = hashlib.sha256(f"{self.salt}:{coded:.9f}:{seed}:{test}".encode()).digest()
        return SCATTER * float(np.random.default_rng(int.from_bytes(digest[:8], "little")).standard_normal())

    def run(self, points, seeds, label="", point_seeds=None):
        out = []
        for _, values, tests in points:
            coded = (values["friction_pp"] - 0.5) / 0.3
            self.points.append((coded, tuple(seeds)))
            self.count.runs += len(seeds) * len(tests)
            out.append({t: [SimpleNamespace(ok=True, key=f"{t}-{coded}-{s}", failure=None, cached=False,
                                            responses={"angle_of_repose_deg": 20.0 + SLOPE * coded
                                                       + self.noise(coded, s, t)}) for s in seeds]
                        for t in tests})
        return out


def _miss(tmp_path, salt: int, widen: bool) -> tuple[float, bool]:
    """|coded error| of the calibrated friction_pp on one seeded problem (from the optimum BEST), and whether
    the seeds were doubled."""
    study = load(write_study(tmp_path / f"{salt}-{widen}", STUDY))
    ls = LeastSquaresCalibration(study, quiet=True)
    ls.evaluator, ls.widen_on_scatter = _Heaps(salt), widen
    summary = ls.run(until="iterate")
    doubled = any(len(seeds) == 4 for _, seeds in ls.evaluator.points)
    return abs((summary["calibrated"]["friction_pp"] - 0.5) / 0.3 - BEST), doubled


def test_doubling_the_seeds_when_the_runs_scatter_brings_the_fit_closer_to_the_truth(tmp_path):
    # on two seeds a lucky point, accepted, blocks every step after it; 24 seeded problems, one rule
    plain = [_miss(tmp_path, salt, False) for salt in range(24)]
    widened = [_miss(tmp_path, salt, True) for salt in range(24)]
    assert not any(d for _, d in plain) and sum(d for _, d in widened) >= 6, widened
    a, b = statistics.median(m for m, _ in widened), statistics.median(m for m, _ in plain)
    assert a < 0.8 * b, (a, b)


def test_a_tolerance_met_on_lucky_seeds_is_checked_on_twice_the_seeds(tmp_path):
    # one heap (measured 26 deg: the truth at coded 0.6): on two seeds a point off by two tolerances can look
    # within one; checked on four, fewer fits stop far from the truth
    text = STUDY.split('[[tests]]\nname = "heap_b"')[0].replace("value = 24.0", "value = 26.0")
    text += '[calibration]\nmethod = "least_squares"\ntargets = ["heap_a.angle_of_repose_deg"]\nreplicates = 2\n'

    def far(salt: int, widen: bool) -> bool:
        ls = LeastSquaresCalibration(load(write_study(tmp_path / f"one-{salt}-{widen}", text)), quiet=True)
        ls.evaluator, ls.widen_on_scatter = _Heaps(salt), widen
        return abs((ls.run(until="iterate")["calibrated"]["friction_pp"] - 0.5) / 0.3 - 0.6) > 0.2

    # 200 problems: on 40 the two counts differ by one problem either way
    plain = sum(far(salt, False) for salt in range(200))
    checked = sum(far(salt, True) for salt in range(200))
    assert checked <= 0.7 * plain, (checked, plain)


class _Saturating(_Heaps):
    """The heap angle rises SLOPE deg per coded unit up to coded 0.4 and no further; only the start point's
    two seeds scatter (14 and 26 deg), every other point is exact."""

    def noise(self, coded: float, seed: int, test: str) -> float:
        return (-6.0 if seed == 1 else 6.0) if abs(coded) < 1e-9 else 0.0

    def run(self, points, seeds, label="", point_seeds=None):
        out = super().run(points, seeds, label, point_seeds)
        for (_, values, _), runs in zip(points, out):
            coded = (values["friction_pp"] - 0.5) / 0.3
            for got in runs.values():
                for r in got:
                    r.responses["angle_of_repose_deg"] -= SLOPE * max(0.0, coded - 0.4)
        return out


def test_a_better_point_is_not_rejected_because_the_best_points_own_seeds_scattered(tmp_path):
    # measured 30 deg; the start gives 20 deg on seeds that scatter by 8.5 deg, a step to coded 0.5 gives
    # 24 deg exactly: closer by 4 deg, but its chi2 on its own (zero) scatter is 144 against the start's 1.4
    text = STUDY.split('[[tests]]\nname = "heap_b"')[0].replace("value = 24.0", "value = 30.0")
    text += '[calibration]\nmethod = "least_squares"\ntargets = ["heap_a.angle_of_repose_deg"]\nreplicates = 2\n'
    ls = LeastSquaresCalibration(load(write_study(tmp_path / "saturating", text)), quiet=True)
    ls.evaluator, ls.widen_on_scatter = _Saturating(0), False
    coded = (ls.run(until="iterate")["calibrated"]["friction_pp"] - 0.5) / 0.3
    assert coded >= 0.3, coded


def test_a_fit_that_cannot_reach_tolerance_stops_when_the_linear_model_promises_nothing_more(tmp_path, monkeypatch):
    # the two heaps' measurements disagree by 8 deg: no friction fits both, and without the promise stop the
    # fit runs on to a stall, trying steps the seeds' scatter cannot judge; 24 seeded problems, one rule
    from demcal.calibrate import least_squares

    def fits(label: str) -> list[tuple[float, int]]:
        out = []
        for salt in range(24):
            ls = LeastSquaresCalibration(load(write_study(tmp_path / f"{label}-{salt}", STUDY)), quiet=True)
            ls.evaluator = _Heaps(salt)
            summary = ls.run(until="iterate")
            out.append((abs((summary["calibrated"]["friction_pp"] - 0.5) / 0.3 - BEST), ls.evaluator.count.runs))
        return out

    stopping = fits("stop")
    monkeypatch.setattr(least_squares, "promise_too_small", lambda *a: False)
    running = fits("run")
    runs_stop, runs_run = (statistics.median(r for _, r in x) for x in (stopping, running))
    miss_stop, miss_run = (statistics.median(m for m, _ in x) for x in (stopping, running))
    assert runs_stop <= 0.75 * runs_run, (runs_stop, runs_run)  # 104 against 156 runs when written
    assert miss_stop <= miss_run + 0.1, (miss_stop, miss_run)


def _save_run(store, spec, angle: float, deck: str):
    """A finished heap run of `spec` in `store`, under the key of its (stand-in) deck."""
    from demcal.core.result import RunResult
    from demcal.core.spec import run_key
    key = run_key({"deck": deck}, "v")
    store.prepare(key, spec, "v", {"deck": deck})
    result = RunResult(key=key, spec=spec, solver_version="v", responses={"angle_of_repose_deg": angle})
    store.save(result)
    return result


def _stored_heaps(salt: int, started: list):
    """Stands in for the runner (run_many) behind the real evaluator and store: each spec's run is the
    _Heaps angle, saved in the study's store under a key of its own, and taken from there when asked
    again (cached), so the seed scatter least squares pools comes from the store as with real runs."""
    from dataclasses import replace as copy

    from demcal.core.spec import run_key
    heaps = _Heaps(salt)

    def run_many(specs, store, folder, timeouts, workers, label, quiet):
        out = []
        for spec in specs:
            done = store.load(run_key({"deck": spec.canonical()}, "v"))
            if done is not None:
                out.append(copy(done, cached=True))
                continue
            coded = (dict(spec.parameters)["friction_pp"] - 0.5) / 0.3
            test = str(dict(spec.conditions)["cylinder_radius_mm"])
            out.append(_save_run(store, spec, 20.0 + SLOPE * coded + heaps.noise(coded, spec.seed, test),
                                 spec.canonical()))
            started.append(spec)
        return out
    return run_many


def test_a_calibration_run_again_after_other_runs_joined_the_store_retraces_its_path(tmp_path, monkeypatch):
    # runs that joined the store after the calibration (a diagnosis's, here seven points of each heap, of
    # wide scatter) change the seed scatter pooled over the store; pooled over what the calibration saw the
    # first time, the repeat asks for the same runs and starts none. Without the snapshot it goes elsewhere
    from demcal.evaluation import evaluator
    started: list = []
    monkeypatch.setattr(evaluator, "run_many", _stored_heaps(7, started))
    study = load(write_study(tmp_path / "heaps", STUDY))

    def calibrate() -> dict:
        return LeastSquaresCalibration(study, quiet=True).run(until="iterate")["calibrated"]

    first, runs = calibrate(), len(started)
    assert runs > 6
    for k in range(7):
        for test in ("heap_a", "heap_b"):
            for seed, angle in ((1, 14.0 + k), (2, 30.0 + k)):
                spec = study.spec(test, {"friction_pp": 0.25 + 0.08 * k}, seed)
                _save_run(study.store, spec, angle, f"other {spec.canonical()}")
    assert calibrate() == first and len(started) == runs
    (study.outputs / "calibration" / "least_squares_pool.json").unlink()
    assert calibrate() != first and len(started) > runs


def test_a_calibration_leaves_in_its_folder_only_what_it_wrote_and_the_methods_state(tmp_path, monkeypatch):
    # a DoE chain, an Optuna search and an uncertainty left their files; least squares then calibrates (its
    # runs stood in for: only which files it writes matters here). The report reads calibration/ whole, so
    # the chain's screening and surface would show beside least squares' answer if they stayed
    import os
    import time

    from demcal.calibrate import registry
    folder = write_study(tmp_path / "heaps", STUDY)
    out = folder / "calibration"
    (out / "rsm_round2").mkdir(parents=True)
    old = ["screen_anova_heap_a.json", "rsm_design.csv", "rsm_round2/rsm_design.csv", "uncertainty.json",
           "verification.csv", "summary.json", "optuna.db", "least_squares_pool.json", "notes.txt"]
    for name in old:
        (out / name).write_text("{}")
    hour_ago = time.time() - 3600
    for path in [out / "rsm_round2", *(out / n for n in old)]:
        os.utime(path, (hour_ago, hour_ago))

    class Writes(LeastSquaresCalibration):
        def run(self, until="verify"):
            (self.out / "summary.json").write_text("{}")
            (self.out / "verification.csv").write_text("target\n")
            return {}
    monkeypatch.setitem(registry.ENGINES, "least_squares", Writes)
    registry.calibrate(load(folder))
    assert sorted(p.name for p in out.iterdir()) == ["least_squares_pool.json", "notes.txt", "optuna.db",
                                                      "summary.json", "verification.csv"]
