"""Every rejected study names the file and the field, and nothing runs or is written."""
from __future__ import annotations

import pytest

from demcal.errors import StudyInvalid
from demcal.study import load

from conftest import BENDING_STUDY, REPOSE_STUDY, demcal, write_study


def problems_for(tmp_path, text: str, files: dict[str, bytes] | None = None) -> list:
    folder = write_study(tmp_path / "s", text)
    for name, content in (files or {}).items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(content)
    with pytest.raises(StudyInvalid) as info:
        load(folder)
    for problem in info.value.problems:
        assert problem.file.endswith("study.toml")
    return info.value.problems


def assert_field(problems, field: str, *words: str) -> None:
    hits = [p for p in problems if p.field == field]
    assert hits, f"no problem on {field}: {[str(p) for p in problems]}"
    text = " ".join(f"{p.message} {p.allowed}" for p in hits)
    for word in words:
        assert word in text, f"{word!r} not in {text!r}"


def test_valid_studies_load(repose_study, bending_study):
    assert load(repose_study).tests["repose"].conditions["particle_count"] == 400
    assert load(bending_study).model.effects == ("bonds",)


def test_unknown_top_level_key_suggests(tmp_path):
    problems = problems_for(tmp_path, REPOSE_STUDY + "\n[materail]\nx = 1\n")
    assert_field(problems, "materail", "unknown key", "did you mean 'material'")


def test_unknown_material_key_suggests(tmp_path):
    text = REPOSE_STUDY.replace("density_kg_m3 = 2500.0", "densty_kg_m3 = 2500.0")
    problems = problems_for(tmp_path, text)
    assert_field(problems, "material.densty_kg_m3", "did you mean 'density_kg_m3'")
    assert_field(problems, "material.density_kg_m3", "required field is missing")


def test_unknown_condition_suggests(tmp_path):
    text = REPOSE_STUDY.replace("lift_speed_m_s = 0.05", "lift_sped_m_s = 0.05")
    problems = problems_for(tmp_path, text)
    assert_field(problems, "tests[0] (repose).conditions.lift_sped_m_s", "did you mean 'lift_speed_m_s'")


def test_missing_required_test_field(tmp_path):
    text = REPOSE_STUDY.replace('geometry = "angle_of_repose"\n', "")
    assert_field(problems_for(tmp_path, text), "tests[0] (repose).geometry", "required")


def test_wrong_type(tmp_path):
    text = REPOSE_STUDY.replace("density_kg_m3 = 2500.0", 'density_kg_m3 = "heavy"')
    assert_field(problems_for(tmp_path, text), "material.density_kg_m3", "must be a number")


@pytest.mark.parametrize("literal", ["nan", "inf", "1e400"])
def test_non_finite_numbers(tmp_path, literal):
    text = REPOSE_STUDY.replace("friction_pw = 0.5", f"friction_pw = {literal}")
    assert_field(problems_for(tmp_path, text), "parameters.friction_pw", "finite")


def test_low_not_below_high(tmp_path):
    text = REPOSE_STUDY.replace("{ low = 0.2, high = 0.9 }", "{ low = 0.9, high = 0.2 }")
    assert_field(problems_for(tmp_path, text), "parameters.friction_pp", "must be below high")


@pytest.mark.parametrize("old,new,field,allowed", [
    ("density_kg_m3 = 2500.0", "density_kg_m3 = 0.0", "material.density_kg_m3", "(0, inf]"),
    ("poisson_ratio = 0.3\nyoungs_modulus_Pa = 5.0e6", "poisson_ratio = 0.5\nyoungs_modulus_Pa = 5.0e6",
     "material.poisson_ratio", "(-1, 0.5)"),
    ("restitution_pp = 0.5", "restitution_pp = 0.0", "parameters.restitution_pp", "(0, 1]"),
    ("restitution_pw = 0.5", "restitution_pw = 1.2", "parameters.restitution_pw", "(0, 1]"),
    ("friction_pw = 0.5", "friction_pw = -0.1", "parameters.friction_pw", "[0, inf]"),
    ("particle_radius_m = 0.0015", "particle_radius_m = 0.0", "material.particle_radius_m", "(0, inf]"),
])
def test_physical_bounds(tmp_path, old, new, field, allowed):
    assert old in REPOSE_STUDY
    assert_field(problems_for(tmp_path, REPOSE_STUDY.replace(old, new)), field, "outside physical bounds", allowed)


