# demcal script: geometry three_point_bending, contact law cohesive_frictional, effects [bonds]
# Rendered by demcal; edit freely. Units: SI (m, kg, s, N, Pa).
import json
import math
import sys

import yade  # noqa: F401  (module import: opens no socket)
from yade import *  # noqa: F401,F403
from yade import pack, utils
from yade.minieigenHP import Vector3

OUTPUT = {}


def write_output():
    with open("output.json.tmp", "w") as handle:
        json.dump(OUTPUT, handle)
    import os
    os.replace("output.json.tmp", "output.json")


def intact_bonds():
    return sum(1 for i in O.interactions if i.isReal and getattr(i.phys, "cohesionBroken", True) is False)


def bonded_pairs():
    """(id1, id2) of every intact bond: the final-state picture marks the particles that lost one."""
    return {(i.id1, i.id2) for i in O.interactions if i.isReal and getattr(i.phys, "cohesionBroken", True) is False}


# --- materials: particles (cohesive_frictional) and tools (steel, frictional, never bonded)
# CohFrictMat's `poisson` is the shear/normal stiffness ratio ks/kn, taken from the material's Poisson ratio.
DENSITY_SCALING = 10.0
O.materials.append(CohFrictMat(
    young=1000000000.0, poisson=0.26,
    density=2200.0 * DENSITY_SCALING,
    frictionAngle=math.atan(0.5),
    isCohesive=True, normalCohesion=1e300, shearCohesion=1e300,

    label="particles"))
O.materials.append(FrictMat(
    young=200000000000.0, poisson=0.3,
    density=7850.0, frictionAngle=math.atan(0.3), label="tools"))

LENGTH, WIDTH, HEIGHT = 0.02, 0.003, 0.003
RADIUS = 0.0005
SPAN = 0.016
PUNCH_SPEED = 0.02
MAX_DEFLECTION = 0.001
STOP_FRACTION = 0.3

shape = pack.inAlignedBox((-LENGTH / 2, -WIDTH / 2, 0.0), (LENGTH / 2, WIDTH / 2, HEIGHT))
import random
lattice = pack.regularHexa(shape, radius=RADIUS, gap=0.0, material="particles")
JITTER = 0.02
_rng = random.Random(1)
ids = []
pos = {}
for _s in lattice:
    _c = _s.state.pos + Vector3(*(_rng.uniform(-1.0, 1.0) * JITTER * RADIUS for _ in range(3)))
    _r = RADIUS * (1.0 + _rng.uniform(-1.0, 1.0) * JITTER)
    ids.append(O.bodies.append(utils.sphere(_c, _r, material="particles")))
    pos[ids[-1]] = _s.state.pos  # the lattice site: the tools are chosen on the lattice
z_low = min(p[2] for p in pos.values())
z_high = max(p[2] for p in pos.values())
tol = 1e-3 * RADIUS
SUPPORT_HALF_WIDTH, PUNCH_HALF_WIDTH = 0.000505, 0.000505
supports = [[i for i in ids if abs(pos[i][2] - z_low) < tol and abs(pos[i][0] - side * SPAN / 2) <= SUPPORT_HALF_WIDTH]
            for side in (-1, 1)]
punch = [i for i in ids if abs(pos[i][2] - z_high) < tol and abs(pos[i][0]) <= PUNCH_HALF_WIDTH]
if not all(supports) or not punch:
    raise SystemExit("no particles under a support or the punch: span or beam size does not fit the packing")

curve = {"displacement_m": [], "punch_force_N": [], "support_force_N": []}


def record():
    deflection = (O.time - t_start) * PUNCH_SPEED
    force = sum(O.forces.f(i)[2] for i in punch)
    reaction = -sum(O.forces.f(i)[2] for i in supports[0] + supports[1])
    curve["displacement_m"].append(deflection)
    curve["punch_force_N"].append(force)
    curve["support_force_N"].append(reaction)
    peak = max(curve["punch_force_N"])
    # judge the drop only once the peak is well inside the record (not start-up noise)
    settled = curve["punch_force_N"].index(peak) >= 10
    if deflection >= MAX_DEFLECTION or (settled and peak > 0 and force < STOP_FRACTION * peak and deflection > 0.05 * MAX_DEFLECTION):
        O.pause()


t_start = 0.0
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(aabbEnlargeFactor=1.05, label="aabb")]),
    InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom6D(interactionDetectionFactor=1.05, label="detect")],
        [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(setCohesionNow=True, setCohesionOnNewContacts=False)],
        [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(always_use_moment_law=False)]),
    NewtonIntegrator(damping=0.2, gravity=(0.0, 0.0, 0.0)),
    PyRunner(command="record()", iterPeriod=10**9, label="recorder"),
]
O.dt = 0.5 * utils.PWaveTimeStep()
# bonds form between neighbours within 1.05 radii sums in the first step, each stress-free
for i in ids:
    O.bodies[i].state.blockedDOFs = "xyzXYZ"
O.step()
aabb.aabbEnlargeFactor = 1.0
detect.interactionDetectionFactor = 1.0
for _i in O.interactions:
    if _i.isReal and hasattr(_i.phys, "unp"):
        _i.phys.unp = _i.geom.penetrationDepth  # start every bond stress-free
