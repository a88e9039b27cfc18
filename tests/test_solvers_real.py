"""The real solvers on tiny specimens: plausible physics, caching, failures as values."""
from __future__ import annotations

import json
import os
import stat
import subprocess
import time
from pathlib import Path

import pytest
from conftest import demcal

from demcal.core.failures import Reason
from demcal.runs.runner import execute
from demcal.study import load

pytestmark = pytest.mark.solver


def run(folder: Path, test: str, overrides: dict | None = None, seed: int = 1, timeout: float = 300.0,
        conditions: dict | None = None):
    """One real run of a study's test; `conditions` replaces some of the test's conditions."""
    import dataclasses
    study = load(folder)
    spec = study.spec(test, overrides, seed)
    if conditions:
        spec = dataclasses.replace(spec, conditions=tuple(sorted({**spec.conds, **conditions}.items())))
    return execute(spec, study.store, study.folder, timeout)


def test_liggghts_repose_angle_plausible_and_grows_with_friction(repose_study):
    low = run(repose_study, "repose", {"friction_pp": 0.2})
    high = run(repose_study, "repose", {"friction_pp": 0.9})
    assert low.ok and high.ok, (low.failure, high.failure)
    a_low, a_high = low.responses["angle_of_repose_deg"], high.responses["angle_of_repose_deg"]
    print(f"repose angle: friction 0.2 -> {a_low:.2f} deg ({low.wall_time_s:.1f} s), "
          f"0.9 -> {a_high:.2f} deg ({high.wall_time_s:.1f} s)")
    assert 10.0 < a_low < 45.0 and 10.0 < a_high < 45.0
    assert a_high > a_low + 2.0
    assert low.responses["particles_lost"] == 0
    profile = low.responses["surface_profile"]
    assert profile.x_name == "radius_mm" and max(profile.y) == pytest.approx(low.responses["heap_height_mm"])
    assert (low.run_dir / "final.vtk").exists()


def test_yade_bending_peak_positive_and_grows_with_bond_strength(bending_study):
    weak = run(bending_study, "bending", {"bond_normal_strength_Pa": 5e6, "bond_shear_strength_Pa": 5e6})
    strong = run(bending_study, "bending", {"bond_normal_strength_Pa": 2e7, "bond_shear_strength_Pa": 2e7})
    assert weak.ok and strong.ok, (weak.failure, strong.failure)
    f_weak, f_strong = weak.responses["peak_force_N"], strong.responses["peak_force_N"]
    print(f"bending peak: bonds 5e6 Pa -> {f_weak:.3f} N ({weak.wall_time_s:.1f} s), "
          f"2e7 Pa -> {f_strong:.3f} N ({strong.wall_time_s:.1f} s)")
    assert 0.0 < f_weak < f_strong
    assert f_strong / f_weak > 2.0  # bond-strength controlled failure: roughly proportional
    curve = weak.responses["force_displacement"]
    assert curve.x_name == "displacement_mm" and len(curve.x) > 20
    assert weak.responses["elastic_slope_N_mm"] > 0
    vtk = (weak.run_dir / "final_spheres.vtk").read_text().splitlines()  # for ParaView
    assert vtk[0].startswith("# vtk DataFile") and vtk[4] == f"POINTS {json.loads((weak.run_dir / 'output.json').read_text())['particles']} double"
    assert 0.9 < weak.responses["quasi_static_ratio"] < 1.11  # default-like speed is quasi-static


def test_yade_round_beam_bends(tmp_path):
    from conftest import BENDING_STUDY, write_study
    folder = write_study(tmp_path / "round", BENDING_STUDY.replace("beam_length_mm = 20.0",
                                                                   'cross_section = "round"\nbeam_length_mm = 20.0'))
    result = run(folder, "bending")
    assert result.ok, result.failure
    assert 0 < result.responses["peak_force_N"]


def _launch_logger(tmp_path: Path) -> tuple[Path, Path]:
    """A launch prefix that records every solver start, then runs the solver."""
    log = tmp_path / "launches.txt"
    script = tmp_path / "count-launch"
    script.write_text(f'#!/bin/sh\necho "$$" >> "{log}"\nexec "$@"\n')
    script.chmod(script.stat().st_mode | stat.S_IEXEC)
    return script, log


def test_cache_second_run_starts_no_solver(repose_study, tmp_path):
    prefix, log = _launch_logger(tmp_path)
    env = {"DEMCAL_LIGGGHTS_PREFIX": str(prefix)}
    first = demcal("run", str(repose_study), "--test", "repose", "--json", env=env, check=True)
    second = demcal("run", str(repose_study), "--test", "repose", "--json", env=env, check=True)
    a, b = json.loads(first.stdout), json.loads(second.stdout)
    assert a["cached"] is False and b["cached"] is True
    assert a["key"] == b["key"] and a["responses"] == b["responses"]
    assert len(log.read_text().split()) == 1  # one solver start for two commands
    third = demcal("run", str(repose_study), "--test", "repose", "--seed", "2", "--json", env=env, check=True)
    assert json.loads(third.stdout)["key"] != a["key"]  # a new seed is a new run
    assert len(log.read_text().split()) == 2


