"""A laboratory's own tests of a cemented material, independent of demcal: a hand-written YADE script
and its own curve processing.

The procedure is the one a laboratory would describe in its methods section, written from scratch (no
demcal template or helper). Two tests of one material:
- three-point bending of a beam (--test bending): steel supports and a steel punch (rigid boxes 2 mm
  wide, each set onto the grains it meets, the punch moved kinematically), the force read from the punch;
- unconfined compression of a cylinder standing on its end (--test compression): steel platens, the
  specimen's ends trimmed flat (grains reaching beyond one radius of the end planes removed), the
  force read from the top platen.
What differs from demcal's model on purpose (model-form differences a real laboratory has):
- the packing: hexagonal, every grain shifted and resized by up to --jitter of its radius (seeded;
  demcal: an exact hexagonal beam, a random dense cylinder);
- bonds are YADE's native cohesion: strength as a stress times the smaller radius squared, stiffness
  from the material's modulus (kn = E R); demcal uses EDEM BondingV2's disk area and stiffness per area;
- bonds form between grains closer than 1.1 radii sums (demcal: 1.05 in bending, 1.2 in compression);
- a strength scatter, when the material has one, is log-normal (demcal: Weibull);
- the curve: a 5-point running median, the stiffness a straight line through the rising branch
  between 20 % and 60 % of the peak (demcal: 10-50 %), the peak the highest smoothed force.

    python3 bonded_lab.py --test bending --cohesion-Pa 1e7 --seed 3 --work DIR

prints one JSON line: {"peak_force_N": ..., "elastic_slope_N_mm": ..., "particles": ...}.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

SCRIPT = r'''
import json, math, random
import yade
from yade import *
from yade import pack, utils
from yade.minieigenHP import Vector3
A = json.loads(open("lab_args.json").read())
random.seed(A["seed"])
R = A["radius_mm"] * 1e-3
O.materials.append(CohFrictMat(young=A["young_Pa"], poisson=A["stiffness_ratio"], density=A["density"] * 10.0,
                               frictionAngle=math.atan(A["friction"]), isCohesive=True,
                               normalCohesion=1e300, shearCohesion=1e300,  # set per bond after bonding
                               momentRotationLaw=A["moment_ratio"] > 0, alphaKr=A["moment_ratio"],
                               alphaKtw=A["moment_ratio"], etaRoll=-1.0, etaTwist=-1.0, label="grains"))
O.materials.append(CohFrictMat(young=20 * A["young_Pa"], poisson=0.3, density=7850.0, frictionAngle=math.atan(0.3),
                               isCohesive=False, label="steel"))
if A["test"] == "bending":
    L, W, H = A["length_mm"] * 1e-3, A["width_mm"] * 1e-3, A["height_mm"] * 1e-3
    shape = pack.inAlignedBox((-L / 2, -W / 2, 0.0), (L / 2, W / 2, H))
else:
    D, L = A["diameter_mm"] * 1e-3, A["length_mm"] * 1e-3
    shape = pack.inCylinder((0, 0, -R), (0, 0, L + R), D / 2)
# the specimen: a hexagonal packing whose grains are each shifted and resized a little (seeded), so that
# no two specimens are alike; the ends trimmed flat (nothing reaches beyond the end planes)
rng0 = random.Random(A["seed"])
grains = []
for b in pack.regularHexa(shape, radius=R, gap=0.0, material="grains"):
    c = b.state.pos + Vector3(*(rng0.uniform(-1, 1) * A["jitter"] * R for _ in range(3)))
    r = R * (1.0 + rng0.uniform(-1, 1) * A["jitter"])
    if A["test"] == "compression" and (c[2] - r < 0.0 or c[2] + r > L):
        continue
    grains.append(O.bodies.append(utils.sphere(c, r, material="grains")))
zlo = min(O.bodies[i].state.pos[2] - O.bodies[i].shape.radius for i in grains)
zhi = max(O.bodies[i].state.pos[2] + O.bodies[i].shape.radius for i in grains)
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(aabbEnlargeFactor=A["bond_range"], label="bo"), Bo1_Box_Aabb()]),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom6D(interactionDetectionFactor=A["bond_range"], label="ig"), Ig2_Box_Sphere_ScGeom6D()],
                    [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(setCohesionNow=True, setCohesionOnNewContacts=False)],
                    [Law2_ScGeom6D_CohFrictPhys_CohesionMoment()]),
    NewtonIntegrator(damping=0.3, gravity=(0, 0, 0)),
]
O.dt = 0.4 * utils.PWaveTimeStep()
for i in grains:
    O.bodies[i].state.blockedDOFs = "xyzXYZ"
O.step()
bo.aabbEnlargeFactor = 1.0
ig.interactionDetectionFactor = 1.0
for i in O.interactions:
    if i.isReal and hasattr(i.phys, "unp"):
        i.phys.unp = i.geom.penetrationDepth  # every bond starts stress-free
        rmin = min(O.bodies[i.id1].shape.radius, O.bodies[i.id2].shape.radius)
        i.phys.normalAdhesion = A["cohesion_Pa"] * rmin ** 2  # YADE's own scaling of a cohesion stress
        i.phys.shearAdhesion = A["cohesion_Pa"] * rmin ** 2
if A["strength_cov"] > 0:
    s2 = math.log(1.0 + A["strength_cov"] ** 2)
    rng = random.Random(A["seed"] + 7)
    for i in O.interactions:
        if i.isReal and not i.phys.cohesionBroken:
            f = math.exp(rng.gauss(-s2 / 2, math.sqrt(s2)))  # log-normal, mean 1
            i.phys.normalAdhesion *= f
            i.phys.shearAdhesion *= f
for i in grains:
    O.bodies[i].state.blockedDOFs = ""
bonds = sum(1 for i in O.interactions if i.isReal and not i.phys.cohesionBroken)
if A["test"] == "bending":
    S = A["span_mm"] * 1e-3
    half_y = W / 2 + 2 * R
    half_x = 1.0e-3  # 2 mm wide steel bars, each set onto the grains beneath / above it
    def near(x):
        return [i for i in grains if abs(O.bodies[i].state.pos[0] - x) < half_x + O.bodies[i].shape.radius]
    sup = [O.bodies.append(utils.box((s * S / 2, 0, min(O.bodies[i].state.pos[2] - O.bodies[i].shape.radius
                                                          for i in near(s * S / 2)) - R),
                                     (half_x, half_y, R), fixed=True, material="steel")) for s in (-1, 1)]
    tool = O.bodies.append(utils.box((0, 0, max(O.bodies[i].state.pos[2] + O.bodies[i].shape.radius for i in near(0.0))
                                      + R), (half_x, half_y, R), fixed=True, material="steel"))
    base = sup
    travel = A["max_deflection_mm"] * 1e-3
else:
    big = 2 * D
    base = [O.bodies.append(utils.box((0, 0, zlo - R), (big, big, R), fixed=True, material="steel"))]
    tool = O.bodies.append(utils.box((0, 0, zhi + R), (big, big, R), fixed=True, material="steel"))
    travel = A["max_strain"] * (zhi - zlo)
speed = A["speed_m_s"]
O.bodies[tool].state.vel = (0, 0, -speed)
rec = {"d": [], "f": [], "r": []}
t0 = O.time
def record():
    rec["d"].append((O.time - t0) * speed)
    rec["f"].append(O.forces.f(tool)[2])
    rec["r"].append(-sum(O.forces.f(b)[2] for b in base))
    # stop at the full travel, or once the force has fallen below 30 % of a peak met after a fifth of it
    # (the first grains touched carry little: a seating blip is no peak)
    top = max(rec["f"])
    k = rec["f"].index(top)
    if rec["d"][-1] >= travel or (rec["d"][k] > 0.2 * travel and rec["f"][-1] < 0.3 * top):
        O.pause()
O.engines = O.engines + [PyRunner(command="record()", iterPeriod=max(1, int(travel / speed / O.dt / 300)))]
O.run()
O.wait()
json.dump({**rec, "particles": len(grains), "bonds": bonds}, open("lab_output.json", "w"))
'''


def yade_path() -> str:
    found = sorted(glob.glob("/usr/lib/*/yade-double/py"))
    if not found:
        raise SystemExit("YADE's Python modules not found (apt-get install yade)")
    return found[0]


def smoothed(f: np.ndarray) -> np.ndarray:
    pad = np.pad(f, 2, mode="edge")
    return np.array([np.median(pad[i:i + 5]) for i in range(len(f))])


def process(raw: dict) -> dict:
    d, f = np.asarray(raw["d"]) * 1e3, smoothed(np.asarray(raw["f"], float))
    k = int(np.argmax(f))
    peak = float(f[k])
    rising = (f[:k + 1] >= 0.2 * peak) & (f[:k + 1] <= 0.6 * peak)
    if rising.sum() >= 3:
        slope = float(np.polyfit(d[:k + 1][rising], f[:k + 1][rising], 1)[0])
    else:
        slope = float("nan")
    return {"peak_force_N": peak, "elastic_slope_N_mm": slope, "displacement_at_peak_mm": float(d[k]),
            "particles": raw["particles"], "bonds": raw["bonds"]}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--test", choices=("bending", "compression"), required=True)
    p.add_argument("--radius-mm", type=float, default=0.5)
    p.add_argument("--young-Pa", type=float, default=1.0e9, help="grain modulus: the bond stiffness kn = E R")
    p.add_argument("--stiffness-ratio", type=float, default=0.4, help="ks / kn")
    p.add_argument("--density", type=float, default=2200.0)
    p.add_argument("--friction", type=float, default=0.5)
    p.add_argument("--cohesion-Pa", type=float, default=1.0e7, help="bond strength, normal and shear")
    p.add_argument("--jitter", type=float, default=0.04, help="grain shift and size scatter, fraction of the radius")
    p.add_argument("--bond-range", type=float, default=1.1, help="bonds join grains closer than this x radii sum")
    p.add_argument("--moment-ratio", type=float, default=0.0, help="bond bending/twisting stiffness (YADE alphaKr)")
    p.add_argument("--strength-cov", type=float, default=0.0, help="log-normal scatter of bond strengths")
    p.add_argument("--length-mm", type=float, default=24.0)
    p.add_argument("--width-mm", type=float, default=3.0)
    p.add_argument("--height-mm", type=float, default=3.0)
    p.add_argument("--span-mm", type=float, default=20.0)
    p.add_argument("--diameter-mm", type=float, default=5.0)
    p.add_argument("--max-deflection-mm", type=float, default=1.0)
    p.add_argument("--max-strain", type=float, default=0.06)
    p.add_argument("--speed-m-s", type=float, default=0.02)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--work", type=Path, required=True)
    a = p.parse_args()
    a.work.mkdir(parents=True, exist_ok=True)
    args = {k: v for k, v in vars(a).items() if k != "work"}
    (a.work / "lab_args.json").write_text(json.dumps(args))
    (a.work / "lab.py").write_text(SCRIPT)
    env = {**os.environ, "PYTHONPATH": yade_path(), "OMP_NUM_THREADS": "1"}
    out = subprocess.run(["/usr/bin/python3", "lab.py"], cwd=a.work, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        sys.stderr.write(out.stdout[-2000:] + out.stderr[-4000:])
        return 1
    print(json.dumps(process(json.loads((a.work / "lab_output.json").read_text()))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