def test_unknown_geometry_solver_effect(tmp_path):
    text = (REPOSE_STUDY.replace('geometry = "angle_of_repose"', 'geometry = "angle_of_reposee"')
            .replace('solver = "liggghts"', 'solver = "ligghts"')
            .replace('effects = ["rolling_resistance"]', 'effects = ["rolling_resistence"]'))
    problems = problems_for(tmp_path, text)
    assert_field(problems, "tests[0] (repose).geometry", "did you mean 'angle_of_repose'", "three_point_bending")
    assert_field(problems, "tests[0] (repose).solver", "did you mean 'liggghts'")
    assert_field(problems, "model.effects[0]", "did you mean 'rolling_resistance'")


def test_geometry_not_on_solver(tmp_path):
    text = BENDING_STUDY.replace('solver = "yade"', 'solver = "liggghts"')
    assert_field(problems_for(tmp_path, text), "tests[0] (bending).solver", "not available on 'liggghts'", "yade")


def test_parameter_of_effect_not_switched_on(tmp_path):
    text = REPOSE_STUDY.replace('effects = ["rolling_resistance"]', "effects = []")
    assert_field(problems_for(tmp_path, text), "parameters.rolling_friction_pp", "effect 'rolling_resistance'")


CURVE = '\n[tests.measurements.surface_profile]\nfile = "{file}"\nx = "radius_mm"\ny = "height_mm"\n'


def test_missing_data_file(tmp_path):
    problems = problems_for(tmp_path, REPOSE_STUDY + CURVE.format(file="data/profile.csv"))
    assert_field(problems, "tests[0] (repose).measurements.surface_profile.file", "not found")


def test_unreadable_data_file(tmp_path):
    problems = problems_for(tmp_path, REPOSE_STUDY + CURVE.format(file="data/profile.csv"),
                            {"data/profile.csv": b"\xff\xfe\x00binary"})
    assert_field(problems, "tests[0] (repose).measurements.surface_profile.file", "cannot read")


def test_curve_without_named_columns(tmp_path):
    problems = problems_for(tmp_path, REPOSE_STUDY + CURVE.format(file="data/profile.csv"),
                            {"data/profile.csv": b"r_mm,h_mm\n0,10\n5,8\n"})
    assert_field(problems, "tests[0] (repose).measurements.surface_profile.file", "no column radius_mm", "r_mm")


def test_template_override_may_not_link_out_of_the_study(tmp_path):
    (tmp_path / "secret.j2").write_text("{{ 1 }}\n")
    (tmp_path / "s" / "templates" / "liggghts").mkdir(parents=True)  # problems_for's study folder is s/
    (tmp_path / "s" / "templates" / "liggghts" / "angle_of_repose.j2").symlink_to(tmp_path / "secret.j2")
    problems = problems_for(tmp_path, REPOSE_STUDY)
    assert_field(problems, "templates/liggghts/angle_of_repose.j2", "outside the study folder")


def test_data_file_linked_out_of_the_study_is_refused(tmp_path):
    (tmp_path / "outside.csv").write_text("radius_mm,height_mm\n0,1\n1,0\n")
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "profile.csv").symlink_to(tmp_path / "outside.csv")
    problems = problems_for(tmp_path, REPOSE_STUDY + CURVE.format(file="profile.csv"))
    assert_field(problems, "tests[0] (repose).measurements.surface_profile.file", "outside the study folder")


def test_data_path_may_not_escape(tmp_path):
    (tmp_path / "outside.csv").write_text("radius_mm,height_mm\n0,1\n1,0\n")
    problems = problems_for(tmp_path, REPOSE_STUDY + CURVE.format(file="../outside.csv"))
    assert_field(problems, "tests[0] (repose).measurements.surface_profile.file", "outside the study folder")


def test_curve_measurement_loads(tmp_path):
    folder = write_study(tmp_path / "s", REPOSE_STUDY + CURVE.format(file="data/profile.csv"))
    (folder / "data").mkdir()
    (folder / "data/profile.csv").write_text("# measured\nradius_mm,height_mm\n0,10\n5,8\n10,5\n")
    m = load(folder).tests["repose"].measurements["surface_profile"]
    assert m.x_values == (0.0, 5.0, 10.0) and m.y_values == (10.0, 8.0, 5.0)


def test_unknown_observable_suggests(tmp_path):
    text = REPOSE_STUDY.replace("angle_of_repose_deg = {", "angle_of_repos_deg = {")
    assert_field(problems_for(tmp_path, text), "tests[0] (repose).measurements.angle_of_repos_deg",
                 "did you mean 'angle_of_repose_deg'")