def test_yade_beam_with_shear_bonds_as_stiff_as_normal_ones_is_loaded_not_shattered(bending_study):
    """A step from one bond spring alone let a particle's dozen springs (in shear and rotation) outrun it:
    such a beam shattered before the punch touched it (peaks of 0.01 N). The step now bounds each
    particle's springs; the beam carries load up to its crack."""
    stiff = {"bond_normal_stiffness_N_m3": 2e12, "bond_shear_stiffness_N_m3": 2e12,
             "bond_normal_strength_Pa": 5e6, "bond_shear_strength_Pa": 5e6}
    for seed in (1, 2):
        result = run(bending_study, "bending", stiff, seed=seed, conditions={"tools": "rigid", "beam_length_mm": 24.0,
                                                                           "span_mm": 20.0, "punch_speed_m_s": 0.005})
        assert result.ok, result.failure
        print(f"seed {seed}: peak {result.responses['peak_force_N']:.3f} N at "
              f"{result.responses['displacement_at_peak_mm']:.3f} mm")
        assert result.responses["peak_force_N"] > 1.0
        assert 0.9 < result.responses["quasi_static_ratio"] < 1.11


def test_corrupt_run_directory_is_reported_not_used(bending_study):
    first = run(bending_study, "bending")
    script = first.run_dir / "run.py"
    script.write_text(script.read_text() + "# edited by hand\n")  # the input no longer hashes to the folder name
    again = run(bending_study, "bending")
    assert again.ok and not again.cached
    assert any("corrupt" in w for w in again.warnings)
    assert list(first.run_dir.parent.glob(f"{first.key}.corrupt-*"))


def _override(folder: Path, solver: str, name: str, text: str) -> None:
    target = folder / "templates" / solver
    target.mkdir(parents=True, exist_ok=True)
    (target / name).write_text(text)


def test_failures_are_values(repose_study, bending_study):
    # 1. a deck the solver rejects
    _override(repose_study, "liggghts", "angle_of_repose.j2",
              '{% extends "base.j2" %}{% block procedure %}fix broken all no_such_style 1\n{% endblock %}')
    broken = run(repose_study, "repose")
    assert not broken.ok and broken.failure.reason == Reason.SOLVER_ERROR
    assert broken.failure.message.startswith("ERROR") and broken.failure.log_tail
    assert json.loads((broken.run_dir / "result.json").read_text())["failure"]["code"] == 120

    # 2. a NaN in the output (the script writes one)
    original = (Path(__file__).parents[1] / "src/demcal/templates/yade/three_point_bending.j2").read_text()
    _override(bending_study, "yade", "three_point_bending.j2",
              original.replace("OUTPUT.update(curve)", 'curve["punch_force_N"][3] = float("nan")\nOUTPUT.update(curve)'))
    nan = run(bending_study, "bending")
    assert not nan.ok and nan.failure.reason in (Reason.NON_FINITE_RESPONSE,)
    assert "peak_force_N" in nan.failure.message or "force_displacement" in nan.failure.message

    # 3. a script that crashes
    _override(bending_study, "yade", "three_point_bending.j2",
              '{% extends "base.j2" %}{% block procedure %}raise RuntimeError("specimen exploded")\n{% endblock %}')
    crash = run(bending_study, "bending")
    assert not crash.ok and crash.failure.reason == Reason.SOLVER_ERROR
    assert "specimen exploded" in crash.failure.message


def test_timeout_kills_the_whole_process_tree(repose_study):
    start = time.monotonic()
    result = run(repose_study, "repose", timeout=1.0)
    assert not result.ok and result.failure.reason == Reason.TIMEOUT
    assert time.monotonic() - start < 30
    # no solver of this run left behind
    leftover = subprocess.run(["pgrep", "-f", str(result.run_dir)], capture_output=True, text=True).stdout
    assert leftover.strip() == ""
    ps = subprocess.run(["ps", "-eo", "pid,cwd"], capture_output=True, text=True).stdout
    assert str(result.run_dir) not in ps
    # a failed run is not a cache hit: the next call runs again and remembers the earlier failure
    again = run(repose_study, "repose", timeout=300.0)
    assert again.ok and not again.cached
    assert again.previous_failures and again.previous_failures[0]["reason"] == "timeout"


def test_cli_reports_failure_reason_json(repose_study):
    _override(repose_study, "liggghts", "angle_of_repose.j2",
              '{% extends "base.j2" %}{% block procedure %}fix broken all no_such_style 1\n{% endblock %}')
    result = demcal("run", str(repose_study), "--test", "repose", "--json")
    assert result.returncode == 1
    data = json.loads(result.stdout)
    assert data["ok"] is False and data["reason"] == "solver_error" and data["failure"]["code"] == 120


from conftest import DROP_STUDY as DROP  # noqa: E402


@pytest.mark.parametrize("solver", ["liggghts", "yade"])
def test_drop_reproduces_input_restitution_on_both_solvers(tmp_path, solver):
    from conftest import write_study
    # E 5e7 Pa: contacts short enough (about 0.6 ms) that gravity during them biases e by < 1 %
    folder = write_study(tmp_path / "drop", DROP.replace("5.0e6", "5.0e7").replace('"liggghts"', f'"{solver}"'))
    for restitution in (0.3, 0.5, 0.9):
        result = run(folder, "drop", {"restitution_pw": restitution})
        assert result.ok, result.failure
        for name in ("restitution_velocity", "restitution_height"):
            assert result.responses[name] == pytest.approx(restitution, rel=0.02), (solver, restitution, name)
        assert result.responses["impact_velocity_m_s"] == pytest.approx((2 * 9.81 * 0.05) ** 0.5, rel=2e-3)
        print(f"{solver} drop: input {restitution} -> velocity {result.responses['restitution_velocity']:.4f}, "
              f"height {result.responses['restitution_height']:.4f}")


