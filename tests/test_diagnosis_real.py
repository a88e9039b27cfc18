"""The diagnosis on data with a known answer, with the real LIGGGHTS (tiny repose heap + inclined plane).

Hidden effect: the "laboratory" has rolling resistance, the model starts without it. Calibrating the
baseline cannot reproduce the rolling onset; `diagnose` must rank rolling resistance first of the three
candidates the tests can run; after `add-effect` and recalibration every |z| <= 2 and the weighted
error falls at least fivefold; the ladder shows both versions.

Nothing missing: the baseline model itself made the measurements; `diagnose` must say that no
candidate reduces the error beyond noise.

The measurements are made here, by the real solver at a hidden point with noise (seeds 501-503,
never the calibration's), exactly as studies/diagnosis-demo/make_measurements.py made the example's.
"""
from __future__ import annotations

import json
import re
from dataclasses import replace

import pytest

from demcal.diagnosis.synthetic import synthetic_measurements
from demcal.study import load

from conftest import REPO, demcal

pytestmark = pytest.mark.solver

STDS = {("heap", "angle_of_repose_deg"): 1.0, ("incline", "sliding_onset_angle_deg"): 0.5,
        ("incline", "rolling_onset_angle_deg"): 0.5}
BASE = {"friction_pp": 0.5, "friction_pw": 0.4}


def make_study(tmp_path, name: str, hidden_effect: str | None, hidden: dict, noise_seed: int):
    """The example study's baseline model, with measurements made by `hidden_effect` at `hidden`."""
    folder = tmp_path / name
    folder.mkdir()
    text = (REPO / "studies" / "diagnosis-demo" / "study.toml").read_text()
    text += "\n[calibration.least_squares]\nmax_iterations = 5\n"  # the baseline stalls: cap its search
    (folder / "study.toml").write_text(text)
    truth = load(folder)
    if hidden_effect:
        truth = truth.with_effect(hidden_effect)
    truth = replace(truth, folder=tmp_path / f"{name}-truth")  # the truth's runs stay out of the study
    measured = synthetic_measurements(truth, {**truth.parameter_values(), **hidden}, STDS, noise_seed=noise_seed)
    for (test, observable), value in measured.items():
        text, n = re.subn(rf"^{observable} = {{ value = [0-9.]+", f"{observable} = {{ value = {value:.4f}",
                          text, flags=re.M)
        assert n == 1
    (folder / "study.toml").write_text(text)
    return folder


def run_json(*args) -> dict:
    result = demcal(*args, "--json", "--quiet", check=True)
    return json.loads(result.stdout)


def test_hidden_rolling_resistance_is_found_added_and_the_error_falls(tmp_path):
    study = make_study(tmp_path, "hidden", "rolling_resistance",
                       {**BASE, "rolling_friction_pp": 0.1, "rolling_friction_pw": 0.1}, noise_seed=11)
    run_json("calibrate", str(study))
    before = run_json("compare", str(study))
    z_before = {e["element"]: e["z"] for e in before["elements"]}
    assert max(abs(z) for z in z_before.values()) > 3, z_before
    assert before["where_it_fails"][0]["element"] == "incline.rolling_onset_angle_deg"

    diagnosis = run_json("diagnose", str(study))
    ranked = [c["effect"] for c in diagnosis["candidates"]]
    assert len(ranked) >= 3, ranked
    assert ranked[0] == "rolling_resistance", diagnosis["verdict"]
    assert diagnosis["candidates"][0]["beyond_noise"]
    assert "incline.rolling_onset_angle_deg" in diagnosis["candidates"][0]["fixes"]
    assert not diagnosis["within_noise"]

    demcal("add-effect", str(study), "rolling_resistance", check=True)
    assert (study / "versions" / "v1" / "study.toml").is_file()
    assert (study / "versions" / "v1" / "diagnosis" / "diagnosis.json").is_file()
    run_json("calibrate", str(study))
    after = run_json("compare", str(study))
    z_after = {e["element"]: e["z"] for e in after["elements"]}
    assert all(abs(z) <= 2 for z in z_after.values()), z_after
    ratio = before["totals"]["weighted_error"] / after["totals"]["weighted_error"]
    assert ratio >= 5, (before["totals"], after["totals"])

    ladder = run_json("ladder", str(study))
    assert [v["effects"] for v in ladder["versions"]] == [[], ["rolling_resistance"]]
    assert ladder["versions"][1]["weighted_error"] < ladder["versions"][0]["weighted_error"]
    assert ladder["versions"][1]["calibrated_parameters"] == 4
    print(f"z before {z_before}; ranking {ranked}; z after {z_after}; error ratio {ratio:.1f}")

    # the report shows the diagnosis of v1 and the ladder, and both versions' z-scores; all from the store
    from browser import look_at
    report = run_json("report", str(study))
    assert report["solver_runs"] == 0 and report["notes"] == [], report  # both comparisons still hold
    assert {"zscores", "parity", "diagnosis_candidates", "ladder", "render_heap_v2"} <= set(report["figures"])
    assert {"ladder", "diagnosis_candidates", "comparison_v1", "comparison_v2"} <= set(report["tables"])
    seen = look_at(study / "report" / "report.html", tmp_path / "report-diagnosis.png", height_px=6000)
    assert seen["loaded"] == seen["total"] == len(report["figures"]), seen


def test_nothing_missing_when_the_baseline_made_the_measurements(tmp_path):
    study = make_study(tmp_path, "baseline", None, BASE, noise_seed=3)
    run_json("calibrate", str(study))
    diagnosis = run_json("diagnose", str(study))
    assert len(diagnosis["candidates"]) >= 3
    assert not any(c["beyond_noise"] for c in diagnosis["candidates"]), diagnosis["candidates"]
    assert "no candidate reduces the error beyond noise" in diagnosis["verdict"].lower(), diagnosis["verdict"]
    print(f"verdict: {diagnosis['verdict']}; z {diagnosis['z_now']}")