def test_impossible_geometry_caught_before_running(tmp_path):
    text = BENDING_STUDY.replace("span_mm = 16.0", "span_mm = 25.0")
    problems = problems_for(tmp_path, text)
    assert any("span_mm must be shorter" in p.message for p in problems)


def test_cli_invalid_exit_2_nothing_written(tmp_path):
    folder = write_study(tmp_path / "s", REPOSE_STUDY.replace("friction_pw = 0.5", "friction_pw = -1.0"))
    before = sorted(p.name for p in folder.iterdir())
    result = demcal("run", str(folder), "--test", "repose")
    assert result.returncode == 2
    assert "study.toml: parameters.friction_pw" in result.stderr and "nothing was run" in result.stderr
    assert result.stdout == ""
    assert sorted(p.name for p in folder.iterdir()) == before


def test_cli_set_injection_refused(repose_study):
    for value in ["0.5\nshell touch x", "__import__('os')", "1e400", "nan"]:
        result = demcal("run", str(repose_study), "--test", "repose", "--set", f"friction_pp={value}")
        assert result.returncode == 2, value
        assert "--set: friction_pp" in result.stderr
    assert not (repose_study / "runs").exists()
    assert not (repose_study / "x").exists()


def test_cli_set_unknown_parameter(repose_study):
    result = demcal("render", str(repose_study), "--test", "repose", "--set", "friction_ppp=0.3")
    assert result.returncode == 2 and "did you mean 'friction_pp'" in result.stderr


def test_init_writes_a_study_for_every_geometry_that_validates_and_flags_its_placeholders(tmp_path):
    from demcal.geometries import GEOMETRIES
    from demcal.scaffold import set_in_file, unread_parameters
    from demcal.solvers import solvers_running
    from demcal.study import load
    for geometry in GEOMETRIES:
        for solver in solvers_running("geometries", geometry):
            folder = tmp_path / f"{geometry}-{solver}"
            demcal("init", str(folder), "--geometry", geometry, "--solver", solver, check=True)
            checked = demcal("validate", str(folder))
            assert checked.returncode == 0, checked.stderr
            assert "placeholder: replace with your measurement" in checked.stderr
            assert "no test of this study reads it" not in checked.stderr, checked.stderr
            study = load(folder)
            assert study.placeholders() and study.calibration.targets, geometry
            assert unread_parameters(study, set_in_file(study)) == [], (geometry, solver)
            calibrated = [n for n, p in study.parameters.items() if p.calibrated]
            assert calibrated and set(calibrated) <= set(study.model.parameter_defs)
    bad = demcal("init", str(tmp_path / "x"), "--geometry", "three_point_bending", "--solver", "liggghts")
    assert bad.returncode == 2 and "not available" in bad.stderr


def test_init_infers_the_only_solver_and_asks_when_there_are_two(tmp_path):
    one = demcal("init", str(tmp_path / "bend"), "--geometry", "three_point_bending", check=True)
    assert 'solver = "yade"' in (tmp_path / "bend" / "study.toml").read_text(), one.stdout
    # the YADE bonded tests run CohFrictMat: a Hertz law's restitution would be read by no deck
    assert 'contact_law = "cohesive_frictional"' in (tmp_path / "bend" / "study.toml").read_text()
    assert "restitution" not in (tmp_path / "bend" / "study.toml").read_text()
    two = demcal("init", str(tmp_path / "drop"), "--geometry", "drop_test")
    assert two.returncode == 2 and "--solver" in two.stderr and "liggghts, yade" in two.stderr
    assert not (tmp_path / "drop").exists()
    listing = demcal("init", "--list", check=True).stdout
    assert "three_point_bending" in listing and "[liggghts, yade]" in listing


def test_a_placeholder_measurement_is_refused_before_calibrating_and_nothing_runs(tmp_path):
    folder = tmp_path / "drop"
    demcal("init", str(folder), "--geometry", "drop_test", "--solver", "liggghts", check=True)
    for command in ("calibrate", "compare"):
        refused = demcal(command, str(folder))
        assert refused.returncode == 2, refused.stderr
        assert "restitution_velocity: placeholder: replace it with your measurement" in refused.stderr
    assert not (folder / "runs").exists() or not any((folder / "runs").iterdir())