def test_drop_test_solvers_agree(tmp_path):
    from conftest import write_study
    values = {}
    for solver in ("liggghts", "yade"):
        folder = write_study(tmp_path / solver, DROP.replace('"liggghts"', f'"{solver}"'))
        result = run(folder, "drop", {"restitution_pw": 0.6})
        assert result.ok, result.failure
        values[solver] = result.responses["restitution_velocity"]
    assert values["liggghts"] == pytest.approx(values["yade"], abs=0.01)


@pytest.mark.parametrize("solver", ["liggghts", "yade"])
def test_snapshots_make_a_paraview_time_series_and_leave_the_physics_alone(tmp_path, solver):
    import pyvista as pv

    from conftest import write_study
    plain = write_study(tmp_path / "plain", DROP.replace('"liggghts"', f'"{solver}"'))
    snap = write_study(tmp_path / "snap", DROP.replace('"liggghts"', f'"{solver}"') + "[tests.conditions]\nsnapshots = 500\n")
    a, b = run(plain, "drop", {}), run(snap, "drop", {})
    assert a.ok and b.ok, (a.failure, b.failure)
    assert b.responses["restitution_velocity"] == pytest.approx(a.responses["restitution_velocity"], rel=1e-9)
    assert not (a.run_dir / "snapshots.pvd").exists()
    reader = pv.get_reader(str(b.run_dir / "snapshots.pvd"))
    steps = list(reader.time_values)
    assert len(steps) >= 3 and steps[:2] == [0.0, 500.0], steps
    reader.set_active_time_value(steps[-1])
    assert reader.read()[0].n_points == 1  # the one sphere, read back by ParaView's reader


INCLINE = DROP.replace('name = "drop"\ngeometry = "drop_test"', 'name = "incline"\ngeometry = "inclined_plane"').replace(
    'contact_law = "hertz_mindlin"', 'contact_law = "hertz_mindlin"\neffects = ["rolling_resistance"]')


@pytest.mark.parametrize("friction,rolling", [(0.3, 0.1), (0.5, 0.3)])
def test_liggghts_inclined_plane_onsets_match_atan(tmp_path, friction, rolling):
    import math

    from conftest import write_study
    folder = write_study(tmp_path / "incline", INCLINE)
    result = run(folder, "incline", {"friction_pw": friction, "rolling_friction_pw": rolling})
    assert result.ok, result.failure
    sliding, rolling_onset = result.responses["sliding_onset_angle_deg"], result.responses["rolling_onset_angle_deg"]
    print(f"mu {friction}: sliding {sliding} deg (atan {math.degrees(math.atan(friction)):.2f}); "
          f"mu_r {rolling}: rolling {rolling_onset} deg (atan {math.degrees(math.atan(rolling)):.2f})")
    assert sliding == pytest.approx(math.degrees(math.atan(friction)), abs=1.0)
    assert rolling_onset == pytest.approx(math.degrees(math.atan(rolling)), abs=1.0)


def test_cache_hit_re_extracts_responses(tmp_path):
    """The key names the solver run; responses come from its raw output each time it is reused."""
    from conftest import write_study
    folder = write_study(tmp_path / "drop", DROP)
    first = run(folder, "drop")
    data = json.loads((first.run_dir / "result.json").read_text())
    data["responses"]["restitution_velocity"] = 123.0  # a stale value from an older extractor
    (first.run_dir / "result.json").write_text(json.dumps(data))
    again = run(folder, "drop")
    assert again.cached and again.responses["restitution_velocity"] == pytest.approx(first.responses["restitution_velocity"])


def test_yade_bonds_carry_the_mapped_edem_values(bending_study):
    import math

    from demcal import bonds
    result = run(bending_study, "bending")
    assert result.ok, result.failure
    raw = json.loads((result.run_dir / "output.json").read_text())
    expected = bonds.yade_bond_from_params(result.spec.params)
    assert raw["bond_kn_N_m"] == pytest.approx(expected.kn_N_m, rel=1e-12)
    assert raw["bond_normal_adhesion_N"] == pytest.approx(expected.normal_adhesion_N, rel=1e-12)
    assert expected.kn_N_m == pytest.approx(result.spec.params["bond_normal_stiffness_N_m3"] * math.pi
                                            * result.spec.params["bond_radius_m"] ** 2)


def _compression_study(tmp_path, orientation: str):
    from conftest import BENDING_STUDY, write_study
    text = BENDING_STUDY.split("[[tests]]")[0] + f'''
[[tests]]
name = "compression"
geometry = "uniaxial_compression"
solver = "yade"

[tests.conditions]
orientation = "{orientation}"
diameter_mm = 5.0
length_mm = 10.0
density_scaling = 10.0
spheres_in_cell = 200
max_strain = 0.06

[[tests]]
name = "tension"
geometry = "direct_tension"
solver = "yade"

[tests.conditions]
diameter_mm = 5.0
length_mm = 10.0
density_scaling = 10.0
spheres_in_cell = 200
max_strain = 0.02
'''
    return write_study(tmp_path / orientation, text)


