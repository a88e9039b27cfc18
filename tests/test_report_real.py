"""`demcal report` on a study that really ran (LIGGGHTS and YADE, tiny specimens): the DoE chain on two drop
tests (plate: restitution_pw, bed: restitution_pp), with a bending strip (and its measured curve) and a triaxial specimen as tests outside the
calibration; and a heap study that was never calibrated. The page is opened in headless Chromium: every figure must load, and the 3-D
renders must not be blank."""
from __future__ import annotations

import json

import numpy as np
import pytest

from browser import look_at, non_background_fraction
from conftest import TINY_STRIP_TEST, demcal, write_study

STUDY = """
[study]
name = "report-demo"
description = "drop tests on a plate and on a bed calibrated by the DoE chain; bending and triaxial compared"

[material]
density_kg_m3 = 2200.0
poisson_ratio = 0.26
youngs_modulus_Pa = 5.0e7
particle_radius_m = 0.0005

[model]
contact_law = "hertz_mindlin"
effects = ["bonds"]

[parameters]
restitution_pw = { low = 0.2, high = 0.6 }
restitution_pp = { low = 0.2, high = 0.6 }
friction_pw = { low = 0.2, high = 0.5 }
bond_normal_strength_Pa = 1.0e7
friction_pp = 0.5
bond_shear_strength_Pa = 1.0e7
bond_normal_stiffness_N_m3 = 2.0e11
bond_shear_stiffness_N_m3 = 1.0e11
bond_radius_m = 0.0005

[[tests]]
name = "drop"
geometry = "drop_test"
solver = "liggghts"
timeout_s = 300

[tests.conditions]
drop_height_mm = 10.0
steps_per_contact = 50

[tests.measurements]
restitution_velocity = { value = 0.40, std = 0.01, n = 10 }

[[tests]]
name = "bed"
geometry = "drop_test"
solver = "liggghts"
timeout_s = 300

[tests.conditions]
target = "bed"
drop_height_mm = 10.0
steps_per_contact = 50

[tests.measurements]
restitution_velocity = { value = 0.30, std = 0.02, n = 10 }
""" + TINY_STRIP_TEST + """
[tests.measurements]
peak_force_N = { value = 6.0, std = 0.5, n = 30 }
force_displacement = { file = "bending_curve.csv", x = "displacement_mm", y = "force_N", std = 0.5 }

[[tests]]
name = "triax"
geometry = "triaxial"
solver = "yade"
timeout_s = 300

[tests.conditions]
width_mm = 5.0
height_mm = 10.0
confining_pressure_kPa = 100.0
max_axial_strain = 0.05

[tests.measurements]
peak_deviator_kPa = { value = 300.0, std = 30.0, n = 3 }

[calibration]
targets = ["drop.restitution_velocity", "bed.restitution_velocity"]
verify_replicates = 2

[calibration.screening]
design = "plackett_burman"
runs = 8
centre = 1
alpha = 0.1

[calibration.ascent]
step = 0.5
max_steps = 3

[calibration.rsm]
design = "central_composite"
face = "face_centred"
centre = 1
alpha = 0.05
"""


@pytest.mark.solver
@pytest.mark.browser
@pytest.mark.slow
def test_report_of_a_doe_calibration_shows_every_figure_in_a_browser(tmp_path):
    study = write_study(tmp_path / "report-demo", STUDY)
    x = np.linspace(0.0, 1.0, 21)
    (study / "bending_curve.csv").write_text("displacement_mm,force_N\n" + "\n".join(
        f"{a:.3f},{6.0 * min(a / 0.4, 1.0) * (1.0 if a <= 0.4 else max(0.2, 1 - (a - 0.4))):.3f}" for a in x))
    demcal("calibrate", str(study), "--quiet", check=True)
    out = json.loads(demcal("report", str(study), "--json", "--quiet", check=True).stdout)
    figures = set(out["figures"])
    expected = {"zscores", "parity", "curve_bending_force_displacement", "pareto_drop_restitution_velocity",
                "ascent_path", "render_bending_v1", "render_triax_v1"}
    assert expected <= figures, sorted(figures)
    assert "rsm_drop_restitution_velocity_restitution_pw_restitution_pp" in figures, sorted(figures)
    assert {"render_bending_v1.vtp", "render_triax_v1.vtp"} <= set(out["vtk"])
    assert {"comparison_v1", "verification", "anova_screen_drop_restitution_velocity"} <= set(out["tables"])
    folder = study / "report"
    anova = (folder / "anova_rsm_drop_restitution_velocity.md").read_text()
    assert "Sum of Squares" in anova and "Cor Total" in anova and "Mean Square" in anova
    page = (folder / "report.html").read_text()
    assert "http://" not in page and "https://" not in page and "<link" not in page  # opens offline
    for name in ("render_bending_v1", "render_triax_v1"):
        assert non_background_fraction(folder / f"{name}.png") > 0.02, f"{name} looks blank"
    import pyvista as pv
    triax = pv.read(folder / "render_triax_v1.vtp")
    assert "displacement (mm)" in triax.point_data and np.max(triax.point_data["displacement (mm)"]) > 0
    bending = pv.read(folder / "render_bending_v1.vtp")
    assert "bonds broken" in bending.point_data

    seen = look_at(folder / "report.html", tmp_path / "report-demo.png")
    assert seen["total"] == len(out["figures"]), seen
    assert seen["loaded"] == seen["total"], seen
    assert non_background_fraction(seen["screenshot"]) > 0.05
    print(f"report: {len(figures)} figures, {seen['loaded']} loaded in Chromium; screenshot {seen['screenshot']}")

    again = json.loads(demcal("report", str(study), "--json", "--quiet", check=True).stdout)
    assert again["solver_runs"] == 0  # a second report only reads the store
    assert set(again["figures"]) == figures


