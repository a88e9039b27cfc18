"""Inclined plane (LIGGGHTS), the shell paper's static and rolling friction tests.

Gravity is tilted in small steps instead of rotating the plate (equivalent for a plate of infinite
extent, and it keeps the mesh still). A single sphere starts to roll at atan(mu_r) when rolling
resistance holds it (epsd2), at once otherwise; a rigid 2x2 clump cannot roll and starts to slide at
atan(mu_pw). The onset is the first tilt at whose end the body moves down the slope faster than
`onset_speed_m_s` (elastic creep of the contact springs stays far slower), or has moved more than
`onset_distance_radii` radii since it settled, whichever comes first, at two consecutive tilts (a single
stick-slip event of the contact springs is not an onset).
"""
from __future__ import annotations

import math

from .base import Condition, Geometry, Observable, ResponseError, register
from .common import liggghts_seeds, rayleigh_time_s


@register
class InclinedPlane(Geometry):
    name = "inclined_plane"
    description = "sphere and 2x2 clump on a plate tilted step by step; rolling and sliding onset angles"
    timestep_condition = "timestep_rayleigh_fraction"
    single_particle = True
    unsupported_effects = ("particle_shape",)  # the test's bodies are a sphere and a 2x2 clump by definition
    # one sphere and one clump of the material radius (the mean size), alone on the plate: no particle pairs
    moot_effects = ("size_distribution", "cohesion")
    reveals = {"rolling_resistance": ("rolling_onset_angle_deg",)}
    conditions = (
        Condition("angle_step_deg", "deg", 0.25, "tilt increment", 0.01, 5.0),
        Condition("max_angle_deg", "deg", 40.0, "largest tilt", 1.0, 89.0),
        Condition("hold_time_s", "s", 0.02, "time held at each tilt", 1e-4, 10.0),
        Condition("settle_time_s", "s", 0.2, "settling before the tilt starts", 0.0, 100.0),
        Condition("onset_speed_m_s", "m/s", 1e-3, "speed down the slope that counts as onset", 1e-7, 10.0),
        Condition("onset_distance_radii", "1", 0.5, "displacement down the slope that counts as onset", 0.01, 100.0),
        Condition("timestep_rayleigh_fraction", "1", 0.1, "time step as a fraction of the Rayleigh time", 0.001, 0.5),
    )
    observables = (
        Observable("sliding_onset_angle_deg", "deg", "tilt at which the clump starts to slide (atan mu_pw)"),
        Observable("rolling_onset_angle_deg", "deg", "tilt at which the sphere starts to roll (atan mu_r)"),
    )
    first_measurements = ("sliding_onset_angle_deg", "rolling_onset_angle_deg")  # a tilting table gives both
    first_calibrated = ("friction_pw",)
    tiny_conditions = {"angle_step_deg": 0.5, "max_angle_deg": 40.0}

    def context(self, spec) -> dict:
        c, mat = spec.conds, spec.mat
        r = mat["particle_radius_m"]
        dt = c["timestep_rayleigh_fraction"] * rayleigh_time_s(r, mat["density_kg_m3"], mat["youngs_modulus_Pa"],
                                                                mat["poisson_ratio"])
        # bodies that start to move keep going: give them room for the rest of the tilt
        travel = 0.5 * 9.81 * (c["hold_time_s"] * c["max_angle_deg"] / c["angle_step_deg"]) ** 2
        half_length = max(40 * r, min(travel, 500 * r))
        return {"ntypes": 2, "neighbor_skin_m": 0.5 * r, "timestep_s": dt, "half_length_m": half_length,
                "half_width_m": 10 * r, "floor_margin_m": r, "domain_top_m": 10 * r,
                "ball_x_m": -0.5 * half_length, "clump_x_m": -0.5 * half_length, "clump_offset_m": 0.9 * r,
                # side by side across the slope, 10 radii apart: they move along x and never touch
                "ball_y_m": -5 * r, "clump_y_m": 5 * r,
                "hold_steps": max(1, int(round(c["hold_time_s"] / dt))),
                "settle_steps": max(1, int(round(c["settle_time_s"] / dt))),
                "tilt_count": int(c["max_angle_deg"] / c["angle_step_deg"]) + 1, "seeds": liggghts_seeds(spec.seed)}

    def extra_files(self, spec, ctx) -> dict[str, str]:
        return {}

    def responses(self, raw, spec) -> dict:
        settled, tilts = raw.lines.get("settled", []), raw.lines.get("TILT", [])
        if not settled or not tilts:
            raise ResponseError("missing_output", "the deck did not report the settled positions and the tilt")
        if int(raw.values.get("inserted", 0)) != 5:
            raise ResponseError("missing_output", "the sphere and the 4-sphere clump were not both inserted")
        ball0, clump0 = float(settled[0][0]), float(settled[0][1])
        limit = spec.conds["onset_distance_radii"] * spec.mat["particle_radius_m"]

        speed = spec.conds["onset_speed_m_s"]

        def onset(position: int, velocity: int, start: float) -> float:
            moving = [float(row[position]) - start > limit or float(row[velocity]) > speed for row in tilts]
            for k in range(len(tilts) - 1):
                if moving[k] and moving[k + 1]:  # persistent motion, not a single stick-slip event
                    return float(tilts[k][0])
            return math.nan

        rolling, sliding = onset(1, 3, ball0), onset(2, 4, clump0)
        if math.isnan(sliding) or math.isnan(rolling):
            raise ResponseError("no_response", f"no onset up to max_angle_deg = {spec.conds['max_angle_deg']:g}: "
                                "raise it")
        return {"sliding_onset_angle_deg": sliding, "rolling_onset_angle_deg": rolling}