@pytest.mark.parametrize("orientation", ["axial", "radial"])
def test_yade_compression_peak_grows_with_bond_strength(tmp_path, orientation):
    folder = _compression_study(tmp_path, orientation)
    weak = run(folder, "compression", {"bond_normal_strength_Pa": 2e6, "bond_shear_strength_Pa": 2e6})
    strong = run(folder, "compression", {"bond_normal_strength_Pa": 8e6, "bond_shear_strength_Pa": 8e6})
    assert weak.ok and strong.ok, (weak.failure, strong.failure)
    print(f"{orientation} compression: 2e6 Pa -> {weak.responses['peak_force_N']:.3f} N, "
          f"8e6 Pa -> {strong.responses['peak_force_N']:.3f} N")
    assert 0 < weak.responses["peak_force_N"] < strong.responses["peak_force_N"]
    assert weak.responses["bonds_broken_fraction"] > 0
    assert weak.responses["peak_stress_MPa"] > 0 and 0 < weak.responses["strain_at_peak"] < 0.06


def test_yade_compression_packing_depends_on_seed(tmp_path):
    folder = _compression_study(tmp_path, "axial")
    a, b = run(folder, "compression", seed=1), run(folder, "compression", seed=2)
    assert a.ok and b.ok
    assert a.responses["peak_force_N"] != b.responses["peak_force_N"]  # random packings: seed scatter exists


def test_yade_bond_effects_change_what_they_should(tmp_path):
    from conftest import BENDING_STUDY, write_study
    base = write_study(tmp_path / "base", BENDING_STUDY)
    extended = write_study(tmp_path / "ext", BENDING_STUDY.replace(
        'effects = ["bonds"]', 'effects = ["bonds", "bond_moment", "bond_strength_scatter"]'))
    plain = run(base, "bending")
    off = run(extended, "bending", {"bond_rolling_stiffness_ratio": 0.0, "bond_twisting_stiffness_ratio": 0.0,
                                    "bond_strength_cov": 0.0})
    moment = run(extended, "bending", {"bond_rolling_stiffness_ratio": 1.0, "bond_twisting_stiffness_ratio": 1.0,
                                       "bond_strength_cov": 0.0})
    scatter = [run(extended, "bending", {"bond_rolling_stiffness_ratio": 0.0, "bond_twisting_stiffness_ratio": 0.0,
                                         "bond_strength_cov": 0.3}, seed=s) for s in (1, 2)]
    for r in [plain, off, moment, *scatter]:
        assert r.ok, r.failure
    # effects at their "off" values are the model without them, to the bit
    assert off.responses["peak_force_N"] == plain.responses["peak_force_N"]
    # moment transfer stiffens and strengthens the beam
    assert moment.responses["elastic_slope_N_mm"] > 1.2 * plain.responses["elastic_slope_N_mm"]
    assert moment.responses["peak_force_N"] > plain.responses["peak_force_N"]
    # weak spots lower the peak, and the seed now matters
    assert all(s.responses["peak_force_N"] < plain.responses["peak_force_N"] for s in scatter)
    assert scatter[0].responses["peak_force_N"] != scatter[1].responses["peak_force_N"]
    print("bending peak: bonds", plain.responses["peak_force_N"], "moment", moment.responses["peak_force_N"],
          "scatter", [s.responses["peak_force_N"] for s in scatter])


def test_yade_tension_weaker_than_compression_and_grows_with_strength(tmp_path):
    folder = _compression_study(tmp_path, "axial")
    weak = run(folder, "tension", {"bond_normal_strength_Pa": 2e6, "bond_shear_strength_Pa": 2e6})
    strong = run(folder, "tension", {"bond_normal_strength_Pa": 8e6, "bond_shear_strength_Pa": 8e6})
    squeezed = run(folder, "compression", {"bond_normal_strength_Pa": 2e6, "bond_shear_strength_Pa": 2e6})
    for r in (weak, strong, squeezed):
        assert r.ok, r.failure
    print(f"tension 2e6 -> {weak.responses['peak_stress_MPa']:.3f} MPa, 8e6 -> {strong.responses['peak_stress_MPa']:.3f} "
          f"MPa; compression 2e6 -> {squeezed.responses['peak_stress_MPa']:.3f} MPa")
    assert 0 < weak.responses["peak_force_N"] < strong.responses["peak_force_N"]
    assert weak.responses["peak_stress_MPa"] < squeezed.responses["peak_stress_MPa"]
    assert weak.responses["bonds_broken_fraction"] > 0
    assert 0.9 < weak.responses["quasi_static_ratio"] < 1.11


TRIAXIAL = """
[material]
density_kg_m3 = 2650.0
poisson_ratio = 0.3
youngs_modulus_Pa = 5.0e7
particle_radius_m = 0.0008

[model]
contact_law = "hertz_mindlin"
effects = EFFECTS

[parameters]
friction_pp = 0.5
BONDS
[[tests]]
name = "triax"
geometry = "triaxial"
solver = "yade"

[tests.conditions]
width_mm = 8.0
height_mm = 16.0
confining_pressure_kPa = 100.0
max_axial_strain = 0.05
axial_strain_rate_s = 0.2
"""
BOND_PARAMS = """bond_normal_strength_Pa = 2.0e6
bond_shear_strength_Pa = 2.0e6
bond_normal_stiffness_N_m3 = 2.0e10
bond_shear_stiffness_N_m3 = 1.0e10
bond_radius_m = 0.0008
"""


