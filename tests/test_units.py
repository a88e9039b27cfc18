"""Unit tests without solvers: response extraction, run keys, store, seeds."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from demcal.core.result import RunResult
from demcal.core.spec import RunSpec, run_key
from demcal.geometries.common import liggghts_seeds, rayleigh_time_s
from demcal.responses import curves, heap
from demcal.runs.store import CorruptRun, Store
from demcal.study import load


def cone(angle_deg: float, radius_m: float = 0.03, r: float = 0.0015, seed: int = 0) -> np.ndarray:
    """Spheres filling a cone of the given slope, as (x, y, z, radius) rows."""
    rng = np.random.default_rng(seed)
    height = radius_m * math.tan(math.radians(angle_deg))
    pts = rng.uniform([-radius_m, -radius_m, 0], [radius_m, radius_m, height], size=(60000, 3))
    rho = np.hypot(pts[:, 0], pts[:, 1])
    inside = pts[:, 2] + r <= height * (1 - rho / radius_m)
    pts = pts[inside]
    return np.column_stack([pts, np.full(len(pts), r)])


@pytest.mark.parametrize("angle", [15.0, 25.0, 35.0])
def test_heap_angle_of_a_known_cone(angle):
    angles = heap.heap_angles(cone(angle), (0.15, 0.85))
    for flank in ("left", "right", "front", "back"):
        assert angles[flank] == pytest.approx(angle, abs=1.5)


def test_curve_features():
    x = np.linspace(0, 2, 201)
    y = np.where(x < 1, 10 * x, 10 - 5 * (x - 1))  # linear to a 10 N peak at 1 mm, then softening
    i, xp, yp = curves.peak(x, y)
    assert (xp, yp) == (pytest.approx(1.0), pytest.approx(10.0))
    assert curves.elastic_slope(x, y) == pytest.approx(10.0)
    assert curves.work_to_peak(x, y) == pytest.approx(5.0, rel=1e-3)


def test_the_first_crack_is_read_where_a_beam_carries_load_again():
    x = np.linspace(0, 1, 1001)
    # a seating blip (0.2 N, lost at once), a 5 % wiggle at 2 N, a crack at 3 N / 0.15 mm that drops the
    # force by 27 %, then the cracked beam carrying load again up to 4.5 N at the end of the stroke
    y = np.where(x <= 0.15 + 1e-9, 20 * x, 2.2 + np.clip(x - 0.2, 0, None) * (4.5 - 2.2) / 0.8)
    y[5] = 0.2
    y[6:9] = 0.0
    y[(x > 0.1) & (x <= 0.105)] = 0.95 * 20 * 0.1
    i, xp, yp = curves.peak(x, y, drop=0.1)
    assert (xp, yp) == (pytest.approx(0.15), pytest.approx(3.0))
    assert curves.elastic_slope(x, y, drop=0.1) == pytest.approx(20.0, rel=0.02)
    assert curves.peak(x, y)[1:] == (pytest.approx(1.0), pytest.approx(4.5))  # drop 1: the highest force
    hardening = 10 * np.sqrt(x)
    assert curves.peak(x, hardening, drop=0.1)[0] == len(x) - 1


def test_liggghts_seeds_are_distinct_primes_above_10000():
    seen = set()
    for seed in range(1, 50):
        for s in liggghts_seeds(seed):
            assert s > 10000 and all(s % d for d in range(2, int(s**0.5) + 1))
            seen.add(s)
    assert len(seen) == 49 * 3


def test_rayleigh_time_matches_solvers_md():
    # SOLVERS.md: dt 2e-5 is about 11 % of the Rayleigh time for r 1.5 mm, E 5e6, rho 2500, nu 0.3
    assert 2e-5 / rayleigh_time_s(0.0015, 2500, 5e6, 0.3) == pytest.approx(0.11, abs=0.01)


def test_spec_round_trips_and_is_frozen(repose_study):
    spec = load(repose_study).spec("repose")
    assert RunSpec.from_json(json.loads(json.dumps(spec.to_json()))) == spec
    with pytest.raises(Exception):
        spec.seed = 3  # frozen


def test_run_key_is_the_files_and_the_solver_version():
    files = {"in.liggghts": "# deck\n", "cylinder.stl": "solid\n"}
    assert run_key(files, "liggghts 3.8.0") == run_key(dict(reversed(files.items())), "liggghts 3.8.0")
    assert run_key(files, "liggghts 3.8.0") != run_key(files, "liggghts 3.8.1")
    assert run_key(files, "v") != run_key({**files, "in.liggghts": "# deck \n"}, "v")  # one byte
    assert run_key(files, "v") != run_key({"in.liggghts2": "# deck\n", "cylinder.stl": "solid\n"}, "v")
    assert run_key(files, "v") == run_key({k: v.encode() for k, v in files.items()}, "v")


def test_store_roundtrip_and_corruption(tmp_path, repose_study):
    spec = load(repose_study).spec("repose")
    store = Store(tmp_path / "runs")
    files = {"in.liggghts": "# deck\n"}
    key = run_key(files, "v1")
    store.prepare(key, spec, "v1", files)
    assert store.load(key) is None  # no result.json yet: incomplete, not a hit
    store.save(RunResult(key=key, spec=spec, solver_version="v1", responses={"angle_of_repose_deg": 21.5}))
    loaded = store.load(key)
    assert loaded.ok and loaded.responses == {"angle_of_repose_deg": 21.5}
    assert not list((tmp_path / "runs" / key).glob(".*.tmp"))  # atomic writes leave no temp files
    (tmp_path / "runs" / key / "in.liggghts").write_text("# deck, edited by hand\n")
    with pytest.raises(CorruptRun, match="hash to"):
        store.load(key)


def test_edem_bond_mapping_round_trip():
    from demcal import bonds
    edem = {"bond_normal_stiffness_N_m3": 8.26e10, "bond_shear_stiffness_N_m3": 1.116e10,
            "bond_normal_strength_Pa": 4.438e7, "bond_shear_strength_Pa": 4.0e7}  # the shell paper's result
    radius = 0.5e-3
    yade = bonds.edem_to_yade(*edem.values(), radius)
    area = math.pi * radius**2
    assert yade.kn_N_m == pytest.approx(8.26e10 * area) and yade.normal_adhesion_N == pytest.approx(4.438e7 * area)
    back = bonds.yade_to_edem(yade, radius)
    for name, value in edem.items():
        assert back[name] == pytest.approx(value, rel=1e-12)


@pytest.mark.parametrize("cov", [0.1, 0.3, 0.6])
def test_weibull_for_cov_has_mean_one_and_the_cov(cov):
    from demcal.bonds import weibull_for_cov
    w = weibull_for_cov(cov)
    sample = np.random.default_rng(0).weibull(w["shape"], 400000) * w["scale"]
    assert sample.mean() == pytest.approx(1.0, rel=0.01)
    assert sample.std() / sample.mean() == pytest.approx(cov, rel=0.02)
    assert weibull_for_cov(0.0)["shape"] == 0.0


def test_jkr_sjkr_relation():
    from demcal import cohesion
    # sjkr force k * pi * R* * delta equals the JKR pull-off 1.5 pi gamma R* at that overlap
    gamma, delta, radius = 0.083, 2.0e-5, 0.0015  # the wine-lees result: 0.083 J/m2
    k = cohesion.sjkr_from_jkr(gamma, delta)
    assert k * math.pi * (radius / 2) * delta == pytest.approx(cohesion.jkr_pull_off_N(gamma, radius))
    assert cohesion.jkr_from_sjkr(k, delta) == pytest.approx(gamma)
    overlap = cohesion.typical_overlap_m(0.0015, 2500, 5e6, 0.3)
    assert 1e-7 < overlap < 1.5e-4  # soft particles: micrometres to tens of micrometres


def test_sieve_classes_keep_the_mass_fractions():
    from demcal.geometries.common import sieve_classes
    classes = sieve_classes({"sizes_mm": [2.36, 3.0, 4.5, 6.0], "passing_percent": [0.0, 27.6, 72.1, 100.0],
                             "scale": 1.0})
    assert [round(c["mass_fraction"], 3) for c in classes] == [0.276, 0.445, 0.279]
    assert classes[0]["radius_m"] == pytest.approx(math.sqrt(2.36e-3 * 3.0e-3) / 2)
    assert sum(c["number_fraction"] for c in classes) == pytest.approx(1.0)
    magnified = sieve_classes({"sizes_mm": [1.0, 2.0], "passing_percent": [0.0, 100.0], "scale": 4.0})
    assert magnified[0]["radius_m"] == pytest.approx(math.sqrt(2.0) * 4e-3 / 2)


def test_a_designs_repeated_centre_points_are_run_with_new_seeds(monkeypatch, repose_study):
    """Centre replicates estimate the pure error only if they are real replicates: the k-th repeat of a
    point gets seeds shifted by k x replicates (the runner is replaced: this checks the specs it gets)."""
    from demcal.calibrate import workflow
    from demcal.evaluation import evaluator
    text = (repose_study / "study.toml").read_text() + '\n[calibration]\ntargets = ["repose.angle_of_repose_deg"]\n'
    (repose_study / "study.toml").write_text(text)
    seen = []

    def fake_run_many(specs, store, folder, timeouts, workers, label, quiet):
        seen.extend(specs)
        return [RunResult(f"k{i}", s, "v", {"angle_of_repose_deg": 20.0 + s.seed}) for i, s in enumerate(specs)]
    monkeypatch.setattr(evaluator, "run_many", fake_run_many)
    cal = workflow.Calibration(load(repose_study), quiet=True)
    frame = cal.evaluate("rsm", [{"friction_pp": 0.5}, {"friction_pp": 0.5}, {"friction_pp": 0.7}, {"friction_pp": 0.5}],
                         [1, 2])
    assert [s.seed for s in seen] == [1, 2, 3, 4, 1, 2, 5, 6]
    assert list(frame["repose.angle_of_repose_deg"]) == [21.5, 23.5, 21.5, 25.5]


def test_an_empty_claim_left_by_a_killed_writer_is_taken_over(tmp_path):
    """A claim is written whole (private file + hard link); an empty one from an older demcal, killed
    between creating and writing it, is stale once older than any write takes."""
    import os
    import time
    store = Store(tmp_path / "runs")
    store.root.mkdir()
    stale = store.root / "k1.claim"
    stale.write_text("")
    os.utime(stale, (time.time() - 3600, time.time() - 3600))
    with store.claim("k1", timeout_s=1.0) as claim:
        assert claim.held and stale.read_text().split()[1] == str(os.getpid())
    assert not stale.exists() and not list(store.root.iterdir())  # no private file left behind


def test_dask_executor_without_distributed_says_how_to_install(monkeypatch):
    """Dask is optional: without `distributed` the executor refuses with the install line, no traceback."""
    import sys

    from demcal.errors import DemcalError
    from demcal.runs.executors import DaskExecutor
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(DemcalError, match=r"demcal\[dask\]"):
        DaskExecutor()
