"""The whole chain on a tiny real-solver study whose "measurement" the same model made at a hidden
parameter point: screen -> ascent -> rsm -> verify must recover it, and a rerun costs no solver run."""
from __future__ import annotations

import json

import pytest

from demcal.runs.runner import execute
from demcal.study import load

from conftest import DROP_STUDY as BASE_DROP, demcal, write_study

pytestmark = pytest.mark.solver

HIDDEN_RESTITUTION_PW = 0.62

DROP_STUDY = "[study]\nname = \"hidden-restitution\"\n" + BASE_DROP.replace("[[tests]]", """[parameters]
restitution_pw = { low = 0.3, high = 0.8 }
friction_pw = { low = 0.2, high = 0.8 }
restitution_pp = { low = 0.3, high = 0.8 }
friction_pp = 0.5

[[tests]]""") + """timeout_s = 120

[tests.conditions]
drop_height_mm = 50.0

[tests.measurements]
restitution_velocity = { value = MEASURED, std = 0.01, n = 10 }

[calibration]
targets = ["drop.restitution_velocity"]
verify_replicates = 2

[calibration.screening]
design = "plackett_burman"
runs = 8
centre = 1
alpha = 0.1

[calibration.ascent]
step = 0.5
max_steps = 6

[calibration.rsm]
design = "box_behnken"
centre = 3
"""


def failed_runs(folder) -> list[str]:
    """Why runs failed, now or before a retry (shown when a rerun had to start one again)."""
    records = [json.loads(p.read_text()) for p in (folder / "runs").glob("*/result.json")]
    return [f"{r['key']}: {f}" for r in records for f in r["previous_failures"] + [r["failure"]] if f]


@pytest.mark.slow
def test_calibrate_recovers_hidden_point_and_reruns_from_cache(tmp_path):
    # the "measurement": the model itself at the hidden point (a throw-away study folder)
    probe = write_study(tmp_path / "probe", DROP_STUDY.replace("MEASURED", "0.5"))
    study = load(probe)
    truth = execute(study.spec("drop", {"restitution_pw": HIDDEN_RESTITUTION_PW}), study.store, probe)
    assert truth.ok, truth.failure
    measured = truth.responses["restitution_velocity"]

    folder = write_study(tmp_path / "study", DROP_STUDY.replace("MEASURED", repr(measured)))
    first = demcal("calibrate", str(folder), "--json", check=True)
    summary = json.loads(first.stdout)
    from demcal.calibrate.workflow import ChainSummary
    assert not ChainSummary.from_json(summary).undeclared()  # its record declares every field written
    assert summary["screen"]["significant"] == ["restitution_pw"]
    assert summary["ascent"]["steps_run"] >= 2
    assert summary["rsm"]["met"]
    found = summary["calibrated"]["restitution_pw"]
    print(f"hidden restitution_pw {HIDDEN_RESTITUTION_PW}, calibrated {found:.4f}; runs {summary['runs']}")
    assert found == pytest.approx(HIDDEN_RESTITUTION_PW, abs=0.01)
    verified = summary["verification"]["drop.restitution_velocity"]
    assert verified["within_uncertainty"]
    assert abs(verified["simulated"] - measured) <= 0.01  # within the measurement's std
    assert sum(r["started"] for r in summary["runs"].values()) > 0

    for table in ("screen_design.csv", "screen_design.md", "ascent_path.csv", "rsm_design.csv",
                  "rsm_anova_drop.restitution_velocity.md", "rsm_solutions.csv", "verification.md", "summary.json"):
        assert (folder / "calibration" / table).exists(), table

    stale = folder / "calibration" / f"rsm_round{len(summary['rsm']['rounds']) + 1}"
    stale.mkdir()  # what an earlier calibration that took one more round would have left
    (stale / "rsm_solutions.csv").write_text("an earlier calibration's\n")
    again = json.loads(demcal("calibrate", str(folder), "--json", check=True).stdout)
    assert not stale.exists(), "a round this calibration did not run is removed"
    # a finished calibration costs no run: only a run that failed is tried again (the designed behaviour)
    failed = sum(r["failed"] for r in summary["runs"].values())
    assert sum(r["started"] for r in again["runs"].values()) == failed, failed_runs(folder)
    if failed == 0:
        assert again["calibrated"] == summary["calibrated"]
    else:  # the retried run joins its design: the answer may move, within the measurement's resolution
        print("failed in the first calibration:", failed_runs(folder))
        assert again["calibrated"]["restitution_pw"] == pytest.approx(HIDDEN_RESTITUTION_PW, abs=0.01)


def test_a_study_from_init_with_its_measurement_filled_in_calibrates_and_compares(tmp_path):
    """The new user's path: init, one measurement written in (made here by the same model at a hidden
    restitution), calibrate, compare, report; no other edit."""
    folder = tmp_path / "glass-bead"
    demcal("init", str(folder), "--geometry", "drop_test", "--solver", "liggghts", check=True)
    made = json.loads(demcal("run", str(folder), "--test", "drop-test", "--set", "restitution_pw=0.62", "--json",
                             check=True).stdout)
    measured = made["responses"]["restitution_velocity"]
    text = (folder / "study.toml").read_text()
    placeholder = 'restitution_velocity = {value = "placeholder", std = "placeholder", n = 1}'
    assert placeholder in text
    (folder / "study.toml").write_text(text.replace(
        placeholder, f"restitution_velocity = {{value = {measured:.6f}, std = 0.01, n = 10}}"))
    checked = demcal("validate", str(folder), check=True)
    assert "placeholder" not in checked.stderr and "reads it" not in checked.stderr, checked.stderr
    summary = json.loads(demcal("calibrate", str(folder), "--json", "--quiet", check=True).stdout)
    assert summary["calibrated"]["restitution_pw"] == pytest.approx(0.62, abs=0.03), summary["stopped"]
    compared = json.loads(demcal("compare", str(folder), "--replicates", "2", "--json", "--quiet",
                                 check=True).stdout)
    assert compared["totals"]["max_abs_z"] <= 2.0, compared["totals"]
    report = json.loads(demcal("report", str(folder), "--json", "--quiet", check=True).stdout)
    assert "zscores" in report["figures"], report["figures"]