def test_validate_warns_about_a_parameter_no_test_reads(tmp_path):
    # YADE's bonded beam under the Hertz law's name still runs CohFrictMat: restitution is read by no deck
    text = BENDING_STUDY.replace('contact_law = "cohesive_frictional"', 'contact_law = "hertz_mindlin"')
    (tmp_path / "study.toml").write_text(text.replace("[parameters]", "[parameters]\nrestitution_pp = 0.4"))
    checked = demcal("validate", str(tmp_path))
    assert checked.returncode == 0, checked.stderr
    assert "parameters.restitution_pp: no test of this study reads it" in checked.stderr, checked.stderr
    assert "parameters.friction_pp" not in checked.stderr and "bond_normal_strength" not in checked.stderr


def test_effect_a_geometry_cannot_represent(tmp_path):
    from conftest import DROP_STUDY
    text = DROP_STUDY.replace('contact_law = "hertz_mindlin"', 'contact_law = "hertz_mindlin"\neffects = ["particle_shape"]')
    assert_field(problems_for(tmp_path, text), "model.effects", "cannot represent effect 'particle_shape'")


def test_a_drop_test_takes_a_size_spread_as_moot_and_the_diagnosis_may_try_it(tmp_path):
    # one grain of the material radius, as the inclined plane's bodies: a study of heaps and a drop is
    # still a study in which a size spread can be switched on, or diagnosed as missing on the heaps
    from demcal.diagnosis.diagnose import candidate_effects
    from demcal.diagnosis.probes import moot_tests
    from demcal.runs.runner import render_files
    from conftest import DROP_STUDY
    drop_test = DROP_STUDY.split("[[tests]]")[1]
    text = REPOSE_STUDY + "\n[[tests]]" + drop_test
    folder = write_study(tmp_path / "plain", text)
    study = load(folder)
    allowed, refused = candidate_effects(study)
    assert "size_distribution" in allowed, refused.get("size_distribution")
    assert moot_tests(study, "size_distribution") == {"drop"}
    spread = load(write_study(tmp_path / "spread", text.replace('effects = ["rolling_resistance"]',
                                                                'effects = ["rolling_resistance", "size_distribution"]')))
    decks = [render_files(s.spec("drop"), f) for s, f in ((study, folder), (spread, tmp_path / "spread"))]
    body = [{n: [line.strip() for line in t.splitlines() if line.strip() and not line.startswith("#")]
             for n, t in d.items()} for d in decks]
    assert body[0] == body[1]  # the solver reads the same commands: the header comment names the effects


def test_bonded_specimens_refuse_particle_shape(tmp_path):
    text = BENDING_STUDY.replace('effects = ["bonds"]', 'effects = ["bonds", "particle_shape"]')
    assert_field(problems_for(tmp_path, text), "model.effects", "cannot represent effect 'particle_shape'")


SIEVE = """
[material.sieve]
sizes_mm = [2.36, 3.0, 4.5, 6.0]
passing_percent = [0.0, 27.6, 72.1, 100.0]
"""


def test_sieve_table_needs_the_effect_and_a_valid_table(tmp_path):
    with_sieve = REPOSE_STUDY.replace("particle_radius_m = 0.0015\n", "particle_radius_m = 0.0015\n" + SIEVE)
    assert_field(problems_for(tmp_path / "a", with_sieve), "material.sieve", "needs the size_distribution effect")
    bad = with_sieve.replace("[0.0, 27.6, 72.1, 100.0]", "[0.0, 72.1, 27.6, 100.0]").replace(
        'effects = ["rolling_resistance"]', 'effects = ["rolling_resistance", "size_distribution"]')
    assert_field(problems_for(tmp_path / "b", bad), "material.sieve", "must not fall")
    short = with_sieve.replace("100.0]", "90.0]").replace(
        'effects = ["rolling_resistance"]', 'effects = ["rolling_resistance", "size_distribution"]')
    assert_field(problems_for(tmp_path / "c", short), "material.sieve.passing_percent", "100 %")


def test_a_second_study_file_shares_the_store_and_keeps_its_outputs_apart(repose_study):
    """STUDY/surrogate.toml: a second calibration on the same runs; its outputs go to STUDY/surrogate/."""
    (repose_study / "surrogate.toml").write_text((repose_study / "study.toml").read_text())
    main, second = load(repose_study), load(repose_study / "surrogate.toml")
    assert second.store.root == main.store.root
    assert second.outputs == repose_study / "surrogate" and main.outputs == repose_study
    assert second.file == repose_study / "surrogate.toml" and main.file == repose_study / "study.toml"
    (repose_study / "surrogate.toml").write_text("[model]\ncontact_law = 'nope'\n")
    with pytest.raises(StudyInvalid) as err:
        load(repose_study / "surrogate.toml")
    assert "surrogate.toml" in str(err.value)


