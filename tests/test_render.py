"""Rendering: golden decks for both geometries, numbers only, study overrides.

Regenerate the golden files after an intended template change with
`DEMCAL_UPDATE_GOLDEN=1 pytest tests/test_render.py` and review the diff.
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import pytest

from demcal.errors import StudyInvalid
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


def test_every_declared_geometry_and_effect_of_a_solver_has_its_template():
    """A solver's adapter declares what it runs; each declared geometry and effect has its template, and
    each template the package ships belongs to a declared one."""
    from demcal.geometries import GEOMETRIES
    from demcal.solvers import SOLVERS
    from demcal.templating import default_template_root
    for name, adapter in SOLVERS.items():
        root = default_template_root() / name
        needed = {GEOMETRIES[g].template_name(name) for g in adapter.geometries}
        assert all((root / t).is_file() for t in needed), (name, needed)
        shipped = {p.name for p in root.glob("*.j2")} - {"base.j2", "macros.j2", "vtk.j2"}
        assert shipped <= needed, (name, shipped - needed)
        assert {p.stem for p in (root / "effects").glob("*.j2")} == set(adapter.effects), name
        assert set(adapter.slow_effects) <= set(adapter.effects)


def test_a_third_solver_is_one_adapter_and_its_templates(tmp_path, monkeypatch):
    """A throwaway solver, registered for this test only: its adapter declares one geometry and one
    contact law, its template is a file; the study validates, and the deck renders with the checked
    numbers of the run, without a change anywhere else in demcal."""
    from demcal.core.failures import Failure
    from demcal.solvers import SOLVERS, SolverAdapter, solvers_running

    class Toy(SolverAdapter):
        name, input_file = "toy", "deck.toy"
        geometries, contact_laws = ("drop_test",), ("hertz_mindlin",)

        def version(self):
            return "toy 1.0"

        def unavailable(self):
            return None

        def command(self, run_dir):
            return ["true"]

        def failure(self, run_dir, returncode) -> Failure | None:
            return None

        def parse(self, run_dir):
            return {}

    monkeypatch.setitem(SOLVERS, "toy", Toy())
    assert solvers_running("geometries", "drop_test") == ("liggghts", "yade", "toy")
    text = (REPOSE_STUDY.replace('effects = ["rolling_resistance"]', "effects = []")
            .replace("rolling_friction_pp = 0.2\nrolling_friction_pw = 0.2\n", "")
            .replace('geometry = "angle_of_repose"\nsolver = "liggghts"', 'geometry = "drop_test"\nsolver = "toy"')
            .replace("particle_count = 400\ncylinder_radius_mm = 15.0\nlift_speed_m_s = 0.05", "drop_height_mm = 50.0")
            .replace("angle_of_repose_deg = { value = 25.0, std = 1.0, n = 5 }",
                     "restitution_velocity = { value = 0.5, std = 0.02, n = 5 }"))
    folder = write_study(tmp_path / "toy-study", text)
    (folder / "templates" / "toy").mkdir(parents=True)
    (folder / "templates" / "toy" / "drop_test.j2").write_text(
        "drop from {{ start_height_m }} m, friction {{ params.friction_pw }}, seed {{ seed }}\n")
    files = render_files(load(folder).spec("repose", seed=7), folder)
    assert files["deck.toy"] == f"drop from {format_number(0.05 + 0.0015)} m, friction 0.5, seed 7\n", files
    with pytest.raises(StudyInvalid, match="not available on .toy."):
        load(write_study(tmp_path / "toy-repose", text.replace('geometry = "drop_test"', 'geometry = "angle_of_repose"')
                         .replace("drop_height_mm = 50.0", "")))
