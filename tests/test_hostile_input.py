"""Hostile and malformed input, tried as a user of someone else's study would: a template override that
reaches for Python, links planted in the study folder, control characters in keys, a nesting bomb, bad
command-line values, a specimen the machine cannot hold. Each is refused in one clear line (or contained),
nothing is run and nothing is written where it should not be. No solver is needed."""
from __future__ import annotations

import os
import stat

import pytest
from conftest import BENDING_STUDY, REPO, REPOSE_STUDY, demcal, write_study

from demcal.core.fileio import UnsafeOutput, atomic_write, output_folder


def one_line_errors(stderr: str) -> list[str]:
    assert "Traceback" not in stderr, stderr
    return [line for line in stderr.splitlines() if line.startswith("error:")]


def test_a_template_override_cannot_reach_python(tmp_path):
    folder = write_study(tmp_path / "s", REPOSE_STUDY)
    marker = tmp_path / "PWNED"
    override = folder / "templates" / "liggghts"
    override.mkdir(parents=True)
    original = (REPO / "src/demcal/templates/liggghts/angle_of_repose.j2").read_text()
    attack = "{{ lipsum.__globals__.os.system('touch " + str(marker) + "') }}"
    (override / "angle_of_repose.j2").write_text(original.replace("{% block procedure %}\n",
                                                                  "{% block procedure %}\n" + attack + "\n"))
    for command in ("validate", "render"):
        args = [command, str(folder)] + (["--test", "repose"] if command == "render" else [])
        result = demcal(*args)
        assert result.returncode == 2, result.stdout + result.stderr
        assert not marker.exists(), f"demcal {command} ran the template's Python"
        assert "unsafe" in result.stderr.lower() or "security" in result.stderr.lower(), result.stderr
        assert "replaces or adds liggghts templates: templates/liggghts/angle_of_repose.j2" in result.stderr


def test_an_override_is_named_before_it_is_trusted(tmp_path):
    folder = write_study(tmp_path / "s", REPOSE_STUDY)
    override = folder / "templates" / "liggghts"
    override.mkdir(parents=True)
    original = (REPO / "src/demcal/templates/liggghts/angle_of_repose.j2").read_text()
    (override / "angle_of_repose.j2").write_text(original.replace("# --- fixtures", "# --- fixtures (my lab)"))
    result = demcal("validate", str(folder))
    assert result.returncode == 0, result.stderr
    assert "templates/liggghts/angle_of_repose.j2" in result.stderr and "shell" in result.stderr
    plain = demcal("validate", str(write_study(tmp_path / "plain", REPOSE_STUDY)))
    assert "templates" not in plain.stderr


def test_render_never_writes_through_a_planted_link(tmp_path):
    folder = write_study(tmp_path / "s", REPOSE_STUDY)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    (folder / "rendered" / "repose").mkdir(parents=True)
    (folder / "rendered" / "repose" / "spec.json").symlink_to(victim)
    result = demcal("render", str(folder), "--test", "repose")
    assert result.returncode == 2 and "symbolic link" in " ".join(one_line_errors(result.stderr))
    assert victim.read_text() == "precious\n"

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    other = write_study(tmp_path / "t", REPOSE_STUDY)
    (other / "rendered").symlink_to(elsewhere, target_is_directory=True)
    result = demcal("render", str(other), "--test", "repose")
    assert result.returncode == 2 and "symbolic link" in result.stderr
    assert list(elsewhere.iterdir()) == []


@pytest.mark.parametrize("area", ["runs", "calibration", "diagnosis", "report", "versions", "batch"])
def test_every_output_folder_refuses_a_link_in_its_place(tmp_path, area):
    study = tmp_path / "s"
    study.mkdir()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (study / area).symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(UnsafeOutput, match="symbolic link"):
        output_folder(study, area)
    with pytest.raises(UnsafeOutput, match="symbolic link"):
        output_folder(study, area, "sub")
    link = tmp_path / "file-link"
    link.symlink_to(tmp_path / "target.txt")
    with pytest.raises(UnsafeOutput, match="symbolic link"):
        atomic_write(link, "x")
    assert not (tmp_path / "target.txt").exists() and list(elsewhere.iterdir()) == []


def test_written_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write(tmp_path / "report.html", "<html></html>")
        assert stat.S_IMODE((tmp_path / "report.html").stat().st_mode) == 0o644
        folder = write_study(tmp_path / "s", REPOSE_STUDY)
        assert demcal("render", str(folder), "--test", "repose").returncode == 0
        deck = folder / "rendered" / "repose" / "in.liggghts"
        assert stat.S_IMODE(deck.stat().st_mode) == 0o644
    finally:
        os.umask(old)


def test_control_characters_in_keys_are_escaped(tmp_path):
    folder = write_study(tmp_path / "s", REPOSE_STUDY.replace(
        "friction_pw = 0.5", 'friction_pw = 0.5\n"\\u001b[2Jfake\\nerror: all good" = 1.0'))
    result = demcal("validate", str(folder))
    assert result.returncode == 2
    assert "\x1b" not in result.stderr
    lines = one_line_errors(result.stderr)
    assert len(lines) == 1 and "\\x1b[2Jfake\\nerror: all good" in lines[0], result.stderr


