"""A laboratory's own drop test, independent of demcal: a hand-written LIGGGHTS deck and its own reading
of the rebound.

The procedure a laboratory would describe: one grain of the powder released from rest above a steel plate
(a mesh of the walls' material), filmed at --fps frames per second; the restitution is the square root of
the rebound apex over the release height, both read from the frames (the grain's bottom above the plate).
The release height scatters between drops by --release-sd-mm (the hand that lets go; seeded); the time
step resolves the impact by --steps-per-impact steps of its Hertz duration. What differs
from demcal's drop test on purpose: the plate is a mesh (demcal: a plane wall), the heights are read from
frames at a camera's rate (demcal: every step, and the restitution also from velocities), the release
height scatters.

    python3 drop_lab.py --drop-height-mm 50 --seed 3 --work DIR

prints one JSON line: {"restitution_height": ..., "release_height_mm": ...}.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from labkit import (DENSITY, POISSON, PREAMBLE, WALL_YOUNG_PA, YOUNG_PA, flat_plate, grain_and_wall,
                    material_arguments, run_liggghts)


def deck(a: argparse.Namespace) -> tuple[str, dict[str, str], float, float]:
    r = a.radius_mm * 1e-3
    rng = np.random.default_rng(a.seed)
    h0 = max(1e-3, a.drop_height_mm * 1e-3 + float(rng.normal(0.0, a.release_sd_mm * 1e-3)))
    # the impact resolved by --steps-per-impact steps of its Hertz duration (a grain on a rigid plate): a
    # time step of the heaps' Rayleigh fraction takes a dozen, and the rebound then depends on the step
    # at which the contact begins
    mass = DENSITY * 4.0 / 3.0 * math.pi * r**3
    e_star = 1.0 / ((1 - POISSON**2) / YOUNG_PA + (1 - POISSON**2) / WALL_YOUNG_PA)
    impact = 2.868 * (mass**2 / (r * e_star**2 * math.sqrt(2 * 9.81 * h0))) ** 0.2
    dt = impact / a.steps_per_impact
    frame = max(1, int(round(1.0 / a.fps / dt)))
    fall = math.sqrt(2 * h0 / 9.81)
    steps = int(math.ceil(3.2 * fall / dt))  # the fall, the rebound to its apex and back down
    text = f"""# laboratory drop test: one grain released {h0 * 1e3:.3f} mm above a steel plate
{PREAMBLE}
region box block {-20 * r} {20 * r} {-20 * r} {20 * r} {-2 * r} {h0 + 4 * r} units box
create_box 2 box
neighbor {0.5 * r} bin
neigh_modify delay 0
hard_particles yes
{grain_and_wall(a.friction_pp, a.friction_pw)}
pair_style gran model hertz tangential history
pair_coeff * *
timestep {dt}
fix g all gravity 9.81 vector 0 0 -1
fix plate all mesh/surface file plate.stl type 2
fix walls all wall/gran model hertz tangential history mesh n_meshes 1 meshes plate
create_atoms 1 single {3 * r} {-3 * r} {h0 + r} units box
set atom 1 diameter {2 * r} density {DENSITY}
fix nve all nve/sphere
variable z equal z[1]
variable t equal step*dt
fix rec all print {frame} "FRAME ${{t}} ${{z}}" screen no file frames.txt
thermo 100000
run {steps}
"""
    # released off the diagonal edge between the plate's two facets, where a grain would touch both
    return text, {"plate.stl": flat_plate("plate", 10 * r, 10 * r)}, h0, r


def restitution(z: np.ndarray, h0: float, r: float) -> float:
    """sqrt(apex / release) from the frames: the apex is the highest frame after the grain first came
    down to the plate (the first frame after which it rises), heights of the grain's bottom above the plate."""
    rising = np.flatnonzero(np.diff(z) > 0)
    if not rising.size:
        return math.nan
    low = int(rising[0])
    apex = float(np.max(z[low:])) - r
    return math.sqrt(max(apex, 0.0) / h0)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--drop-height-mm", type=float, default=50.0)
    p.add_argument("--release-sd-mm", type=float, default=0.5)
    p.add_argument("--fps", type=float, default=1000.0)
    p.add_argument("--steps-per-impact", type=int, default=200, help="time steps over the impact's duration")
    material_arguments(p, 2.0, ("--cohesion-J-m3", "--rolling-pp", "--rolling-pw", "--lift-speed-m-s", "--size-spread",
                                "--dt-fraction"))  # no part in one grain's drop
    a = p.parse_args()
    text, files, h0, r = deck(a)
    run_liggghts(a.work, "in.drop", text, files)
    z = np.array([float(line.split()[2]) for line in (a.work / "frames.txt").read_text().splitlines()
                  if line.startswith("FRAME")])
    print(json.dumps({"restitution_height": restitution(z, h0, r), "release_height_mm": h0 * 1e3}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
