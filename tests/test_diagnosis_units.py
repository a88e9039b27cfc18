"""The diagnosis's arithmetic and the version bookkeeping, without solver runs: curve regions, z-scores,
the bounded linearised fit, the ranking / noise / indistinguishability rules on hand-made
sensitivities, add-effect's edits and refusals."""
from __future__ import annotations

import math

import numpy as np
import pytest

from demcal.diagnosis.compare import _trends, element_row, weighted_error
from demcal.diagnosis.diagnose import _analyse, candidate_effects, separating_geometries
from demcal.diagnosis.elements import Element
from demcal.diagnosis.sensitivity import Sensitivity, Unknown, linear_fit
from demcal.responses.curves import regions
from demcal.study import load
from demcal.versions import add_effect, archived

from conftest import REPO, demcal, write_study

DEMO = (REPO / "studies" / "diagnosis-demo" / "study.toml").read_text()


def test_regions_of_a_failure_curve_and_of_a_profile():
    x = np.linspace(0, 10, 11)
    y = np.array([0, 2, 4, 6, 8, 9.6, 10, 9.7, 7, 5, 3], float)
    got = {name: list(idx) for name, idx in regions(x, y)}
    assert got == {"elastic": [0, 1, 2, 3], "pre_peak": [4], "peak": [5, 6, 7], "post_peak": [8, 9, 10]}
    profile = regions(x, np.linspace(5, 0, 11))
    assert len(profile) == 4 and all(name.startswith("x ") for name, _ in profile)
    assert sum(len(idx) for _, idx in profile) == 11


def test_z_score_and_weighted_error_by_hand():
    e = Element("heap", "angle_of_repose_deg", measured=25.0, measured_std=1.0, unit="deg")
    row = element_row(e, np.array([21.0, 23.0, math.nan]))  # a failed replicate is left out
    assert row["simulated"] == 22.0 and row["replicates"] == 2
    assert row["simulated_std"] == pytest.approx(math.sqrt(2.0))
    assert row["z"] == pytest.approx(-3.0 / math.sqrt(1.0 + 2.0))
    assert row["relative_error"] == pytest.approx(0.12)
    totals = weighted_error([{"z": 3.0, "simulated": 1.0}, {"z": -4.0, "simulated": 1.0}])
    assert totals["chi2"] == 25.0 and totals["weighted_error"] == pytest.approx(math.sqrt(12.5))
    assert totals["max_abs_z"] == 4.0


def test_linear_fit_respects_bounds_a_candidate_cannot_go_below_off():
    r = np.array([3.0, -1.0])
    u = Unknown("mu_r", 0.0, 0.0, 1.0, 0.25, effect="rolling_resistance")
    helps = linear_fit(r, np.array([[-3.0], [1.0]]), [u])  # switching it on cancels the residual
    assert helps.step[0] == pytest.approx(1.0) and helps.chi2 == pytest.approx(0.0, abs=1e-12)
    wrong_way = linear_fit(r, np.array([[3.0], [-1.0]]), [u])  # it would need a negative value
    assert wrong_way.step[0] == pytest.approx(0.0) and wrong_way.chi2 == pytest.approx(10.0)
    trusted = linear_fit(r, np.array([[-3.0], [1.0]]), [u], trust=0.25)
    assert trusted.step[0] == pytest.approx(0.25)


def _sensitivity(residual, columns: dict[str, list[float]], se: float = 0.01) -> tuple:
    items = [Element("t", f"o{i}", 0.0, 1.0, "1") for i in range(len(residual))]
    unknowns = [Unknown("friction_pp", 0.0, -1.0, 1.0, 0.2, factor=None, off=0.0, high=1.0)]
    unknowns += [Unknown(f"{effect}_p", 0.0, 0.0, 1.0, 0.25, off=0.0, high=1.0, effect=effect)
                 for effect in columns if effect != "friction_pp"]
    jac = np.array([columns[k] for k in columns], float).T
    sens = Sensitivity(items, unknowns, {}, np.array(residual, float), np.zeros(len(residual)),
                       np.ones(len(residual)), jac, np.full(jac.shape, se), [])
    cand = {u.effect: [u] for u in unknowns[1:]}
    return sens, unknowns[:1], cand