def test_yade_triaxial_peak_rises_with_confinement_and_cement(tmp_path):
    from conftest import write_study
    plain = write_study(tmp_path / "plain", TRIAXIAL.replace("EFFECTS", "[]").replace("BONDS", ""))
    cemented = write_study(tmp_path / "cemented", TRIAXIAL.replace("EFFECTS", '["bonds"]').replace("BONDS", BOND_PARAMS))
    low = run(plain, "triax")
    high = run(plain, "triax", {})  # same spec: a cache hit
    confined = run(plain, "triax", conditions={"confining_pressure_kPa": 300.0}, timeout=600)
    bonded = run(cemented, "triax")
    for r in (low, confined, bonded):
        assert r.ok, r.failure
    assert high.cached
    q_low, q_confined, q_bonded = (r.responses["peak_deviator_kPa"] for r in (low, confined, bonded))
    print(f"triaxial q_peak: 100 kPa {q_low:.1f}, 300 kPa {q_confined:.1f}, cemented {q_bonded:.1f} kPa")
    assert 0 < q_low < q_confined
    assert q_bonded > 2 * q_low
    assert low.responses["failure_stress_kPa"] == pytest.approx(q_low + 100.0)
    assert 0.3 < low.responses["porosity"] < 0.6
    assert 0.9 < low.responses["quasi_static_ratio"] < 1.11


def test_liggghts_size_distribution_puts_several_sizes_in_the_heap(repose_study, tmp_path):
    from conftest import REPOSE_STUDY, write_study

    from demcal.responses.heap import read_dump
    folder = write_study(tmp_path / "sizes", REPOSE_STUDY.replace(
        'effects = ["rolling_resistance"]', 'effects = ["rolling_resistance", "size_distribution"]'))
    one = run(folder, "repose", {"particle_radius_spread": 0.0})
    spread = run(folder, "repose", {"particle_radius_spread": 0.3})
    assert one.ok and spread.ok, (one.failure, spread.failure)
    radii = sorted(set(read_dump(spread.run_dir / "final.dump")[:, 5].round(9)))
    assert len(radii) == 5 and radii[0] == pytest.approx(0.0015 * 0.7) and radii[-1] == pytest.approx(0.0015 * 1.3)
    assert len(set(read_dump(one.run_dir / "final.dump")[:, 5])) == 1
    assert spread.responses["angle_of_repose_deg"] != one.responses["angle_of_repose_deg"]
    assert 10 < spread.responses["angle_of_repose_deg"] < 45


def test_liggghts_funnel_procedure_heap_grows_with_friction(tmp_path):
    from conftest import REPOSE_STUDY, write_study
    folder = write_study(tmp_path / "funnel", REPOSE_STUDY.replace("particle_count = 400\ncylinder_radius_mm = 15.0", """procedure = "funnel"
particle_count = 600
funnel_top_diameter_mm = 70.0
funnel_outlet_diameter_mm = 24.0
funnel_height_mm = 50.0
outlet_height_mm = 30.0"""))  # clear of the heap's top (about 12 mm): an outlet the heap reaches caps the angle
    low = run(folder, "repose", {"friction_pp": 0.2})
    high = run(folder, "repose", {"friction_pp": 0.9})
    assert low.ok and high.ok, (low.failure, high.failure)
    a_low, a_high = low.responses["angle_of_repose_deg"], high.responses["angle_of_repose_deg"]
    print(f"funnel: friction 0.2 -> {a_low:.2f} deg, 0.9 -> {a_high:.2f} deg; retained "
          f"{low.responses['particles_retained']:.0f} / {high.responses['particles_retained']:.0f}")
    assert 5.0 < a_low and a_low + 2.0 < a_high < 45.0
    assert (low.run_dir / "funnel.stl").exists() and (low.run_dir / "baffle.stl").exists()


def test_yade_shear_peak_grows_with_bond_strength_and_exceeds_bending(tmp_path):
    from conftest import BENDING_STUDY, write_study
    text = BENDING_STUDY.split("[[tests]]")[0] + """
[[tests]]
name = "shear"
geometry = "shear"
solver = "yade"

[tests.conditions]
beam_length_mm = 12.0
beam_height_mm = 3.0
punch_speed_m_s = 0.02
density_scaling = 10.0
max_deflection_mm = 1.0
"""
    folder = write_study(tmp_path / "shear", text)
    weak = run(folder, "shear", {"bond_normal_strength_Pa": 5e6, "bond_shear_strength_Pa": 5e6})
    strong = run(folder, "shear", {"bond_normal_strength_Pa": 2e7, "bond_shear_strength_Pa": 2e7})
    assert weak.ok and strong.ok, (weak.failure, strong.failure)
    assert 0 < weak.responses["peak_force_N"] < strong.responses["peak_force_N"]
    assert weak.responses["peak_shear_stress_MPa"] == pytest.approx(
        weak.responses["peak_force_N"] / (2 * 3.14159265 * 0.003**2 / 4) / 1e6, rel=1e-6)
    assert 0.9 < weak.responses["quasi_static_ratio"] < 1.11


