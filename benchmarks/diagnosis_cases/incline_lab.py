"""A laboratory's own tilting-table test, independent of demcal: a hand-written LIGGGHTS deck and its own
onset rule.

The procedure a laboratory would describe: a plate (a mesh of the material's wall) carries one sphere
and a rigid sled of three spheres in a triangle (it cannot roll); after settling, the table itself is
turned about a horizontal axis through the bodies at a constant rate. The bodies' positions are
recorded every `--record-deg` of tilt; the onset of each is the tilt at which it has moved more than
one particle radius along the table since the tilt began. What differs from demcal's inclined plane on
purpose: the table turns (demcal tilts gravity in steps and holds each), the plate's rolling friction is
`cdt` (demcal: `epsd2`), the sled is a triangle of three (demcal: a 2x2 clump), and the onset rule is a
displacement only (demcal: a speed or a displacement, at two consecutive tilts).

    python3 incline_lab.py --friction-pw 0.5 --rolling-pw 0.1 --seed 3 --work DIR

prints one JSON line: {"sliding_onset_angle_deg": ..., "rolling_onset_angle_deg": ...}.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from labkit import (DENSITY, POISSON, PREAMBLE, YOUNG_PA, flat_plate, grain_and_wall,
                    material_arguments, run_liggghts)


def deck(a: argparse.Namespace) -> tuple[str, dict[str, str], float]:
    r = a.radius_mm * 1e-3
    shear = YOUNG_PA / (2 * (1 + POISSON))
    rayleigh = math.pi * r * math.sqrt(DENSITY / shear) / (0.1631 * POISSON + 0.8766)
    dt = a.dt_fraction * rayleigh
    rate = math.radians(a.tilt_rate_deg_s)
    period = 2 * math.pi / rate
    record = max(1, int(round(math.radians(a.record_deg) / rate / dt)))
    tilt_steps = int(math.ceil(math.radians(a.max_angle_deg) / rate / dt))
    # the bodies start a little off the axis (the table's own placement, varied by the seed)
    rng = np.random.default_rng(a.seed)
    x0 = float(rng.uniform(-2, 2)) * r
    half_x, half_y = 150 * r, 12 * r
    s = r * 2 / math.sqrt(3)  # three touching spheres: centres on a circle of radius 2r/sqrt(3)
    sled = " ".join(f"{s * math.cos(t):.6e} {s * math.sin(t):.6e} 0.0 {r}" for t in (0.5 * math.pi, 7 / 6 * math.pi,
                                                                                        11 / 6 * math.pi))
    rolling = " rolling_friction cdt" if a.rolling_pw > 0 else ""
    text = f"""# laboratory tilting table: one sphere and a three-sphere sled, the table turned at {a.tilt_rate_deg_s} deg/s
{PREAMBLE}
region box block {-half_x} {half_x} {-half_y} {half_y} {-half_x} {half_x} units box
create_box 2 box
neighbor {0.5 * r} bin
neigh_modify delay 0
hard_particles yes
{grain_and_wall(a.friction_pp, a.friction_pw)}
fix p5 all property/global coefficientRollingFriction peratomtypepair 2 0.0 {a.rolling_pw} {a.rolling_pw} {a.rolling_pw}
pair_style gran model hertz tangential history{rolling}
pair_coeff * *
timestep {dt}
fix g all gravity 9.81 vector 0 0 -1
fix table all mesh/surface file table.stl type 2
fix walls all wall/gran model hertz tangential history{rolling} mesh n_meshes 1 meshes table
create_atoms 1 single {x0} {-5 * r} {1.02 * r} units box
set atom 1 diameter {2 * r} density {DENSITY}
group ball id 1
fix sledt all particletemplate/multisphere 15485863 atom_type 1 density constant {DENSITY} nspheres 3 ntry 100000 spheres {sled} type 1
fix sledd all particledistribution/discrete 32452843 1 sledt 1.0
fix ms all multisphere allow_group_and_set yes
region sledr block {x0 - 2.5 * r} {x0 + 2.5 * r} {5 * r - 2.5 * r} {5 * r + 2.5 * r} {1.05 * r} {1.3 * r} units box
fix ins all insert/pack seed 49979687 distributiontemplate sledd insert_every once overlapcheck yes orientation template all_in no particles_in_region 1 region sledr
fix nve ball nve/sphere
run 1
unfix ins
group sled subtract all ball
thermo 100000
thermo_modify lost ignore norm no
run {int(math.ceil(a.settle_s / dt))}
variable bx equal xcm(ball,x)
variable bz equal xcm(ball,z)
variable sx equal xcm(sled,x)
variable sz equal xcm(sled,z)
variable t equal step*dt
fix rec all print {record} "TABLE ${{t}} ${{bx}} ${{bz}} ${{sx}} ${{sz}}" screen no file table.txt
fix turn all move/mesh mesh table rotate origin 0 0 0 axis 0 1 0 period {period}
run {tilt_steps}
"""
    return text, {"table.stl": flat_plate("table", half_x, half_y)}, rate


def onsets(rows: np.ndarray, rate: float, radius: float) -> tuple[float, float]:
    """The tilt (deg) at which each body has moved more than one radius along the table since the tilt
    began: (sliding: the sled, rolling: the sphere)."""
    angle = rate * (rows[:, 0] - rows[0, 0])
    out = []
    for x, z in ((rows[:, 1], rows[:, 2]), (rows[:, 3], rows[:, 4])):
        # the table turns about +y (its +x edge goes down): a point's x along the table is x cos - z sin
        along = x * np.cos(angle) - z * np.sin(angle)
        moved = np.abs(along - along[0]) > radius
        out.append(float(np.degrees(angle[np.argmax(moved)])) if moved.any() else math.nan)
    return out[1], out[0]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rolling-pw", type=float, default=0.0)
    p.add_argument("--tilt-rate-deg-s", type=float, default=3.0)
    p.add_argument("--record-deg", type=float, default=0.05)
    p.add_argument("--max-angle-deg", type=float, default=36.0)
    p.add_argument("--settle-s", type=float, default=0.3)
    p.add_argument("--dt-fraction", type=float, default=0.15, help="time step, fraction of the Rayleigh time")
    # the heap's material arguments are accepted and have no part in this test
    material_arguments(p, 2.0, ("--rolling-pp", "--cohesion-J-m3", "--size-spread", "--lift-speed-m-s"))
    a = p.parse_args()
    text, files, rate = deck(a)
    run_liggghts(a.work, "in.table", text, files)
    rows = np.array([[float(v) for v in line.split()[1:]] for line in (a.work / "table.txt").read_text().splitlines()
                     if line.startswith("TABLE")])
    sliding, rolling = onsets(rows, rate, a.radius_mm * 1e-3)
    print(json.dumps({"sliding_onset_angle_deg": sliding, "rolling_onset_angle_deg": rolling}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