class _Study:  # what _analyse reads of a study
    name = "unit"
    model = type("M", (), {"effects": ()})()
    tests = {}


def test_ranking_noise_and_indistinguishable_candidates():
    # o0 and o1 fail; friction moves o2 only; cohesion and rolling both raise o0 and o1 (parallel);
    # size_distribution moves o2, which is already fine
    sens, cal, cand = _sensitivity([-6.0, -4.0, 0.5], {
        "friction_pp": [0.0, 0.0, 1.0], "cohesion": [6.0, 4.0, 0.0], "rolling_resistance": [5.9, 4.1, 0.0],
        "size_distribution": [0.0, 0.0, -1.0]})
    d = _analyse(_Study(), sens, cal, cand, {})
    ranked = [c["effect"] for c in d["candidates"]]
    assert set(ranked[:2]) == {"cohesion", "rolling_resistance"} and ranked[2] == "size_distribution"
    assert d["candidates"][0]["beyond_noise"] and not d["candidates"][2]["beyond_noise"]
    assert d["candidates"][0]["fixes"] == ["t.o0", "t.o1"]
    assert [sorted(p["effects"]) for p in d["indistinguishable"]] == [["cohesion", "rolling_resistance"]]
    assert "cannot be told apart" in d["verdict"]


def test_within_noise_says_nothing_is_missing():
    sens, cal, cand = _sensitivity([0.8, -1.1, 0.4], {
        "friction_pp": [0.0, 0.0, 1.0], "cohesion": [1.0, 0.5, 0.0], "rolling_resistance": [0.0, -1.0, 0.0]})
    d = _analyse(_Study(), sens, cal, cand, {})
    assert d["within_noise"] and not any(c["beyond_noise"] for c in d["candidates"])
    assert "nothing is missing" in d["verdict"]


def test_a_noisy_sensitivity_is_not_beyond_noise():
    sens, cal, cand = _sensitivity([-6.0, 0.0, 0.0], {"friction_pp": [0.0, 0.0, 1.0], "cohesion": [6.0, 0.0, 0.0]},
                                   se=10.0)  # a large effect, but ten times its own standard error
    d = _analyse(_Study(), sens, cal, cand, {})
    assert not d["candidates"][0]["beyond_noise"] and d["candidates"][0]["max_sensitivity_t"] < 2.5


def test_candidates_are_the_effects_every_test_can_run(tmp_path):
    study = load(write_study(tmp_path / "demo", DEMO))
    chosen, refused = candidate_effects(study)
    assert chosen == ["cohesion", "rolling_resistance", "size_distribution"]
    assert "particle_shape" in refused and "bonds" in refused
    tests = separating_geometries(study, "cohesion", "rolling_resistance")
    assert any(t.startswith("inclined_plane") for t in tests) and any(t.startswith("triaxial") for t in tests) is False


def test_trend_across_conditions_of_one_geometry(tmp_path):
    text = DEMO.replace('name = "incline"', 'name = "heap_big"').replace('geometry = "inclined_plane"',
                                                                        'geometry = "angle_of_repose"')
    text = text.replace("angle_step_deg = 0.5\nmax_angle_deg = 35.0", "particle_count = 800\ncylinder_radius_mm = 20.0")
    text = text.replace("sliding_onset_angle_deg = { value = 22.65, std = 0.5, n = 5 }\n"
                        "rolling_onset_angle_deg = { value = 6.36, std = 0.5, n = 5 }",
                        "angle_of_repose_deg = { value = 20.0, std = 1.0, n = 5 }")
    text = text.split("[calibration]")[0]
    study = load(write_study(tmp_path / "two-heaps", text))
    rows = [{"test": "heap", "observable": "angle_of_repose_deg", "region": "", "z": -0.5},
            {"test": "heap_big", "observable": "angle_of_repose_deg", "region": "", "z": 3.0}]
    (trend,) = [t for t in _trends(study, rows) if t["condition"] == "particle_count"]
    assert trend["trend"] and trend["z_change"] == pytest.approx(3.5)
    assert "400 -> 800" in trend["text"]


