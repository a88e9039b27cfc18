"""Drop test (LIGGGHTS and YADE): a sphere falls from rest onto a plate and rebounds.

Responses: the coefficient of restitution from the velocities at the start and the end of the
contact, and from the heights, sqrt(h1 / h0) (h from the sphere's bottom to the plate), as a lab
measures them. Gravity acts during the contact, which the soft contacts of DEM make milliseconds
long, so both read a little below the input restitution (by about g * contact time / impact speed:
E 5e6 Pa, r 5 mm, 50 mm drop, input 0.3 -> 0.295 LIGGGHTS, 0.293 YADE). The two solvers run the same
test, so they can be checked against each other.
"""
from __future__ import annotations

import math

import numpy as np

from .base import Condition, Geometry, Observable, ResponseError, register
from .common import rayleigh_time_s

G = 9.81


def hertz_contact_time_s(radius: float, density: float, e1: float, nu1: float, e2: float, nu2: float,
                         speed: float) -> float:
    """Duration of an elastic Hertz impact of a sphere on a rigid-mass plate."""
    mass = density * 4.0 / 3.0 * math.pi * radius**3
    e_star = 1.0 / ((1 - nu1**2) / e1 + (1 - nu2**2) / e2)
    return 2.868 * (mass**2 / (radius * e_star**2 * speed)) ** 0.2


@register
class DropTest(Geometry):
    name = "drop_test"
    description = "a sphere dropped from rest onto a plate; restitution from rebound velocity and height"
    timestep_condition = "timestep_rayleigh_fraction"
    single_particle = True
    unsupported_effects = ("particle_shape",)  # the test's body is a sphere by definition
    # one sphere of the material radius (the mean size), as a laboratory drops one typical grain; the bed,
    # when it is the target, of the same spheres: a size spread leaves it as it is (so a study with a drop
    # test can still take, or be diagnosed for, a size spread on its other tests)
    moot_effects = ("size_distribution",)
    conditions = (
        Condition("target", "", "plate", "plate (particle-wall restitution) or bed (a layer of the same "
                  "particles, held in place: particle-particle restitution)", choices=("plate", "bed")),
        Condition("drop_height_mm", "mm", 50.0, "fall height of the sphere's bottom above the plate", 0.1, 10000.0),
        Condition("steps_per_contact", "1", 400, "time steps resolving one impact (sets the time step)",
                  10, 100000, integer=True),
        Condition("timestep_rayleigh_fraction", "1", 0.1, "upper bound on the time step, fraction of Rayleigh time",
                  0.001, 0.5),
    )
    observables = (
        Observable("restitution_velocity", "1", "rebound speed / impact speed"),
        Observable("restitution_height", "1", "sqrt(rebound height / drop height)"),
        Observable("impact_velocity_m_s", "m/s", "speed just before the impact"),
        Observable("contact_duration_s", "s", "time the sphere touched the plate"),
    )
    first_measurements = ("restitution_velocity",)
    first_calibrated = ("restitution_pw",)
    tiny_conditions = {"drop_height_mm": 20.0}

    def context(self, spec) -> dict:
        mat, wall, c = spec.mat, spec.wall_mat, spec.conds
        r = mat["particle_radius_m"]
        h0 = c["drop_height_mm"] * 1e-3
        speed = math.sqrt(2 * G * h0)
        contact = hertz_contact_time_s(r, mat["density_kg_m3"], mat["youngs_modulus_Pa"], mat["poisson_ratio"],
                                       wall["youngs_modulus_Pa"], wall["poisson_ratio"], speed)
        dt = min(contact / c["steps_per_contact"], c["timestep_rayleigh_fraction"] * rayleigh_time_s(
            r, mat["density_kg_m3"], mat["youngs_modulus_Pa"], mat["poisson_ratio"]))
        fall = math.sqrt(2 * h0 / G)
        total_time = fall + 2.2 * speed / G  # up to past the apex of a perfectly elastic rebound
        bed = c["target"] == "bed"
        contact_z = 3 * r if bed else r  # the ball's centre height at first contact
        positions = [(i * 2 * r, j * 2 * r) for i in (-1, 0, 1) for j in (-1, 0, 1)] if bed else []
        return {"ntypes": 2, "neighbor_skin_m": r, "timestep_s": dt, "domain_half_width_m": 5 * r,
                "floor_margin_m": r, "domain_top_m": h0 + contact_z + 3 * r, "start_height_m": h0 + contact_z,
                "contact_centre_z_m": contact_z, "bed_positions": positions,
                "total_steps": int(math.ceil(total_time / dt)), "record_every": max(1, c["steps_per_contact"] // 50)}

    def responses(self, raw, spec) -> dict:
        if not all(k in raw.series for k in ("t", "z", "vz")):
            raise ResponseError("missing_output", "the run recorded no trajectory (t, z, vz)")
        t, z, vz = (raw.series[k] for k in ("t", "z", "vz"))
        ctx = self.context(spec)
        # particles at the end against those the deck counts in (`expected`: the sphere and its bed; a deck
        # that counts the sphere alone reports neither more)
        if int(raw.values.get("final", 0)) != int(raw.values.get("expected", 1)):
            raise ResponseError("lost_particles", "the sphere left the domain")
        r = ctx["contact_centre_z_m"]  # contact when the centre comes this low
        touching = np.nonzero(z < r)[0]
        if touching.size == 0 or touching[0] == 0:
            raise ResponseError("no_response", "the sphere never reached the plate")
        first = touching[0]
        after = np.nonzero(z[first:] >= r)[0]
        if after.size == 0:
            raise ResponseError("no_response", "the sphere did not rebound")
        leave = first + after[0]
        v_in, v_out = float(-vz[first - 1]), float(vz[leave])
        apex = max(float(z[leave:].max()) - r, 0.0)
        h0 = spec.conds["drop_height_mm"] * 1e-3
        return {"restitution_velocity": v_out / v_in, "restitution_height": math.sqrt(apex / h0),
                "impact_velocity_m_s": v_in, "contact_duration_s": float(t[leave] - t[first - 1])}
