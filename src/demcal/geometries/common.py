"""Helpers shared by geometries: time steps, seeds, meshes."""
from __future__ import annotations

import math


def rayleigh_time_s(radius_m: float, density_kg_m3: float, youngs_modulus_Pa: float,
                    poisson_ratio: float) -> float:
    """Rayleigh wave time of a sphere, the usual DEM time-step scale (Li et al. 2005)."""
    shear = youngs_modulus_Pa / (2.0 * (1.0 + poisson_ratio))
    return math.pi * radius_m * math.sqrt(density_kg_m3 / shear) / (0.1631 * poisson_ratio + 0.8766)


def _is_prime(n: int) -> bool:
    if n < 2:
        return False
    for d in range(2, int(math.isqrt(n)) + 1):
        if n % d == 0:
            return False
    return True


def liggghts_seeds(seed: int, count: int = 3) -> list[int]:
    """LIGGGHTS wants distinct primes above 10000: the primes following 10000 + 7919*k + 104729*seed."""
    seeds = []
    for k in range(count):
        n = 10007 + 104729 * (seed % 9000) + 7919 * k
        while not _is_prime(n):
            n += 1
        seeds.append(n)
    return seeds


MAX_ASPECT = 10.0  # smallest angle of a wall triangle about 5.7 deg, far above LIGGGHTS's limits


def cylinder_stl(radius_m: float, height_m: float, segments: int = 48, name: str = "cylinder") -> str:
    """An open cylinder (side wall only) around the z axis from z = 0 to height, as ASCII STL."""
    return frustum_stl(radius_m, radius_m, 0.0, height_m, segments, name)


def frustum_stl(radius_low_m: float, radius_high_m: float, z_low_m: float, z_high_m: float,
                segments: int = 48, name: str = "funnel") -> str:
    """The side wall of a cone frustum around the z axis (a cylinder when both radii are equal).

    The wall is split into rows so that no triangle is more than MAX_ASPECT times taller than wide:
    LIGGGHTS warns below a smallest angle of 0.5 deg and refuses thinner elements. The rows are
    coplanar, so they do not change the surface, but each costs time: a moving mesh updates every
    element at every step."""
    slant = math.hypot(z_high_m - z_low_m, radius_high_m - radius_low_m)
    width = 2 * math.pi * min(radius_low_m, radius_high_m) / segments
    rows = max(1, math.ceil(slant / (MAX_ASPECT * width)))
    lines = [f"solid {name}"]
    for row in range(rows):
        f0, f1 = row / rows, (row + 1) / rows
        z0, z1 = z_low_m + (z_high_m - z_low_m) * f0, z_low_m + (z_high_m - z_low_m) * f1
        r0 = radius_low_m + (radius_high_m - radius_low_m) * f0
        r1 = radius_low_m + (radius_high_m - radius_low_m) * f1
        for i in range(segments):
            a0, a1 = 2 * math.pi * i / segments, 2 * math.pi * (i + 1) / segments
            p = [(r0 * math.cos(a0), r0 * math.sin(a0), z0),
                 (r0 * math.cos(a1), r0 * math.sin(a1), z0),
                 (r1 * math.cos(a1), r1 * math.sin(a1), z1),
                 (r1 * math.cos(a0), r1 * math.sin(a0), z1)]
            am = (a0 + a1) / 2
            for tri in ((p[0], p[1], p[2]), (p[0], p[2], p[3])):
                lines.append(f"facet normal {-math.cos(am):.9e} {-math.sin(am):.9e} 0.0")
                lines.append(" outer loop")
                lines.extend(f"  vertex {v[0]:.12e} {v[1]:.12e} {v[2]:.12e}" for v in tri)
                lines.append(" endloop")
                lines.append("endfacet")
    lines.append(f"endsolid {name}")
    return "\n".join(lines) + "\n"


def rectangle_stl(x0: float, x1: float, y0: float, y1: float, z: float, name: str = "plate") -> str:
    """A horizontal rectangle (two triangles) at height z, normal up."""
    corners = [(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)]
    lines = [f"solid {name}"]
    for tri in ((corners[0], corners[1], corners[2]), (corners[0], corners[2], corners[3])):
        lines += ["facet normal 0.0 0.0 1.0", " outer loop",
                  *(f"  vertex {v[0]:.12e} {v[1]:.12e} {v[2]:.12e}" for v in tri), " endloop", "endfacet"]
    lines.append(f"endsolid {name}")
    return "\n".join(lines) + "\n"


def sieve_classes(sieve: dict) -> list[dict]:
    """Size classes from a sieve table: one class per sieve interval holding mass, at the interval's
    geometric-mean diameter (times the table's scale, e.g. 4 for magnified grains); the mass passing
    the finest sieve goes to a class at 0.85 of its size."""
    sizes = [s * 1e-3 * sieve.get("scale", 1.0) for s in sieve["sizes_mm"]]
    passing = [p / 100.0 for p in sieve["passing_percent"]]
    classes = []
    if passing[0] > 0:
        classes.append((0.85 * sizes[0], passing[0]))
    for (d0, p0), (d1, p1) in zip(zip(sizes, passing), zip(sizes[1:], passing[1:])):
        if p1 > p0:
            classes.append((math.sqrt(d0 * d1), p1 - p0))
    total_mass = sum(m for _, m in classes)
    numbers = [m / d**3 for d, m in classes]
    total_number = sum(numbers)
    return [{"radius_m": d / 2, "mass_fraction": m / total_mass, "number_fraction": n / total_number}
            for (d, m), n in zip(classes, numbers)]


def bond_contacts_condition():
    """How a bond's springs combine with the contact law of the two particles it joins."""
    from .base import Condition
    return Condition("bond_contacts", "", "replace",
                     "replace: a bond's springs replace the contact's while it holds; parallel: they add to the "
                     "contact springs (EDEM BondingV2 and PFC's parallel bond: bonded particles also push by "
                     "their contact law, whose modulus then sets the stiffness)", choices=("replace", "parallel"))


def tools_condition(what: str):
    """Whether the loading tools are the specimen's own particles or rigid bodies as in a laboratory."""
    from .base import Condition
    return Condition("tools", "", "particles",
                     f"particles: the {what} are the specimen's own particles, held or driven (bonded, frictionless); "
                     f"rigid: the {what} are rigid bodies of their own material (10 x the particles' modulus, "
                     "friction_pw, never bonded) and the forces are read from them, as a laboratory's steel tools",
                     choices=("particles", "rigid"))
