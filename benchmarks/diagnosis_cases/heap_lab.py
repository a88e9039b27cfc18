"""A laboratory's own heap test, independent of demcal: a hand-written LIGGGHTS deck and its own angle fit.

The procedure is the one a laboratory would describe in its methods section, written from scratch (no
demcal template or helper): spheres poured into an open cylinder (an STL of 36 facets) standing on a
rough plate, settled for a fixed time, the cylinder lifted at a constant speed, the heap settled for a
fixed time. What differs from demcal's model on purpose (model-form differences a real laboratory has):
- the plate is a mesh, its roughness a constant-directional-torque rolling friction (`cdt`), where
  demcal uses a primitive plane with the elastic-plastic spring-dashpot (`epsd2`);
- rolling resistance between particles, when the material has it, is `cdt` too (demcal: `epsd2`);
- cohesion, when the material has it, is `sjkr2` (demcal: `sjkr`);
- a size spread, when the material has one, is three classes of equal mass (demcal: five classes of
  equal number);
- the time step a fraction of the Rayleigh time (`--dt-fraction`; the cases: 15 %, their studies 20 %),
  fixed settling times (demcal: until at rest);
- the angle: photographs from three directions 60 degrees apart, the silhouette in columns one
  particle diameter wide, a line through each flank between 20 % and 80 % of the apex height, the
  mean of the six flanks (demcal: two directions 90 degrees apart, its own silhouette sampling,
  15-85 % of the height).

    python3 heap_lab.py --cylinder-radius-mm 10 --particles 200 --friction-pp 0.5 --seed 3 --work DIR

prints one JSON line: {"angle_of_repose_deg": ..., "heap_height_mm": ..., "particles": ...}.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from labkit import DENSITY, POISSON, PREAMBLE, RESTITUTION, WALL_YOUNG_PA, YOUNG_PA, material_arguments, run_liggghts

FLOOR_ROLLING = 0.3


def _primes_after(n: int, count: int) -> list[int]:
    out = []
    while len(out) < count:
        n += 1
        if all(n % d for d in range(2, int(math.isqrt(n)) + 1)):
            out.append(n)
    return out


def _stl(name: str, triangles) -> str:
    lines = [f"solid {name}"]
    for a, b, c in triangles:
        u, v = np.subtract(b, a), np.subtract(c, a)
        nrm = np.cross(u, v)
        nrm = nrm / (np.linalg.norm(nrm) or 1.0)
        lines += [f"facet normal {nrm[0]:.6e} {nrm[1]:.6e} {nrm[2]:.6e}", "outer loop"]
        lines += [f"vertex {p[0]:.6e} {p[1]:.6e} {p[2]:.6e}" for p in (a, b, c)]
        lines += ["endloop", "endfacet"]
    return "\n".join(lines + [f"endsolid {name}"]) + "\n"


def cylinder(radius: float, height: float, segments: int = 36) -> str:
    tris = []
    rows = max(1, math.ceil(height / (2 * math.pi * radius / segments)))
    for j in range(rows):
        z0, z1 = height * j / rows, height * (j + 1) / rows
        for i in range(segments):
            a0, a1 = 2 * math.pi * i / segments, 2 * math.pi * (i + 1) / segments
            p = [(radius * math.cos(a0), radius * math.sin(a0), z0), (radius * math.cos(a1), radius * math.sin(a1), z0),
                 (radius * math.cos(a1), radius * math.sin(a1), z1), (radius * math.cos(a0), radius * math.sin(a0), z1)]
            tris += [(p[0], p[1], p[2]), (p[0], p[2], p[3])]
    return _stl("cylinder", tris)


def plate(half: float) -> str:
    c = [(-half, -half, 0.0), (half, -half, 0.0), (half, half, 0.0), (-half, half, 0.0)]
    return _stl("plate", [(c[0], c[1], c[2]), (c[0], c[2], c[3])])


def deck(a: argparse.Namespace) -> tuple[str, dict[str, str]]:
    r = a.radius_mm * 1e-3
    cyl_r = a.cylinder_radius_mm * 1e-3
    fill_r = cyl_r - 1.2 * r
    solid = a.particles * 4 / 3 * math.pi * r**3
    fill_h = solid / (0.25 * math.pi * fill_r**2)
    cyl_h = 1.15 * fill_h + 4 * r
    lift = 1.4 * solid / (0.55 * math.pi * fill_r**2) + 5 * r
    heap_r = (3 * solid / 0.6 / (math.pi * math.tan(math.radians(12)))) ** (1 / 3)
    half = max(1.4 * heap_r, 2.2 * cyl_r) + 5 * r
    shear = YOUNG_PA / (2 * (1 + POISSON))
    rayleigh = math.pi * r * math.sqrt(DENSITY / shear) / (0.1631 * POISSON + 0.8766)
    dt = a.dt_fraction * rayleigh
    s1, s2, s3 = _primes_after(20011 + 7919 * a.seed, 3)
    rolling = a.rolling_pp > 0 or a.rolling_pw > 0
    mur = [a.rolling_pp, a.rolling_pw, FLOOR_ROLLING, a.rolling_pw, a.rolling_pw, a.rolling_pw, FLOOR_ROLLING,
           a.rolling_pw, a.rolling_pw]
    mu = [a.friction_pp, a.friction_pw, a.friction_pw] + [a.friction_pw] * 6
    coh = [a.cohesion_J_m3] + [0.0] * 8
    pair = "pair_style gran model hertz tangential history"
    if a.cohesion_J_m3 > 0:
        pair += " cohesion sjkr2"
    if rolling:
        pair += " rolling_friction cdt"
    # a size spread: three classes of equal mass, r (1 - spread), r, r (1 + spread)
    radii = [r] if a.size_spread <= 0 else [r * (1 - a.size_spread), r, r * (1 + a.size_spread)]
    primes = _primes_after(30011 + 7919 * a.seed, len(radii))
    templates = "\n".join(f"fix t{i} all particletemplate/sphere {p} atom_type 1 density constant {DENSITY} "
                          f"radius constant {ri}" for i, (p, ri) in enumerate(zip(primes, radii)))
    templates += f"\nfix d all particledistribution/discrete {s2} {len(radii)} " + " ".join(
        f"t{i} {1 / len(radii)}" for i in range(len(radii)))
    steps = lambda seconds: int(math.ceil(seconds / dt))  # noqa: E731
    text = f"""# laboratory heap: lifting cylinder R {a.cylinder_radius_mm} mm, {a.particles} spheres
{PREAMBLE}
region box block {-half} {half} {-half} {half} {-3 * r} {cyl_h + lift + 6 * r} units box
create_box 3 box
neighbor {0.6 * r} bin
neigh_modify delay 0
hard_particles yes
fix p1 all property/global youngsModulus peratomtype {YOUNG_PA} {WALL_YOUNG_PA} {WALL_YOUNG_PA}
fix p2 all property/global poissonsRatio peratomtype {POISSON} {POISSON} {POISSON}
fix p3 all property/global coefficientRestitution peratomtypepair 3 {' '.join([str(RESTITUTION)] * 9)}
fix p4 all property/global coefficientFriction peratomtypepair 3 {' '.join(map(str, mu))}
fix p5 all property/global coefficientRollingFriction peratomtypepair 3 {' '.join(map(str, mur))}
fix p6 all property/global cohesionEnergyDensity peratomtypepair 3 {' '.join(map(str, coh))}
{pair}
pair_coeff * *
timestep {dt}
fix g all gravity 9.81 vector 0 0 -1
fix plate all mesh/surface file plate.stl type 3
fix cyl all mesh/surface file cylinder.stl type 2
fix walls all wall/gran model hertz tangential history rolling_friction {a.plate_rolling_model} mesh n_meshes 2 meshes plate cyl
{templates}
region fill cylinder z 0 0 {fill_r} {1.1 * r} {fill_h + 1.1 * r} units box
fix ins all insert/pack seed {s3} distributiontemplate d insert_every once overlapcheck yes all_in yes particles_in_region {a.particles} region fill
fix nve all nve/sphere
thermo_style custom step atoms ke
thermo 5000
thermo_modify lost ignore norm no
run 1
unfix ins
run {steps(0.4)}
fix up all move/mesh mesh cyl linear 0 0 {a.lift_speed_m_s}
run {steps(lift / a.lift_speed_m_s)}
unfix up
run {steps(a.settle_s)}
dump out all custom 1 heap.dump id type x y z radius
run 0
"""
    return text, {"cylinder.stl": cylinder(cyl_r, cyl_h), "plate.stl": plate(half)}


def silhouette_angle(xyzr: np.ndarray, radius: float, views: int = 3) -> tuple[float, float]:
    """The laboratory's rule, as from photographs: the heap seen from `views` directions 180/views
    degrees apart; in each picture the silhouette (the highest particle top in columns one diameter
    wide) and a straight line through each flank where the silhouette is between 20 % and 80 % of the
    apex height. The angle is the mean over all flanks. Returns (angle deg, apex height m)."""
    top = xyzr[:, 2] + xyzr[:, 3]
    apex = float(top.max())
    width = 2 * radius
    angles = []
    for k in range(views):
        phi = math.pi * k / views
        u = xyzr[:, 0] * math.cos(phi) + xyzr[:, 1] * math.sin(phi)
        cols = np.floor((u - u.min()) / width).astype(int)
        centres = np.array([u.min() + (c + 0.5) * width for c in range(cols.max() + 1)])
        heights = np.array([top[cols == c].max() if np.any(cols == c) else 0.0 for c in range(cols.max() + 1)])
        peak = int(np.argmax(heights))
        for side in (slice(0, peak + 1), slice(peak, None)):
            c, h = centres[side], heights[side]
            band = (h >= 0.2 * apex) & (h <= 0.8 * apex)
            if band.sum() >= 2:
                angles.append(abs(math.degrees(math.atan(np.polyfit(c[band], h[band], 1)[0]))))
    return (float(np.mean(angles)) if angles else math.nan), apex


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cylinder-radius-mm", type=float, required=True)
    p.add_argument("--particles", type=int, required=True)
    p.add_argument("--rolling-pp", type=float, default=0.0)
    p.add_argument("--rolling-pw", type=float, default=0.0)
    p.add_argument("--cohesion-J-m3", type=float, default=0.0)
    p.add_argument("--size-spread", type=float, default=0.0, help="relative: three classes r(1-s), r, r(1+s)")
    p.add_argument("--lift-speed-m-s", type=float, default=0.05)
    p.add_argument("--dt-fraction", type=float, default=0.08, help="time step, fraction of the Rayleigh time")
    p.add_argument("--settle-s", type=float, default=1.0)
    p.add_argument("--plate-rolling-model", default="cdt", choices=("cdt", "epsd2"))
    material_arguments(p, 1.5)
    a = p.parse_args()
    text, files = deck(a)
    run_liggghts(a.work, "in.heap", text, files)
    rows = []
    lines = (a.work / "heap.dump").read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("ITEM: ATOMS")) + 1
    for line in lines[start:]:
        f = line.split()
        if f[1] == "1":
            rows.append([float(v) for v in f[2:6]])
    xyzr = np.array(rows)
    xyzr = xyzr[xyzr[:, 2] > -a.radius_mm * 1e-3]  # particles that fell off the plate are not in the heap
    angle, apex = silhouette_angle(xyzr, a.radius_mm * 1e-3)
    print(json.dumps({"angle_of_repose_deg": angle, "heap_height_mm": apex * 1e3, "particles": len(xyzr)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