# bonds: EDEM BondingV2 -> YADE CohFrictPhys (A = pi R_b^2 = 7.853981633974482e-07 m^2)
for _i in O.interactions:
    if _i.isReal and getattr(_i.phys, "cohesionBroken", True) is False:
        _i.phys.kn = 471238.89803846896
        _i.phys.ks = 196349.54084936206
        _i.phys.normalAdhesion = 7.853981633974482
        _i.phys.shearAdhesion = 7.853981633974482


_stiffness = {}
for _i in O.interactions:
    if not (_i.isReal and hasattr(_i.phys, "kn")):
        continue
    _n = _i.geom.normal
    # YADE gives every CohFrictPhys a kr and a ktw; only a pair with the moment law uses them
    _kr, _ktw = (_i.phys.kr, _i.phys.ktw) if getattr(_i.phys, "momentRotationLaw", False) else (0.0, 0.0)
    for _id in (_i.id1, _i.id2):
        if not isinstance(O.bodies[_id].shape, Sphere):
            continue
        _r = O.bodies[_id].shape.radius
        _k, _k_rot = _stiffness.setdefault(_id, ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]))
        for _a in range(3):
            _n2 = _n[_a] ** 2
            _k[_a] += _i.phys.kn * _n2 + _i.phys.ks * (1 - _n2)
            _k_rot[_a] += (_i.phys.ks * _r * _r + _kr) * (1 - _n2) + _ktw * _n2
_steps = []
for _id, (_k, _k_rot) in _stiffness.items():
    _state = O.bodies[_id].state
    _steps += [math.sqrt(2 * _state.mass / _k[_a]) for _a in range(3) if _k[_a] > 0]
    _steps += [math.sqrt(2 * _state.inertia[_a] / _k_rot[_a]) for _a in range(3) if _k_rot[_a] > 0]
if _steps:
    O.dt = min(O.dt, 0.5 * min(_steps))


for i in ids:
    O.bodies[i].state.blockedDOFs = ""
for i in supports[0] + supports[1] + punch:
    O.bodies[i].state.blockedDOFs = "z"

bonds_initial = intact_bonds()
_bonds_at_start = bonded_pairs()
for i in punch:
    O.bodies[i].state.vel = (0.0, 0.0, -PUNCH_SPEED)
t_start = O.time
recorder.iterPeriod = max(1, int(MAX_DEFLECTION / (PUNCH_SPEED * O.dt) / 400))
_start_positions = {b.id: Vector3(b.state.pos) for b in O.bodies if isinstance(b.shape, Sphere)}
O.run()
O.wait()
# final state for ParaView (final_spheres.vtk): radius, displacement since the start, bonds broken per particle
try:
    _lost = {}
    _now = bonded_pairs()
    for _a, _b2 in globals().get("_bonds_at_start", set()) - _now:
        _lost[_a] = _lost.get(_a, 0) + 1
        _lost[_b2] = _lost.get(_b2, 0) + 1
    _displacement = {_b.id: (_b.state.pos - _start_positions[_b.id]) for _b in O.bodies if _b.id in _start_positions}
    with open("final_spheres.vtk", "w") as _vtk:
        _ids = sorted(_displacement)
        _vtk.write("# vtk DataFile Version 3.0\ndemcal final state\nASCII\nDATASET POLYDATA\n")
        _vtk.write("POINTS %d double\n" % len(_ids))
        for _k in _ids:
            _p = O.bodies[_k].state.pos
            _vtk.write("%r %r %r\n" % (_p[0], _p[1], _p[2]))
        _vtk.write("VERTICES %d %d\n" % (len(_ids), 2 * len(_ids)))
        for _n, _k in enumerate(_ids):
            _vtk.write("1 %d\n" % _n)
        _vtk.write("POINT_DATA %d\nSCALARS radius double 1\nLOOKUP_TABLE default\n" % len(_ids))
        for _k in _ids:
            _vtk.write("%r\n" % O.bodies[_k].shape.radius)
        _vtk.write("VECTORS displacement double\n")
        for _k in _ids:
            _d = _displacement[_k]
            _vtk.write("%r %r %r\n" % (_d[0], _d[1], _d[2]))
        _vtk.write("SCALARS broken_bonds int 1\nLOOKUP_TABLE default\n")
        for _k in _ids:
            _vtk.write("%d\n" % _lost.get(_k, 0))
except Exception as _exc:  # the picture is a by-product: never fail the run for it
    print("VTK export failed:", _exc)

OUTPUT.update(curve)
_bond = next((i.phys for i in O.interactions if i.isReal and hasattr(i.phys, "normalAdhesion")), None)
OUTPUT.update({"particles": len(ids), "bonds_initial": bonds_initial, "bonds_final": intact_bonds(),
               "steps": O.iter, "timestep_s": O.dt,
               "bond_kn_N_m": _bond.kn if _bond else None, "bond_normal_adhesion_N": _bond.normalAdhesion if _bond else None})
write_output()