def test_add_effect_makes_a_new_version_and_keeps_the_old(tmp_path):
    folder = write_study(tmp_path / "demo", DEMO)
    (folder / "calibration").mkdir()
    (folder / "calibration" / "summary.json").write_text(
        '{"calibrated": {"friction_pp": 0.61}, "parameters": {}}')
    change = add_effect(folder, "rolling_resistance", ["rolling_friction_pw=0,0.2"])
    assert change["version"] == 2 and [p.name for p in archived(folder)] == ["v1"]
    assert (folder / "versions" / "v1" / "study.toml").read_text() == DEMO
    assert (folder / "versions" / "v1" / "calibration" / "summary.json").is_file()
    assert not (folder / "calibration").exists()
    text = (folder / "study.toml").read_text()
    assert text.startswith("# Diagnosis example")  # comments kept
    study = load(folder)
    assert study.model.effects == ("rolling_resistance",)
    assert (study.parameters["rolling_friction_pw"].low, study.parameters["rolling_friction_pw"].high) == (0.0, 0.2)
    assert study.parameters["rolling_friction_pp"].high == 0.3  # the registry's default range
    assert study.parameters["friction_pp"].start == 0.61  # continues from the previous calibration


@pytest.mark.parametrize("args, message", [
    (["rolling_resistence"], "did you mean 'rolling_resistance'"),
    (["particle_shape"], "cannot represent effect 'particle_shape'"),
    (["rolling_resistance", "--range", "0,0.3"], "give NAME=low,high"),
    (["rolling_resistance", "--range", "rolling_friction_pp=0.3,0.1"], "not a range within physical bounds"),
    (["cohesion", "--range=-5,10"], "not a range within physical bounds"),
])
def test_add_effect_refuses_bad_input_and_changes_nothing(tmp_path, args, message):
    folder = write_study(tmp_path / "demo", DEMO)
    result = demcal("add-effect", str(folder), *args)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert (folder / "study.toml").read_text() == DEMO and not (folder / "versions").exists()


def test_study_file_checks_for_the_new_fields(tmp_path):
    bad = DEMO.replace("friction_pp = { low = 0.2, high = 0.9 }", "friction_pp = { low = 0.2, high = 0.9, start = 1.5 }")
    bad = bad.replace('method = "least_squares"', 'method = "least_square"')
    result = demcal("validate", str(write_study(tmp_path / "bad", bad)))
    assert result.returncode == 2
    assert "parameters.friction_pp.start" in result.stderr and "calibration.method" in result.stderr
    assert "did you mean 'least_squares'" in result.stderr


def test_parameter_uncertainty_and_identifiability_from_sensitivities():
    from demcal.calibrate.designs import Factor
    from demcal.calibrate.uncertainty import analyse

    def sens(columns):
        items = [Element("t", f"o{i}", 0.0, 1.0, "1") for i in range(len(columns[0]))]
        unknowns = [Unknown(n, 0.0, -1.0, 1.0, 0.2, factor=Factor(n, 0.0, 2.0)) for n in ("a", "b")]
        jac = np.array(columns, float).T
        return Sensitivity(items, unknowns, {}, np.zeros(len(items)), np.zeros(len(items)), np.ones(len(items)),
                           jac, np.zeros(jac.shape), [])
    # a moves o0 by 4 z per coded unit: coded std 1/4, actual std 0.25 * (2 - 0) / 2; b moves nothing
    got = analyse(sens([[4.0, 0.0], [0.0, 0.0]]), {"a": 1.0, "b": 1.0})["parameters"]
    assert got["a"]["identified"] and got["a"]["std"] == pytest.approx(0.25)
    assert not got["b"]["identified"] and math.isinf(got["b"]["std"])
    # two parameters that move the only observable the same way: neither is identified
    got = analyse(sens([[2.0, 1.0], [2.0, 1.0]]), {"a": 1.0, "b": 1.0})["parameters"]
    assert not got["a"]["identified"] and not got["b"]["identified"]
