"""The run store is keyed by the files the solver reads, and a damaged run folder is set aside and run
again: real LIGGGHTS drop runs (about a second each)."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from demcal.runs.runner import execute, spec_key
from demcal.study import load

from conftest import DROP_STUDY, REPO, REPOSE_STUDY, demcal, write_study

pytestmark = pytest.mark.solver

DROP = "[study]\nname = \"store\"\n" + DROP_STUDY + """timeout_s = 120

[tests.conditions]
drop_height_mm = 50.0

[tests.measurements]
restitution_velocity = { value = 0.5, std = 0.01, n = 10 }
"""


def test_identical_decks_hit_and_a_change_to_a_geometrys_python_is_a_new_run(tmp_path, monkeypatch):
    folder = write_study(tmp_path / "drop", DROP)
    study = load(folder)
    first = execute(study.spec("drop"), study.store, folder)
    assert first.ok and not first.cached, first.failure
    again = execute(load(folder).spec("drop"), study.store, folder)
    assert again.cached and again.key == first.key
    # the study's name and description are not read by the solver: the same run
    renamed = write_study(tmp_path / "drop", DROP.replace('name = "store"', 'name = "other"\ndescription = "x"'))
    assert spec_key(load(renamed).spec("drop"), renamed) == first.key

    # a change to the geometry's time-step formula (Python, not a template) changes the deck and the key
    from demcal.geometries import drop_test
    original = drop_test.hertz_contact_time_s
    monkeypatch.setattr(drop_test, "hertz_contact_time_s", lambda *a: 0.9 * original(*a))
    changed = execute(study.spec("drop"), study.store, folder)
    assert changed.key != first.key and not changed.cached and changed.ok, changed.failure


def test_one_changed_template_moves_only_the_keys_of_the_tests_that_use_it(tmp_path):
    both = REPOSE_STUDY + """
[[tests]]
name = "drop"
geometry = "drop_test"
solver = "liggghts"

[tests.conditions]
drop_height_mm = 50.0

[tests.measurements]
restitution_velocity = { value = 0.5, std = 0.01, n = 10 }
"""
    folder = write_study(tmp_path / "both", both)
    study = load(folder)
    before = {name: spec_key(study.spec(name), folder) for name in ("repose", "drop")}
    override = folder / "templates" / "liggghts"
    override.mkdir(parents=True)
    original = (REPO / "src/demcal/templates/liggghts/drop_test.j2").read_text()
    (override / "drop_test.j2").write_text(original.replace("{% block procedure %}\n",
                                                         "{% block procedure %}\n# my lab's copy\n"))
    study = load(folder)
    after = {name: spec_key(study.spec(name), folder) for name in ("repose", "drop")}
    assert after["repose"] == before["repose"]
    assert after["drop"] != before["drop"]


def _damage_cases(result: Path) -> dict[str, str]:
    whole = result.read_text()
    return {"truncated": whole[: min(5000, len(whole) // 2)], "a list": "[]",
            "the key alone": json.dumps({"key": result.parent.name})}


@pytest.mark.parametrize("damage", ["truncated", "a list", "the key alone", "spec.json", "claim"])
def test_a_damaged_run_folder_is_set_aside_named_and_run_again(tmp_path, damage):
    folder = write_study(tmp_path / "drop", DROP)
    first = json.loads(demcal("run", str(folder), "--test", "drop", "--json", check=True).stdout)
    run_dir = Path(first["run_dir"])
    if damage == "spec.json":
        (run_dir / "spec.json").write_text('{"key": "')
    elif damage == "claim":  # a claim left unreadable by a writer that is gone
        claim = run_dir.parent / f"{first['key']}.claim"
        claim.write_text("")
        old = time.time() - 3600
        os.utime(claim, (old, old))
        (run_dir / "result.json").unlink()
    else:
        (run_dir / "result.json").write_text(_damage_cases(run_dir / "result.json")[damage])

    second = demcal("run", str(folder), "--test", "drop", "--json")
    assert second.returncode == 0, second.stderr
    assert "Traceback" not in second.stderr
    record = json.loads(second.stdout)
    assert record["ok"] and not record["cached"] and record["key"] == first["key"]
    assert record["responses"]["restitution_velocity"] == first["responses"]["restitution_velocity"]
    if damage != "claim":
        assert str(run_dir) in second.stderr and "moved to" in second.stderr
        assert list(run_dir.parent.glob(f"{first['key']}.corrupt-*"))  # kept for inspection
    third = json.loads(demcal("run", str(folder), "--test", "drop", "--json", check=True).stdout)
    assert third["cached"]


def test_runs_lists_the_store_and_show_prints_one_run(tmp_path):
    folder = write_study(tmp_path / "drop", DROP.replace("[[tests]]", "[parameters]\nrestitution_pw = { low = 0.3, high = 0.8 }\n\n[[tests]]"))
    keys = [json.loads(demcal("run", str(folder), "--test", "drop", "--set", f"restitution_pw={e}", "--json",
                              check=True).stdout)["key"] for e in (0.4, 0.7)]
    listed = json.loads(demcal("runs", str(folder), "--json", check=True).stdout)
    assert sorted(r["key"] for r in listed) == sorted(keys)
    assert all(r["test"] == "drop" and r["state"] == "ok" for r in listed)
    only = json.loads(demcal("runs", str(folder), "--where", "restitution_pw=0.7", "--json", check=True).stdout)
    assert [r["key"] for r in only] == [keys[1]] and only[0]["parameters"]["restitution_pw"] == 0.7
    assert json.loads(demcal("runs", str(folder), "--failed", "--json", check=True).stdout) == []
    table = demcal("runs", str(folder), check=True).stdout
    assert keys[0] in table and "restitution_pw" in table and "2 run(s)" in table

    shown = demcal("show", str(folder), keys[0], check=True).stdout
    assert "restitution_velocity" in shown and "in.liggghts" in shown and "restitution_pw = 0.4" in shown
    record = json.loads(demcal("show", str(folder), keys[0], "--json", check=True).stdout)
    assert record["spec"]["parameters"]["restitution_pw"] == 0.4 and "trajectory.txt" in record["files"]

    (folder / "runs" / keys[1] / "result.json").write_text("[]")  # listed as damaged, not moved by a listing
    damaged = json.loads(demcal("runs", str(folder), "--failed", "--json", check=True).stdout)
    assert [(r["key"], r["state"]) for r in damaged] == [(keys[1], "damaged")]
    assert (folder / "runs" / keys[1]).is_dir()
    bad = demcal("show", str(folder), "nonsense")
    assert bad.returncode == 2 and "24 hexadecimal digits" in bad.stderr and "Traceback" not in bad.stderr