def test_yade_rolling_resistance_strengthens_the_triaxial_specimen(tmp_path):
    from conftest import write_study
    plain = write_study(tmp_path / "plain", TRIAXIAL.replace("EFFECTS", "[]").replace("BONDS", ""))
    rolling = write_study(tmp_path / "rolling", TRIAXIAL.replace("EFFECTS", '["rolling_resistance"]').replace(
        "BONDS", "rolling_friction_pp = 0.3\nrolling_friction_pw = 0.0\n"))
    a, b = run(plain, "triax"), run(rolling, "triax")
    assert a.ok and b.ok, (a.failure, b.failure)
    print(f"triaxial q_peak: no rolling resistance {a.responses['peak_deviator_kPa']:.1f} kPa, "
          f"mu_r 0.3 {b.responses['peak_deviator_kPa']:.1f} kPa")
    assert b.responses["peak_deviator_kPa"] > 1.2 * a.responses["peak_deviator_kPa"]


@pytest.mark.parametrize("solver", ["liggghts", "yade"])
def test_drop_onto_a_bed_follows_particle_particle_restitution(tmp_path, solver):
    from conftest import write_study
    text = DROP.replace('"liggghts"', f'"{solver}"') + '\n[tests.conditions]\ntarget = "bed"\n'
    folder = write_study(tmp_path / f"bed-{solver}", text)
    low, high = (run(folder, "drop", {"restitution_pp": e}) for e in (0.3, 0.8))
    assert low.ok and high.ok, (low.failure, high.failure)
    assert low.responses["restitution_velocity"] < high.responses["restitution_velocity"]
    if solver == "yade":  # held bed particle: YADE's damping reproduces the input
        assert low.responses["restitution_velocity"] == pytest.approx(0.3, rel=0.05)


def test_yade_clumps_strengthen_the_triaxial_specimen(tmp_path):
    from conftest import write_study
    plain = write_study(tmp_path / "plain", TRIAXIAL.replace("EFFECTS", "[]").replace("BONDS", ""))
    shaped = write_study(tmp_path / "shaped", TRIAXIAL.replace("EFFECTS", '["particle_shape"]').replace(
        "BONDS", "particle_aspect_ratio = 1.6\n"))
    a, b = run(plain, "triax"), run(shaped, "triax")
    assert a.ok and b.ok, (a.failure, b.failure)
    print(f"triaxial q_peak: spheres {a.responses['peak_deviator_kPa']:.1f}, clumps {b.responses['peak_deviator_kPa']:.1f} kPa")
    assert b.responses["peak_deviator_kPa"] > 1.5 * a.responses["peak_deviator_kPa"]


def test_yade_triaxial_follows_a_sieve_table(tmp_path):
    from conftest import write_study
    text = TRIAXIAL.replace("EFFECTS", '["size_distribution"]').replace("BONDS", "").replace(
        "particle_radius_m = 0.0008\n", "particle_radius_m = 0.0008\n\n[material.sieve]\n"
        "sizes_mm = [1.2, 1.6, 2.0]\npassing_percent = [0.0, 50.0, 100.0]\n")
    folder = write_study(tmp_path / "sieve", text)
    result = run(folder, "triax")
    assert result.ok, result.failure
    lines = (result.run_dir / "final_spheres.vtk").read_text().splitlines()
    start = lines.index("LOOKUP_TABLE default") + 1
    count = int(lines[4].split()[1])
    radii = [float(v) for v in lines[start:start + count]]
    assert 0.6e-3 - 1e-9 <= min(radii) and max(radii) <= 1.0e-3 + 1e-9  # diameters between the sieves
    assert max(radii) / min(radii) > 1.2


def test_yade_cohesion_strengthens_the_triaxial_specimen(tmp_path):
    from conftest import write_study
    plain = write_study(tmp_path / "plain", TRIAXIAL.replace("EFFECTS", "[]").replace("BONDS", ""))
    sticky = write_study(tmp_path / "sticky", TRIAXIAL.replace("EFFECTS", '["cohesion"]').replace("BONDS", ""))
    a = run(plain, "triax")
    off = run(sticky, "triax", {"cohesion_energy_density_J_m3": 0.0})
    on = run(sticky, "triax", {"cohesion_energy_density_J_m3": 2e6})
    assert a.ok and off.ok and on.ok
    assert off.responses["peak_deviator_kPa"] == a.responses["peak_deviator_kPa"]  # off value = no effect
    assert on.responses["peak_deviator_kPa"] > 1.1 * a.responses["peak_deviator_kPa"]


def test_liggghts_repose_angle_rises_with_rolling_friction_and_cohesion(tmp_path):
    from conftest import REPOSE_STUDY, write_study
    # a smoother plate (floor rolling friction 0.1) so that the heap's own rolling resistance shows
    rolling = write_study(tmp_path / "rolling", REPOSE_STUDY.replace(
        "lift_speed_m_s = 0.05", "lift_speed_m_s = 0.05\nfloor_rolling_friction = 0.1"))
    sticky = write_study(tmp_path / "sticky", REPOSE_STUDY.replace(
        'effects = ["rolling_resistance"]', 'effects = ["cohesion"]').replace(
        "rolling_friction_pp = 0.2\nrolling_friction_pw = 0.2\n", "cohesion_energy_density_J_m3 = 0.0\n"))
    angles = {}
    for label, folder, overrides in [("mu_r 0", rolling, {"rolling_friction_pp": 0.0, "rolling_friction_pw": 0.0}),
                                     ("mu_r 0.3", rolling, {"rolling_friction_pp": 0.3, "rolling_friction_pw": 0.3}),
                                     ("k 0", sticky, {"cohesion_energy_density_J_m3": 0.0}),
                                     ("k 1e5", sticky, {"cohesion_energy_density_J_m3": 1e5})]:
        result = run(folder, "repose", {"friction_pp": 0.5, **overrides})
        assert result.ok, (label, result.failure)
        angles[label] = result.responses["angle_of_repose_deg"]
    print("repose angles:", {k: round(v, 2) for k, v in angles.items()})
    assert angles["mu_r 0.3"] > angles["mu_r 0"] + 2.0
    assert angles["k 1e5"] > angles["k 0"] + 2.0


