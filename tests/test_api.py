"""The Python face (`import demcal`): the same runs and results as the command line, as objects."""
from __future__ import annotations

import json

import pytest

import demcal
from demcal.calibrate.least_squares import LeastSquaresSummary
from demcal.results import Ladder
from demcal.errors import StudyInvalid

from conftest import DROP_STUDY, demcal as demcal_cli, write_study

STUDY = "[study]\nname = \"api-drop\"\n" + DROP_STUDY.replace("[[tests]]", """[parameters]
restitution_pw = { low = 0.3, high = 0.8 }
restitution_pp = 0.5
friction_pp = 0.5
friction_pw = 0.5

[[tests]]""") + """timeout_s = 120

[tests.conditions]
drop_height_mm = 50.0

[tests.measurements]
restitution_velocity = { value = MEASURED, std = 0.01, n = 10 }

[calibration]
method = "least_squares"
targets = ["drop.restitution_velocity"]
verify_replicates = 1
"""


def test_loading_a_bad_study_raises_with_every_problem_before_anything_runs(tmp_path):
    folder = write_study(tmp_path / "bad", STUDY.replace("MEASURED", "0.5").replace("low = 0.3", "low = 0.9"))
    with pytest.raises(StudyInvalid) as caught:
        demcal.load(folder)
    assert "restitution_pw" in str(caught.value)
    assert not (folder / "runs").exists() or not any((folder / "runs").iterdir())


def test_the_study_is_read_once_and_again_when_its_file_changes(tmp_path):
    folder = write_study(tmp_path / "once", STUDY.replace("MEASURED", "0.5"))
    study = demcal.load(folder)
    first = study.definition()
    assert study.definition() is first  # the same file: the same definition, not a third read
    toml = folder / "study.toml"
    toml.write_text(toml.read_text().replace("restitution_pp = 0.5", "restitution_pp = 0.55"))
    assert study.definition() is not first and study.definition().parameters["restitution_pp"].fixed == 0.55


def test_a_result_reads_as_its_dict_and_tabulates_its_records():
    row = {"version": 1, "effects": [], "calibrated": True, "calibrated_parameters": 1, "elements": 1, "chi2": 1.0,
           "weighted_error": 1.0, "max_abs_z": 1.0, "aic": 3.0, "bic": 1.0, "z": {"a.b": 1.0},
           "calibration_runs": 4, "compare_runs": 2, "diagnosis_runs": 0}
    r = Ladder.from_json({"study": "s", "versions": [row]})
    assert r["versions"][0]["chi2"] == 1.0 and set(r) == {"study", "versions"} and r.versions[0].aic == 3.0
    assert list(r.to_pandas().columns) == list(Ladder.COLUMNS)
    named = LeastSquaresSummary.from_json({
        "study": "s", "targets": ["a.b"], "factors": ["x", "y"],
        "runs": {"iterate": {"runs": 4, "started": 4, "failed": 0}}, "notes": [],
        "calibrated": {"x": 0.5, "y": 0.7}, "parameters": {"x": 0.5, "y": 0.7}, "method": "least_squares",
        "effects": [], "iterations": 1, "stopped": "every target within 1", "chi2": 0.1, "predicted_chi2_next": 0.0,
        "jacobian_measurements": 1, "broyden_updates": 0})
    assert named.to_pandas().to_dict("records") == [{"name": "x", "value": 0.5}, {"name": "y", "value": 0.7}]
    assert named.verification is None and "verification" not in named.to_json()  # absent until verify


@pytest.mark.solver
def test_the_python_face_runs_calibrates_and_compares_as_the_command_line_does(tmp_path):
    folder = write_study(tmp_path / "api", STUDY.replace("MEASURED", "0.5"))
    study = demcal.load(folder)
    assert study.tests == ["drop"] and study.name == "api-drop"
    run = study.run("drop", restitution_pw=0.62)
    assert run.ok and not run.cached, run.failure
    hidden = run.responses["restitution_velocity"]
    assert 0.2 < hidden < 1.0
    again = study.run("drop", restitution_pw=0.62)
    assert again.cached and again.key == run.key
    cli = json.loads(demcal_cli("run", str(folder), "--test", "drop", "--set", "restitution_pw=0.62", "--json",
                                check=True).stdout)
    assert cli["key"] == run.key and cli["cached"] and cli["responses"]["restitution_velocity"] == hidden
    assert run.to_pandas()["restitution_velocity"] == hidden

    # the measurement the same model made at the hidden point: calibrate recovers it
    write_study(folder, STUDY.replace("MEASURED", f"{hidden:.6f}"))
    summary = study.calibrate()
    assert summary["method"] == summary.method == "least_squares" and not summary.undeclared()
    found = summary.to_pandas().set_index("name")["value"]["restitution_pw"]
    assert found == pytest.approx(0.62, abs=0.03), summary["stopped"]
    comparison = study.compare(replicates=2)
    table = comparison.to_pandas()
    assert list(table["element"]) == ["drop.restitution_velocity"]
    assert comparison.elements[0].element == "drop.restitution_velocity" and not comparison.undeclared()
    assert abs(float(table["z"].iloc[0])) <= 2.0, table
    # the command line prints the same comparison, from the same stored runs
    cli = json.loads(demcal_cli("compare", str(folder), "--replicates", "2", "--json", "--quiet", check=True).stdout)
    assert cli["totals"] == pytest.approx(comparison["totals"])