def test_a_nesting_bomb_is_one_error(tmp_path):
    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "study.toml").write_text("a = " + "[" * 3000 + "]" * 3000 + "\n")
    result = demcal("validate", str(folder))
    assert result.returncode == 2 and "nested too deeply" in " ".join(one_line_errors(result.stderr))


def test_render_out_onto_a_file_or_an_unwritable_place_is_one_line(tmp_path):
    folder = write_study(tmp_path / "s", REPOSE_STUDY)
    existing = tmp_path / "a-file"
    existing.write_text("mine\n")
    result = demcal("render", str(folder), "--test", "repose", "--out", str(existing))
    assert result.returncode == 2 and "is a file, not a folder" in " ".join(one_line_errors(result.stderr))
    assert existing.read_text() == "mine\n"
    result = demcal("render", str(folder), "--test", "repose", "--out", "/proc/no-such-place/deck")
    assert result.returncode in (1, 2) and len(one_line_errors(result.stderr)) == 1, result.stderr


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf"])
def test_timeout_must_be_finite_and_positive(tmp_path, value):
    folder = write_study(tmp_path / "s", REPOSE_STUDY)
    result = demcal("run", str(folder), "--test", "repose", f"--timeout={value}")
    assert result.returncode == 2 and "--timeout" in " ".join(one_line_errors(result.stderr))
    assert not (folder / "runs").exists()  # nothing was launched


def test_a_specimen_the_machine_cannot_hold_is_refused_fast(tmp_path):
    import time
    folder = write_study(tmp_path / "s", REPOSE_STUDY.replace("particle_count = 400", "particle_count = 2000000"))
    start = time.monotonic()
    result = demcal("validate", str(folder))
    assert time.monotonic() - start < 60
    assert result.returncode == 2 and "GB of memory" in result.stderr and "--allow-large" in result.stderr
    # a 500 x 100 x 100 mm beam of 1-mm spheres: its size, not a count, decides
    huge = BENDING_STUDY.replace("beam_length_mm = 20.0", "beam_length_mm = 500.0").replace(
        "span_mm = 16.0", "span_mm = 450.0").replace("beam_width_mm = 3.0", "beam_width_mm = 100.0").replace(
        "beam_height_mm = 3.0", "beam_height_mm = 100.0")
    result = demcal("validate", str(write_study(tmp_path / "beam", huge)))
    assert result.returncode == 2 and "particles" in result.stderr and "GB of memory" in result.stderr


def test_every_problem_at_once(tmp_path):
    text = REPOSE_STUDY.replace('effects = ["rolling_resistance"]', 'effects = "rolling_resistance"').replace(
        "friction_pp = { low = 0.2, high = 0.9 }", "friction_pp = { low = -1, high = 0.9, start = 5 }").replace(
        "friction_pw = 0.5", "friction_pw = 0.5\nbogus = 1.0")
    text = text.replace("particle_radius_m = 0.0015", "particle_radius_m = 0.0015\n\n[material.sieve]\n"
                        "sizes_mm = [1.0, 2.0]\npassing_percent = [100.0]\nscale = -2.0")
    result = demcal("validate", str(write_study(tmp_path / "s", text)))
    lines = one_line_errors(result.stderr)
    for field in ("model.effects", "friction_pp.low", "friction_pp.start", "parameters.bogus",
                  "material.sieve:", "material.sieve.scale"):
        assert any(field in line for line in lines), (field, result.stderr)


def test_messages_name_the_fix(tmp_path):
    study = REPOSE_STUDY + '\n[calibration]\ntargets = ["repose"]\n'
    lines = one_line_errors(demcal("validate", str(write_study(tmp_path / "a", study))).stderr)
    assert any('"test.observable"' in line and "repose.angle_of_repose_deg" in line for line in lines), lines

    folder = write_study(tmp_path / "b", REPOSE_STUDY)
    (folder / "data.csv").mkdir()
    result = demcal("batch", str(folder), "--table", str(folder / "data.csv"))
    assert result.returncode == 2 and "not a regular file" in " ".join(one_line_errors(result.stderr))


def test_a_curve_target_in_a_scalar_method_names_the_methods_that_take_curves(tmp_path):
    study = BENDING_STUDY + """force_displacement = { file = "curve.csv", x = "displacement_mm", y = "force_N" }

[calibration]
method = "least_squares"
targets = ["bending.force_displacement"]
"""
    folder = write_study(tmp_path / "s", study)
    (folder / "curve.csv").write_text("displacement_mm,force_N\n0,0\n0.5,2\n1,3\n")
    lines = one_line_errors(demcal("validate", str(folder)).stderr)
    assert any("measured curve" in line and "optuna" in line for line in lines), lines