def test_yade_bending_quasi_static_at_the_default_speed(bending_study):
    # the tiny beam at the default punch speed (0.05 m/s) and real density
    result = run(bending_study, "bending", conditions={"punch_speed_m_s": 0.05, "density_scaling": 1.0}, timeout=600)
    assert result.ok, result.failure
    assert result.responses["quasi_static_ratio"] > 0.9


def test_sigterm_stops_the_solver_and_keeps_completed_runs(repose_study):
    import signal
    import sys
    first = demcal("run", str(repose_study), "--test", "repose", "--json", check=True)  # one completed run
    key = json.loads(first.stdout)["key"]
    process = subprocess.Popen([sys.executable, "-m", "demcal.cli", "run", str(repose_study), "--test", "repose",
                                "--seed", "9"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = repose_study / "runs"
    deadline = time.monotonic() + 300  # a wait for a state, not a time limit
    while time.monotonic() < deadline and len([p for p in runs.iterdir() if p.is_dir()]) < 2:
        time.sleep(0.2)
    time.sleep(1.0)  # the solver is running now
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130 and "stopped" in err
    time.sleep(0.5)
    busy = [d for d in runs.iterdir() if d.is_dir() and d.name != key]
    assert len(busy) == 1
    assert (busy[0] / "INCOMPLETE").exists() and not (busy[0] / "result.json").exists()
    for pid in subprocess.run(["pgrep", "-x", "liggghts"], capture_output=True, text=True).stdout.split():
        assert str(busy[0]) not in os.readlink(f"/proc/{pid}/cwd")  # no orphaned solver
    assert (runs / key / "result.json").exists()  # the completed run is untouched
    again = json.loads(demcal("run", str(repose_study), "--test", "repose", "--json", check=True).stdout)
    assert again["cached"] is True


def test_batch_runs_a_table_and_reruns_from_cache(tmp_path):
    import csv

    from conftest import write_study
    folder = write_study(tmp_path / "drop", DROP)
    table = tmp_path / "points.csv"
    table.write_text("restitution_pw,friction_pw\n0.3,0.5\n0.9,0.4\n")
    first = demcal("batch", str(folder), "--table", str(table), "--replicates", "2", check=True)
    # the drop deck has nothing random: a point's second seed renders the same files, so it is the same run
    assert "4 runs (2 cached, 0 failed)" in first.stdout
    rows = list(csv.DictReader(open(folder / "batch" / "points-results.csv")))
    assert [r["row"] for r in rows] == ["1", "1", "2", "2"] and all(r["ok"] == "True" for r in rows)
    assert float(rows[2]["param.restitution_pw"]) == 0.9 and float(rows[2]["param.friction_pw"]) == 0.4
    assert float(rows[0]["param.restitution_pp"]) == 0.5  # missing parameters take the study's values
    assert float(rows[2]["restitution_velocity"]) > float(rows[0]["restitution_velocity"])
    second = demcal("batch", str(folder), "--table", str(table), "--replicates", "2", check=True)
    assert "4 runs (4 cached, 0 failed)" in second.stdout
    got = json.loads(demcal("batch", str(folder), "--table", str(table), "--replicates", "2", "--json",
                            check=True).stdout)
    assert (got["runs"], got["cached"], got["failed"]) == (4, 4, 0)
    assert [r["key"] for r in got["rows"]] == [r["key"] for r in rows]
    # the key render --json announces is the key the run got
    rendered = json.loads(demcal("render", str(folder), "--test", "drop", "--set", "restitution_pw=0.3",
                                 "--set", "friction_pw=0.5", "--json", check=True).stdout)
    assert rendered["key"] == rows[0]["key"] and Path(rendered["files"][0]).is_file()


def test_batch_refuses_a_bad_table_and_runs_nothing(tmp_path):
    from conftest import write_study
    folder = write_study(tmp_path / "drop", DROP)
    table = tmp_path / "points.csv"
    table.write_text("restitution_pww,friction_pw\n0.3,abc\n")
    result = demcal("batch", str(folder), "--table", str(table))
    assert result.returncode == 2
    assert "restitution_pww: not a parameter" in result.stderr and "did you mean 'restitution_pw'" in result.stderr
    assert "line 2, friction_pw" in result.stderr
    assert not (folder / "runs").exists()


def test_yade_bonds_in_parallel_with_the_contacts_stiffen_the_beam_and_keep_its_contacts(bending_study):
    """bond_contacts = "parallel" (EDEM, PFC): the contact springs stay beside the bonds, so the strip is
    stiffer than with the bond springs alone; with a stiffer contact modulus it is stiffer still."""
    replace = run(bending_study, "bending", {"bond_normal_strength_Pa": 1.0e7})
    parallel = run(bending_study, "bending", {"bond_normal_strength_Pa": 1.0e7}, conditions={"bond_contacts": "parallel"})
    assert replace.ok and parallel.ok, (replace.failure, parallel.failure)
    k_replace, k_parallel = (r.responses["elastic_slope_N_mm"] for r in (replace, parallel))
    print(f"bending slope: bonds replace contacts {k_replace:.3g} N/mm, in parallel {k_parallel:.3g} N/mm")
    assert k_parallel > 1.3 * k_replace
    assert 0.9 < parallel.responses["quasi_static_ratio"] < 1.11


def test_liggghts_version_probe_reads_the_version_and_leaves_no_log_behind(tmp_path, monkeypatch):
    from demcal.solvers.liggghts import _version
    monkeypatch.chdir(tmp_path)  # LIGGGHTS writes log.liggghts into the working folder unless told not to
    assert _version.__wrapped__("liggghts").startswith("LIGGGHTS-PUBLIC")
    assert list(tmp_path.iterdir()) == []


def test_yade_rigid_tools_carry_the_load_and_free_the_beam(bending_study):
    """Rigid supports, punch and platens are separate bodies whose forces are read: they must carry the load
    (a tool that never touched the specimen reads zero), balance at the peak, and the beam on rigid bars is
    softer than on the particle supports, which hold two rows of particles and so clamp the beam's ends
    (benchmarks/rigid_tools.py measures the difference on a long beam against beam theory)."""
    particles = run(bending_study, "bending")
    rigid = run(bending_study, "bending", conditions={"tools": "rigid"})
    assert particles.ok and rigid.ok, (particles.failure, rigid.failure)
    print(f"bending slope: particle tools {particles.responses['elastic_slope_N_mm']:.3g} N/mm, "
          f"rigid {rigid.responses['elastic_slope_N_mm']:.3g} N/mm; peak {rigid.responses['peak_force_N']:.3g} N")
    assert rigid.responses["peak_force_N"] > 0.25 * particles.responses["peak_force_N"] > 0
    assert 0.9 <= rigid.responses["quasi_static_ratio"] <= 1.12
    assert rigid.responses["elastic_slope_N_mm"] < particles.responses["elastic_slope_N_mm"]
    assert rigid.responses["bonds_broken_fraction"] > 0  # loaded to failure, not pushed through air


def test_yade_jittered_beam_keeps_every_bond_and_replicates_differ(bending_study):
    """The default beam is a hexagonal packing whose grains are shifted and resized a little per seed: every
    lattice bond must still form (the jitter stays inside the bond range), two seeds must give different
    beams (a perfect lattice gives every seed the same curve), and the beam must still carry the load on
    both kinds of tools."""
    import json
    lattice = run(bending_study, "bending", conditions={"packing_jitter": 0.0})
    one, two = run(bending_study, "bending", seed=1), run(bending_study, "bending", seed=2)
    rigid = run(bending_study, "bending", seed=1, conditions={"tools": "rigid"})
    assert all(r.ok for r in (lattice, one, two, rigid)), [r.failure for r in (lattice, one, two, rigid)]
    bonds = [json.loads((r.run_dir / "output.json").read_text())["bonds_initial"] for r in (lattice, one, rigid)]
    peaks = [r.responses["peak_force_N"] for r in (lattice, one, two, rigid)]
    print(f"bonds lattice/jittered/rigid {bonds}; peaks lattice {peaks[0]:.5g}, seeds 1 and 2 {peaks[1]:.5g} "
          f"{peaks[2]:.5g}, rigid {peaks[3]:.5g} N")
    assert bonds[0] == bonds[1] == bonds[2] > 0
    assert peaks[1] != peaks[2]
    assert 0.5 * peaks[0] < peaks[1] < 2.0 * peaks[0] and peaks[3] > 0.25 * peaks[1]
    assert 0.9 <= rigid.responses["quasi_static_ratio"] <= 1.12
    assert one.responses["bonds_broken_fraction"] > 0 and rigid.responses["bonds_broken_fraction"] > 0


def test_yade_rigid_platens_compress_the_specimen(tmp_path):
    folder = _compression_study(tmp_path, "axial")
    rigid = run(folder, "compression", conditions={"tools": "rigid", "max_strain": 0.1, "plate_speed_m_s": 0.002})
    assert rigid.ok, rigid.failure
    print(f"rigid platens: peak {rigid.responses['peak_force_N']:.3g} N at strain {rigid.responses['strain_at_peak']:.3g}, "
          f"bottom/top {rigid.responses['quasi_static_ratio']:.3f}")
    assert rigid.responses["peak_force_N"] > 5.0  # the tiny specimen carries ~180 N on particle platens
    assert 0.9 <= rigid.responses["quasi_static_ratio"] <= 1.12


def test_direct_tension_refuses_rigid_grips(tmp_path):
    folder = _compression_study(tmp_path, "axial")
    text = (folder / "study.toml").read_text().replace('density_scaling = 10.0\nspheres_in_cell = 200\nmax_strain = 0.02',
                                                       'density_scaling = 10.0\nspheres_in_cell = 200\nmax_strain = 0.02\n'
                                                       'tools = "rigid"')
    (folder / "study.toml").write_text(text)
    out = demcal("validate", str(folder))
    assert out.returncode != 0 and "tools" in out.stdout + out.stderr, out.stdout + out.stderr
