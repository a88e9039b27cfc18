"""Rendering: golden decks for both geometries, numbers only, study overrides.

Regenerate the golden files after an intended template change with
`DEMCAL_UPDATE_GOLDEN=1 pytest tests/test_render.py` and review the diff.
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import pytest

from demcal.numbers import NotANumber, format_number
from demcal.runs.runner import render_files, spec_key
from demcal.study import load

from conftest import REPOSE_STUDY, demcal, write_study

GOLDEN = Path(__file__).parent / "golden"


def check_golden(name: str, text: str) -> None:
    path = GOLDEN / name
    if os.environ.get("DEMCAL_UPDATE_GOLDEN"):
        path.write_text(text)
    assert path.exists(), f"golden file {path} missing; set DEMCAL_UPDATE_GOLDEN=1 to create it"
    assert text == path.read_text(), f"{name} differs from its golden copy"


def test_golden_liggghts_angle_of_repose(repose_study):
    files = render_files(load(repose_study).spec("repose", seed=3), repose_study)
    assert set(files) == {"in.liggghts", "cylinder.stl"}
    check_golden("angle_of_repose.in.liggghts", files["in.liggghts"])
    stl = files["cylinder.stl"]
    assert stl.startswith("solid cylinder") and stl.count("facet normal") % 96 == 0 and stl.count("facet normal") > 96


def test_golden_yade_three_point_bending(bending_study):
    files = render_files(load(bending_study).spec("bending"), bending_study)
    check_golden("three_point_bending.run.py", files["run.py"])
    compile(files["run.py"], "run.py", "exec")  # a valid Python script


def test_numbers_exact_and_checked():
    assert format_number(0.1) == "0.1" and float(format_number(1 / 3)) == 1 / 3
    assert format_number(12) == "12"
    for bad in ["0.5\nshell touch x", "__import__('os')", float("inf"), float("nan"), True, None, [1]]:
        with pytest.raises(NotANumber):
            format_number(bad)


@pytest.mark.parametrize("value", ["0.5\nshell touch x", "__import__('os')", float("inf"), float("nan")])
def test_spec_with_non_number_refused_by_template(repose_study, bending_study, value):
    for folder, test, name in [(repose_study, "repose", "friction_pp"), (bending_study, "bending", "friction_pp")]:
        spec = load(folder).spec(test)
        params = dict(spec.parameters)
        params[name] = value
        bad = dataclasses.replace(spec, parameters=tuple(sorted(params.items())))
        with pytest.raises((NotANumber, TypeError)):
            render_files(bad, folder)


def test_parameter_value_reaches_deck_exactly(repose_study):
    spec = load(repose_study).spec("repose", {"friction_pp": 0.123456789012345})
    deck = render_files(spec, repose_study)["in.liggghts"]
    assert "coefficientFriction peratomtypepair 3 0.123456789012345 0.5" in deck


def test_study_template_override(repose_study, tmp_path):
    plain = write_study(tmp_path / "plain", REPOSE_STUDY)
    override = repose_study / "templates" / "liggghts"
    override.mkdir(parents=True)
    original = (Path(__file__).parents[1] / "src/demcal/templates/liggghts/angle_of_repose.j2").read_text()
    (override / "angle_of_repose.j2").write_text(original.replace("# --- fixtures", "# --- fixtures (my lab)"))
    study = load(repose_study)
    deck = render_files(study.spec("repose"), repose_study)["in.liggghts"]
    assert "# --- fixtures (my lab)" in deck
    # a template change is a new run: the key is the rendered files'
    assert spec_key(load(plain).spec("repose"), plain) != spec_key(study.spec("repose"), repose_study)


def test_render_command_writes_readable_deck(repose_study, tmp_path):
    out = tmp_path / "deck"
    result = demcal("render", str(repose_study), "--test", "repose", "--set", "friction_pp=0.7", "--out", str(out),
                    check=True)
    assert str(out / "in.liggghts") in result.stdout
    assert "coefficientFriction peratomtypepair 3 0.7 0.5" in (out / "in.liggghts").read_text()
    assert (out / "cylinder.stl").exists() and (out / "spec.json").exists()


def test_particle_shape_renders_two_sphere_clumps(tmp_path):
    """The physics check (400 clumps, aspect 1.5: 26.0 deg vs 23.1 deg for spheres) takes 9 minutes
    here, too long for the suite; the deck is checked instead."""
    study_dir = write_study(tmp_path / "shape", REPOSE_STUDY.replace(
        'effects = ["rolling_resistance"]', 'effects = ["rolling_resistance", "particle_shape"]'))
    deck = render_files(load(study_dir).spec("repose", {"particle_aspect_ratio": 1.5}), study_dir)["in.liggghts"]
    assert "particletemplate/multisphere" in deck and "nspheres 2" in deck
    assert "spheres -0.00075 0.0 0.0 0.0015 0.00075 0.0 0.0 0.0015" in deck  # offset r (aspect - 1)
    assert "fix clumps all multisphere" in deck and "nve/sphere" not in deck
    spheres = render_files(load(study_dir).spec("repose", {"particle_aspect_ratio": 1.0}), study_dir)["in.liggghts"]
    assert "multisphere" not in spheres and "nve/sphere" in spheres  # aspect 1 = the "off" value