def test_each_calibration_method_has_one_entry_and_one_engine(tmp_path):
    """A method is declared once at the study floor (its settings) and has exactly one engine that reads
    only its own sub-table; a study's bad setting is reported with the method's allowed values."""
    from demcal.calibrate.registry import ENGINES
    from demcal.study.methods import METHODS
    assert set(ENGINES) == set(METHODS)
    for name, engine in ENGINES.items():
        assert engine.settings is METHODS[name]
        assert len(METHODS[name].tables) > 1 or set(METHODS[name].tables) == {name}  # cfg: the table named after it
    text = REPOSE_STUDY + '\n[calibration]\nmethod = "least_squares"\ntargets = ["repose.angle_of_repose_deg"]\n' \
        '[calibration.least_squares]\nmax_iterations = 0\n[calibration.optuna]\nsampler = "annealing"\n'
    problems = problems_for(tmp_path, text)
    assert_field(problems, "calibration.least_squares.max_iterations", "1", "100")
    assert_field(problems, "calibration.optuna.sampler", "tpe", "cmaes")
    text = REPOSE_STUDY + '\n[calibration]\nmethod = "simplex"\ntargets = ["repose.angle_of_repose_deg"]\n'
    assert_field(problems_for(tmp_path / "m", text), "calibration.method", *METHODS)


def test_every_listing_command_prints_json_and_validate_lists_problems_as_json(tmp_path):
    import json
    geometries = json.loads(demcal("geometries", "--json", check=True).stdout)
    bending = next(g for g in geometries if g["name"] == "three_point_bending")
    assert "yade" in bending["solvers"] and any(c["name"] == "tools" and c["choices"] for c in bending["conditions"])
    effects = json.loads(demcal("effects", "--json", check=True).stdout)
    rolling = next(e for e in effects["effects"] if e["name"] == "rolling_resistance")
    assert rolling["parameters"][0]["off"] == 0.0 and len(rolling["parameters"][0]["default_range"]) == 2
    design = json.loads(demcal("doe", "design", "box_behnken", "--factors", "a:0:1,b:1:2,c:0:3", "--json",
                               check=True).stdout)
    assert design["runs"] == 15 == len(design["rows"]) and {"a", "a_coded"} <= set(design["rows"][0])
    folder = write_study(tmp_path / "ok", REPOSE_STUDY)
    valid = json.loads(demcal("validate", str(folder), "--json", check=True).stdout)
    assert valid["valid"] and valid["tests"][0]["geometry"] == "angle_of_repose"
    bad = write_study(tmp_path / "bad", REPOSE_STUDY.replace("particle_radius_m", "particle_radius_mm"))
    result = demcal("validate", str(bad), "--json")
    invalid = json.loads(result.stdout)
    assert result.returncode == 2 and not invalid["valid"]
    assert any("particle_radius_mm" in p for p in invalid["problems"]), invalid


def test_the_bash_completion_completes_commands_and_their_options(tmp_path):
    import subprocess
    script = tmp_path / "demcal.bash"
    script.write_text(demcal("completion", "bash", check=True).stdout)

    def complete(line: str) -> list[str]:
        words = line.split(" ")
        out = subprocess.run(["bash", "-c", f'source {script}; COMP_WORDS=({line}); COMP_CWORD={len(words) - 1}; '
                              f'COMP_LINE="{line}"; COMP_POINT={len(line)}; _shtab_demcal; echo "${{COMPREPLY[@]}}"'],
                             capture_output=True, text=True, check=True)
        return out.stdout.split()

    assert complete("demcal dia") == ["diagnose"]
    assert "--candidates" in complete("demcal diagnose --c")


@pytest.mark.parametrize("value,message", [("-1", "must be within [0, inf] steps"), ("1.5", "whole number"), ('"yes"', "")])
def test_snapshots_must_be_a_whole_number_of_steps(tmp_path, value, message):
    folder = write_study(tmp_path / "s", REPOSE_STUDY.replace("[tests.conditions]\n", f"[tests.conditions]\nsnapshots = {value}\n", 1))
    with pytest.raises(StudyInvalid) as exc:
        load(folder)
    assert "conditions.snapshots" in str(exc.value) and message in str(exc.value), str(exc.value)
