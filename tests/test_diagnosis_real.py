"""The diagnosis on measurements made outside demcal, with the real LIGGGHTS.

The measured sets come from a laboratory's own heap deck and angle fit (benchmarks/diagnosis_cases/
heap_lab.py: another deck, a mesh plate with another rolling-friction model, sjkr2 cohesion where
demcal has sjkr, fixed settling times, photographs from three directions), committed with the command
lines that made them and the truth in a separate file. These are the benchmark's fast cases, the
laboratory's heaps at the suite's size (cohesive_powder_ci, free_flowing_ci: 200 spheres in a 13 mm
cylinder and 700 in a 24 mm one, 5 repeats each; the benchmark's own sets pour 300 and 1500):

- cohesive powder: two repose heaps of a material with cohesion, which acts only
  above a threshold (a quarter of the range does almost nothing). The model starts without it.
  `diagnose` must rank cohesion first, beyond noise and matching the trends; two heaps alone may not
  tell cohesion from rolling resistance, so "cannot be told apart" is accepted when it names the test
  that would, with the difference real runs predict there; after add-effect and recalibration every
  |z| <= 2 and the weighted error at least 3x lower; the ladder and the report show both versions.
- free-flowing powder: the same heaps of a material with nothing missing, the model-form differences
  still there. `diagnose` must say "nothing missing" and the calibrated model's every |z| <= 3.
"""
from __future__ import annotations

import json

import pytest
import tomlkit

from demcal.results import Comparison, Diagnosis, Ladder, Report

from conftest import REPO, demcal

pytestmark = [pytest.mark.solver, pytest.mark.slow]

CASES = REPO / "benchmarks" / "diagnosis_cases"


def case_study(tmp_path, case: str, seed: int = 1):
    """The case's study with its measured set `seed` written into the measurements."""
    doc = tomlkit.parse((CASES / case / "study.toml").read_text())
    measured = json.loads((CASES / case / "measured" / f"seed-{seed}.json").read_text())
    for test in doc["tests"]:
        for observable, m in measured[test["name"]].items():
            entry = tomlkit.inline_table()
            entry.update(m)
            test["measurements"][observable] = entry
    folder = tmp_path / case
    folder.mkdir()
    (folder / "study.toml").write_text(tomlkit.dumps(doc))
    return folder


def run_json(*args) -> dict:
    result = demcal(*args, "--json", "--quiet", check=True)
    return json.loads(result.stdout)


@pytest.mark.browser
def test_hidden_cohesion_across_two_heap_sizes_is_found_added_and_the_error_falls(tmp_path):
    assert json.loads((CASES / "cohesive_powder_ci" / "truth.json").read_text())["effect"] == "cohesion"
    study = case_study(tmp_path, "cohesive_powder_ci")
    run_json("calibrate", str(study))
    before = run_json("compare", str(study), "--replicates", "2")
    z_before = {e["element"]: e["z"] for e in before["elements"]}
    # a cohesive heap's flanks are ragged: the laboratory's 5 small heaps scatter by about 9 deg, which caps z
    assert max(abs(z) for z in z_before.values()) > 2, z_before

    diagnosis = run_json("diagnose", str(study), "--replicates", "2")
    assert not Diagnosis.from_json(diagnosis).undeclared() and not Comparison.from_json(before).undeclared()
    ranked = [c["effect"] for c in diagnosis["candidates"]]
    assert len(ranked) >= 3, ranked
    first = diagnosis["candidates"][0]
    assert ranked[0] == "cohesion" and first["beyond_noise"] and first["matches_trends"], diagnosis["verdict"]
    assert diagnosis["verdict_kind"] in ("missing", "indistinguishable"), diagnosis["verdict"]
    if diagnosis["verdict_kind"] == "indistinguishable":  # then with the test that would separate them, run
        (tie,) = [t for t in diagnosis["indistinguishable"] if t["effects"][0] == "cohesion"]
        assert tie["separating_tests"] and tie["predicted_difference"]["values"], tie
    assert first["runs"]["probes"] > 0 and first["runs"]["refit"] > 0
    assert 0.0 < first["parameters"]["cohesion_energy_density_J_m3"] <= 1.0e5

    demcal("add-effect", str(study), "cohesion", check=True)
    assert (study / "versions" / "v1" / "diagnosis" / "diagnosis.json").is_file()
    start = tomlkit.parse((study / "study.toml").read_text())["parameters"]["cohesion_energy_density_J_m3"]["start"]
    assert start > 0.0  # where the probes and the refit put it, never on "off"
    run_json("calibrate", str(study))
    after = run_json("compare", str(study), "--replicates", "2")
    z_after = {e["element"]: e["z"] for e in after["elements"]}
    assert all(abs(z) <= 2 for z in z_after.values()), z_after
    ratio = before["totals"]["weighted_error"] / after["totals"]["weighted_error"]
    assert ratio >= 3, (before["totals"], after["totals"])

    ladder = run_json("ladder", str(study), "--replicates", "2")
    assert not Ladder.from_json(ladder).undeclared()
    assert [v["effects"] for v in ladder["versions"]] == [[], ["cohesion"]]
    assert ladder["versions"][1]["weighted_error"] < ladder["versions"][0]["weighted_error"]
    print(f"z before {z_before}; ranking {ranked}; verdict {diagnosis['verdict']}; z after {z_after}; "
          f"error ratio {ratio:.1f}; diagnosis runs {diagnosis['runs']['runs']}")

    # the report shows the diagnosis of v1 and the ladder, and both versions' z-scores; all from the store
    from browser import look_at
    report = run_json("report", str(study))
    assert not Report.from_json(report).undeclared()
    assert {"zscores", "diagnosis_candidates", "ladder"} <= set(report["figures"]), report["figures"]
    assert {"ladder", "diagnosis_candidates", "comparison_v1", "comparison_v2"} <= set(report["tables"])
    seen = look_at(study / "report" / "report.html", tmp_path / "report-diagnosis.png", height_px=6000)
    assert seen["loaded"] == seen["total"] == len(report["figures"]), seen


def test_nothing_missing_when_only_the_model_form_differs(tmp_path):
    assert json.loads((CASES / "free_flowing_ci" / "truth.json").read_text())["effect"] is None
    study = case_study(tmp_path, "free_flowing_ci")
    run_json("calibrate", str(study))
    comparison = run_json("compare", str(study), "--replicates", "2")
    z = {e["element"]: e["z"] for e in comparison["elements"]}
    assert all(abs(v) <= 3 for v in z.values()), z
    diagnosis = run_json("diagnose", str(study), "--replicates", "2")
    assert len(diagnosis["candidates"]) >= 3
    assert diagnosis["verdict_kind"] == "nothing", diagnosis["verdict"]
    assert not any(c["beyond_noise"] and c["matches_trends"] for c in diagnosis["candidates"]), diagnosis["candidates"]
    print(f"verdict: {diagnosis['verdict']}; z {z}")