@pytest.mark.solver
@pytest.mark.browser
def test_report_of_an_uncalibrated_heap_compares_it_and_renders_the_heap(tmp_path):
    from conftest import REPOSE_STUDY
    study = write_study(tmp_path / "heap", REPOSE_STUDY)
    out = json.loads(demcal("report", str(study), "--json", "--quiet", check=True).stdout)
    assert out["solver_runs"] == 3  # the comparison: three seeds at the range centres
    # the heap profile is drawn although the study measured only the angle: every curve a test gives
    assert {"zscores", "parity", "render_repose_v1", "curve_repose_surface_profile"} <= set(out["figures"]), \
        out["figures"]
    folder = study / "report"
    assert non_background_fraction(folder / "render_repose_v1.png") > 0.02
    import pyvista as pv
    heap = pv.read(folder / "render_repose_v1.vtp")
    assert heap.n_points > 350 and np.ptp(heap.point_data["height (mm)"]) > 3
    seen = look_at(folder / "report.html", tmp_path / "report-heap.png", height_px=4000)
    assert seen["loaded"] == seen["total"] == len(out["figures"]), seen

    again = json.loads(demcal("report", str(study), "--json", "--quiet", check=True).stdout)
    assert again["solver_runs"] == 0 and again["notes"] == [], again
    # --no-runs runs nothing, and the heap's render comes from the comparison's runs in the store
    stored = json.loads(demcal("report", str(study), "--no-runs", "--json", "--quiet", check=True).stdout)
    assert stored["solver_runs"] == 0 and set(stored["figures"]) == set(out["figures"]), stored
    page = (folder / "report.html").read_text()
    assert "by demcal" in page and "liggghts LIGGGHTS" in page and "the study is not in a git repository" in page
    # an edited test makes other runs: the comparison on disk no longer holds and is made again
    toml = study / "study.toml"
    toml.write_text(toml.read_text().replace("lift_speed_m_s = 0.05", "lift_speed_m_s = 0.08"))
    edited = json.loads(demcal("report", str(study), "--json", "--quiet", check=True).stdout)
    assert edited["solver_runs"] == 3 and "runs changed" in " ".join(edited["notes"]), edited
    comparison = json.loads((study / "diagnosis" / "compare.json").read_text())
    from demcal.runs.store import Store
    angles = [Store(study / "runs").load(key).responses["angle_of_repose_deg"] for key in comparison["run_keys"]]
    assert all(Store(study / "runs").load(key).spec.conds["lift_speed_m_s"] == 0.08 for key in comparison["run_keys"])
    assert comparison["elements"][0]["simulated"] == pytest.approx(np.mean(angles))
    assert "made again" in (folder / "report.html").read_text()


def test_report_without_runs_reads_only_what_is_on_disk(tmp_path):
    study = write_study(tmp_path / "fresh", STUDY.replace(
        'force_displacement = { file = "bending_curve.csv", x = "displacement_mm", y = "force_N", std = 0.5 }\n', ""))
    out = json.loads(demcal("report", str(study), "--no-runs", "--json", check=True).stdout)
    assert out["solver_runs"] == 0 and out["figures"] == [] and not (study / "runs").exists()
    assert "No comparison yet" in (study / "report" / "report.html").read_text()
