"""demcal.results: each command's result as a typed record that reads the JSON the library writes and gives
it back unchanged. The golden files are a comparison and two diagnoses written by the diagnosis benchmark
(free_flowing_incline set 1, "nothing"; cohesive_powder_incline set 2, a tie with its separating test run)."""
from __future__ import annotations

import json

import pytest

from demcal.results import Candidate, Comparison, Diagnosis, Ladder, Tie

from conftest import REPO

GOLDEN = REPO / "tests" / "golden" / "results"


@pytest.mark.parametrize("name, record", [("compare", Comparison), ("diagnosis_nothing", Diagnosis),
                                          ("diagnosis_tie", Diagnosis)])
def test_a_written_result_is_read_into_declared_fields_and_given_back_unchanged(name, record):
    data = json.loads((GOLDEN / f"{name}.json").read_text())
    got = record.from_json(data)
    assert got.undeclared() == []  # every key the writer puts is a declared field
    assert got.to_json() == data
    assert json.loads(json.dumps(got.to_json())) == json.loads(json.dumps(data))


def test_nested_records_are_typed_and_read_by_attribute():
    d = Diagnosis.from_json(json.loads((GOLDEN / "diagnosis_tie.json").read_text()))
    assert d.verdict_kind == "indistinguishable" and isinstance(d.candidates[0], Candidate)
    first = d.candidates[0]
    assert first.effect == "cohesion" and first.beyond_noise and first.trends[0].from_ == 15.0
    assert first["effect"] == "cohesion"  # and as a mapping, by its JSON key
    (tie,) = d.indistinguishable
    assert isinstance(tie, Tie) and tie.effects == ["cohesion", "rolling_resistance"]
    assert tie.predicted_difference["values"]  # the optional field, present when the separating test ran
    assert list(d.to_pandas()["effect"]) == [c.effect for c in d.candidates]
    c = Comparison.from_json(json.loads((GOLDEN / "compare.json").read_text()))
    assert c.totals.weighted_error == pytest.approx((c.totals.chi2 / c.totals.elements) ** 0.5)
    assert list(c.to_pandas().columns) == list(Comparison.COLUMNS)


def test_a_missing_field_is_named_and_an_undeclared_one_kept_and_listed():
    ladder = {"study": "s", "versions": [{"version": 1, "effects": [], "calibrated": True, "calibrated_parameters": 2,
                                          "elements": 3, "chi2": 4.0, "weighted_error": 1.15, "max_abs_z": 1.5,
                                          "aic": 8.0, "bic": 6.2, "z": {"a.b": 1.5}, "calibration_runs": 10,
                                          "compare_runs": 6, "diagnosis_runs": 0, "newer_field": 7}]}
    got = Ladder.from_json(ladder)
    assert got.versions[0].weighted_error == 1.15 and got.undeclared() == ["versions[0].newer_field"]
    assert got.to_json() == ladder  # a newer writer's field is not lost by this reader
    del ladder["versions"][0]["aic"]
    with pytest.raises(ValueError, match="Version: the result lacks aic"):
        Ladder.from_json(ladder)


class _Face:
    """A study face that returns a golden result: the printers are tested without running anything."""

    def __init__(self, tmp_path, **results):
        self.results = results
        self.study = type("S", (), {"name": "golden", "outputs": tmp_path, "folder": tmp_path})()

    def definition(self):
        return self.study

    def __getattr__(self, name):
        return lambda *a, **k: self.results[name]


def test_the_command_lines_printers_read_the_records(tmp_path, monkeypatch, capsys):
    import argparse

    import demcal.api
    from demcal.cli.diagnosis_commands import cmd_compare, cmd_diagnose
    comparison = Comparison.from_json(json.loads((GOLDEN / "compare.json").read_text()))
    diagnosis = Diagnosis.from_json(json.loads((GOLDEN / "diagnosis_tie.json").read_text()))
    monkeypatch.setattr(demcal.api, "load", lambda path: _Face(tmp_path, compare=comparison, diagnose=diagnosis))
    args = argparse.Namespace(study=str(tmp_path), replicates=2, workers=None, quiet=True, json=False,
                              candidates=None)
    assert cmd_compare(args) == 0
    printed = capsys.readouterr().out
    first = comparison.elements[0]
    assert f"{first.element}" in printed and f"{first.z:+7.2f}" in printed
    assert f"weighted error {comparison.totals.weighted_error:.3g}" in printed
    assert cmd_diagnose(args) == 0
    printed = capsys.readouterr().out
    assert diagnosis.verdict in printed
    assert all(f" {c.effect:22s} {c.error_after:11.3g}" in printed for c in diagnosis.candidates)
    assert "cohesion and rolling_resistance cannot be told apart" in printed
    args.json = True
    assert cmd_diagnose(args) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(json.dumps(diagnosis.to_json()))
