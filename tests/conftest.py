"""Shared fixtures: small valid studies written into tmp folders.

Solver tests run the real LIGGGHTS and YADE on tiny specimens. They never skip: a missing solver is
a broken install (`make test` installs them), so they fail with the install command instead.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

REPOSE_STUDY = """
[study]
name = "tiny-repose"

[material]
density_kg_m3 = 2500.0
poisson_ratio = 0.3
youngs_modulus_Pa = 5.0e6
particle_radius_m = 0.0015

[wall]
density_kg_m3 = 7850.0
poisson_ratio = 0.3
youngs_modulus_Pa = 2.0e11

[model]
contact_law = "hertz_mindlin"
effects = ["rolling_resistance"]

[parameters]
friction_pp = { low = 0.2, high = 0.9 }
friction_pw = 0.5
restitution_pp = 0.5
restitution_pw = 0.5
rolling_friction_pp = 0.2
rolling_friction_pw = 0.2

[[tests]]
name = "repose"
geometry = "angle_of_repose"
solver = "liggghts"
timeout_s = 300

[tests.conditions]
particle_count = 400
cylinder_radius_mm = 15.0
lift_speed_m_s = 0.05

[tests.measurements]
angle_of_repose_deg = { value = 25.0, std = 1.0, n = 5 }
"""

# the tiny bonded strip (1-mm spheres, 20 x 3 x 3 mm): the bending test of several test studies
TINY_STRIP_TEST = """
[[tests]]
name = "bending"
geometry = "three_point_bending"
solver = "yade"
timeout_s = 300

[tests.conditions]
beam_length_mm = 20.0
beam_width_mm = 3.0
beam_height_mm = 3.0
span_mm = 16.0
punch_speed_m_s = 0.02
density_scaling = 10.0
max_deflection_mm = 1.0
"""

BENDING_STUDY = """
[study]
name = "tiny-bending"

[material]
density_kg_m3 = 2200.0
poisson_ratio = 0.26
youngs_modulus_Pa = 1.0e9
particle_radius_m = 0.0005

[model]
contact_law = "cohesive_frictional"
effects = ["bonds"]

[parameters]
friction_pp = 0.5
friction_pw = 0.3
bond_normal_strength_Pa = { low = 5.0e6, high = 2.0e7 }
bond_shear_strength_Pa = 1.0e7
""" + TINY_STRIP_TEST + """
[tests.measurements]
peak_force_N = { value = 4.0, std = 0.5, n = 30 }
"""


DROP_STUDY = """
[material]
density_kg_m3 = 2500.0
poisson_ratio = 0.3
youngs_modulus_Pa = 5.0e6
particle_radius_m = 0.005

[model]
contact_law = "hertz_mindlin"

[[tests]]
name = "drop"
geometry = "drop_test"
solver = "liggghts"
"""


def write_study(folder: Path, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "study.toml").write_text(textwrap.dedent(text))
    return folder


@pytest.fixture
def repose_study(tmp_path) -> Path:
    return write_study(tmp_path / "repose", REPOSE_STUDY)


@pytest.fixture
def bending_study(tmp_path) -> Path:
    return write_study(tmp_path / "bending", BENDING_STUDY)


def demcal(*args: str, env: dict | None = None, check: bool = False) -> subprocess.CompletedProcess:
    """Run the real command line in a fresh process."""
    full_env = {**os.environ, **(env or {})}
    result = subprocess.run([sys.executable, "-m", "demcal.cli", *args], capture_output=True, text=True,
                            env=full_env, timeout=1800)  # a diagnosis on two heaps, beside the rest
    if check and result.returncode != 0:
        raise AssertionError(f"demcal {' '.join(args)} failed ({result.returncode}):\n{result.stderr}")
    return result


@pytest.fixture(scope="session")
def _missing_solvers() -> list[str]:
    from demcal.solvers import SOLVERS
    return [why for a in SOLVERS.values() if (why := a.unavailable())]


@pytest.fixture(autouse=True)
def solvers_installed(request, _missing_solvers):
    """A test that runs a solver fails (never skips) when one is missing: the install step is broken.
    Tests without the `solver` mark run on a machine without the solvers."""
    if request.node.get_closest_marker("solver") and _missing_solvers:
        pytest.fail("solvers missing (run `make test`, which installs them):\n" + "\n".join(_missing_solvers))
