"""Angle of repose (LIGGGHTS): lifting-cylinder procedure (default) or funnel discharge.

Lifting cylinder: particles fill an open cylinder standing on a plate; the cylinder is lifted at a
constant speed. Funnel (the wine-lees test): particles rest in a funnel whose outlet a baffle closes;
the baffle is pulled away sideways at a constant speed and the particles run out onto the plate.
Either way the heap comes to rest (translational kinetic energy below a tolerance, checked at a
fixed interval). The angle is read from the heap's side silhouette by least-squares lines on both flanks,
as the wine-lees paper does from photographs (camera along y: left/right; along x: front/back).
"""
from __future__ import annotations

import math

import numpy as np

from ..core.curve import Curve
from ..responses import heap
from .base import Condition, FinalState, Geometry, Observable, ResponseError, register
from .common import cylinder_stl, frustum_stl, liggghts_seeds, rayleigh_time_s, rectangle_stl, sieve_classes

FILL_SOLID_FRACTION = 0.20  # loose packing assumed when sizing the insertion region
SIZE_CLASSES = 5  # the size_distribution effect's uniform spread, discretised


def size_classes(radius: float, spread: float) -> list[dict]:
    """Equal numbers of particles in SIZE_CLASSES radii from r(1 - spread) to r(1 + spread);
    LIGGGHTS's discrete distribution takes mass fractions (proportional to r^3 here)."""
    if spread <= 0:
        return [{"radius_m": radius, "number_fraction": 1.0, "mass_fraction": 1.0}]
    radii = [radius * (1 + spread * (2 * k / (SIZE_CLASSES - 1) - 1)) for k in range(SIZE_CLASSES)]
    total = sum(r**3 for r in radii)
    return [{"radius_m": r, "number_fraction": 1.0 / SIZE_CLASSES, "mass_fraction": r**3 / total} for r in radii]


@register
class AngleOfRepose(Geometry):
    name = "angle_of_repose"
    description = "heap formed by lifting a particle-filled cylinder off a plate; repose angle from the silhouette"
    timestep_condition = "timestep_rayleigh_fraction"
    conditions = (
        Condition("procedure", "", "lifting_cylinder", "lifting_cylinder, or funnel (discharge when a baffle is "
                  "pulled from the outlet)", choices=("lifting_cylinder", "funnel")),
        Condition("particle_count", "1", 2000, "particles poured into the cylinder or funnel", 20, 2_000_000,
                  integer=True),
        Condition("cylinder_radius_mm", "mm", 20.0, "inner radius of the lifted cylinder", 1.0, 1000.0),
        Condition("lift_speed_m_s", "m/s", 0.05, "constant lifting speed of the cylinder", 1e-4, 10.0),
        Condition("funnel_top_diameter_mm", "mm", 150.0, "funnel: diameter at the top (wine lees: 150)", 2.0, 5000.0),
        Condition("funnel_outlet_diameter_mm", "mm", 33.0, "funnel: outlet diameter (wine lees: 33)", 1.0, 5000.0),
        Condition("funnel_height_mm", "mm", 140.0, "funnel: height of the cone (wine lees: 140)", 1.0, 5000.0),
        Condition("outlet_height_mm", "mm", 60.0, "funnel: height of the outlet above the plate", 1.0, 5000.0),
        Condition("baffle_speed_m_s", "m/s", 5.0, "funnel: speed at which the baffle is pulled away (wine lees: 5)",
                  1e-3, 100.0),
        Condition("floor_rolling_friction", "1", 0.3,
                  "rolling friction of the plate (its roughness); without it spheres roll off the plate",
                  0.0, 10.0),
        Condition("timestep_rayleigh_fraction", "1", 0.1, "time step as a fraction of the Rayleigh time",
                  0.001, 0.5),
        Condition("settle_speed_m_s", "m/s", 0.005,
                  "at rest when the rms translational speed is below this (KE tolerance = N m v^2 / 2)",
                  1e-6, 1.0),
        Condition("settle_check_interval_s", "s", 0.02, "simulated time between rest checks", 1e-4, 10.0),
        Condition("settle_max_time_s", "s", 10.0, "longest simulated settling before giving up (fixed_time: the "
                  "settling time of each stage)", 0.01, 1000.0),
        Condition("settle_mode", "", "kinetic_energy", "kinetic_energy: stop when at rest; fixed_time: always "
                  "settle_max_time_s (for comparison)", choices=("kinetic_energy", "fixed_time")),
        Condition("fit_band_low", "1", 0.15, "lower end of the fitted flank, fraction of heap height", 0.0, 0.9),
        Condition("fit_band_high", "1", 0.85, "upper end of the fitted flank, fraction of heap height", 0.1, 1.0),
        Condition("max_lost_fraction", "1", 0.02, "fraction of particles that may leave the domain", 0.0, 1.0),
    )
    final_state = FinalState("final.dump", "height_mm", "the heap, coloured by height above the plate (mm)")
    reveals = {e: ("angle_of_repose_deg", "heap_height_mm", "surface_profile")
               for e in ("cohesion", "rolling_resistance", "size_distribution", "particle_shape")}
    observables = (
        Observable("angle_of_repose_deg", "deg", "mean of the four flank angles"),
        Observable("angle_left_deg", "deg", "left flank, camera along y"),
        Observable("angle_right_deg", "deg", "right flank, camera along y"),
        Observable("angle_difference_deg", "deg", "left minus right flank (asymmetry)"),
        Observable("heap_height_mm", "mm", "highest particle top above the plate"),
        Observable("particles_lost", "1", "particles that left the domain"),
        Observable("particles_retained", "1", "funnel: particles (spheres) left in the funnel"),
        Observable("solver_steps", "1", "time steps the whole test took"),
        Observable("surface_profile", "mm", "heap top height against distance from the axis", curve=True),
    )
    first_measurements = ("angle_of_repose_deg", "heap_height_mm")
    first_calibrated = ("friction_pp", "friction_pw")
    tiny_conditions = {"particle_count": 400, "cylinder_radius_mm": 15.0, "lift_speed_m_s": 0.05}

    def context(self, spec) -> dict:
        c, mat = spec.conds, spec.mat
        r = mat["particle_radius_m"]
        n = int(c["particle_count"])
        classes, clumps, seeds = self._classes(spec)
        per_particle = 2 if clumps else 1
        r_min = min(cls["radius_m"] for cls in classes)
        r_max = max(cls["radius_m"] + cls["offset_m"] for cls in classes)
        particle_volume = per_particle * sum(cls["number_fraction"] * 4.0 / 3.0 * math.pi * cls["radius_m"]**3
                                             for cls in classes)
        # a heap as flat as 10 degrees must stay inside the plate/domain
        bulk = n * particle_volume / 0.6
        heap_radius = (3 * bulk / (math.pi * math.tan(math.radians(10.0)))) ** (1 / 3)
        funnel = c["procedure"] == "funnel"
        extra = {"funnel": funnel}
        if funnel:
            fill = self._funnel(c, n * particle_volume, r_max)
            extra.update(fill)
            fill_radius = fill["fill_radius_m"]
            lift_distance, lift_speed = fill["pull_distance_m"], c["baffle_speed_m_s"]
            half_width = max(1.3 * heap_radius, fill["funnel_top_radius_m"], fill["baffle_reach_m"]) + 4 * r_max
            top = fill["funnel_top_m"] + 4 * r_max
            cylinder_height = 0.0
        else:
            fill = self._cylinder(c, n * particle_volume, r, r_max)
            fill_radius, cylinder_height, lift_distance = (fill.pop(k) for k in ("fill_radius_m", "cylinder_height_m",
                                                                                  "lift_distance_m"))
            extra.update(fill)
            lift_speed = c["lift_speed_m_s"]
            half_width = max(1.3 * heap_radius, 2.0 * c["cylinder_radius_mm"] * 1e-3) + 4 * r
            top = cylinder_height + lift_distance + 4 * r
        dt = c["timestep_rayleigh_fraction"] * rayleigh_time_s(
            r_min, mat["density_kg_m3"], mat["youngs_modulus_Pa"], mat["poisson_ratio"])
        check_steps = max(100, int(round(c["settle_check_interval_s"] / dt)))
        mass = mat["density_kg_m3"] * particle_volume
        rolling = "rolling_resistance" in spec.effects
        p = spec.params
        return {
            "ntypes": 3,
            "neighbor_skin_m": 0.5 * r_max,
            "timestep_s": dt,
            "domain_half_width_m": half_width,
            "floor_margin_m": 2 * r,
            "domain_top_m": top,
            "fill_radius_m": fill_radius,
            "cylinder_height_m": cylinder_height,
            "lift_distance_m": lift_distance,
            "lift_steps": int(math.ceil(lift_distance / lift_speed / dt)),
            "check_steps": check_steps,
            "max_checks": max(1, int(math.ceil(c["settle_max_time_s"] / (check_steps * dt)))),
            "ke_tolerance_J": 0.5 * n * mass * c["settle_speed_m_s"] ** 2,
            "rr_pp": p["rolling_friction_pp"] if rolling else 0.0,
            "rr_pw": p["rolling_friction_pw"] if rolling else 0.0,
            "floor_rr": c["floor_rolling_friction"],
            "seeds": seeds, "particle_classes": classes, "clumps": clumps, "spheres_per_particle": per_particle,
            **extra,
        }

    @staticmethod
    def _classes(spec) -> tuple[list[dict], bool, list[int]]:
        """The size classes (a sieve table, a uniform spread or one size), whether particles are clumps,
        and the seeds (three for the deck, one per class)."""
        if "size_distribution" in spec.effects and "sieve" in spec.mat:
            classes = sieve_classes(spec.mat["sieve"])
        else:
            classes = size_classes(spec.mat["particle_radius_m"], spec.params.get("particle_radius_spread", 0.0)
                                   if "size_distribution" in spec.effects else 0.0)
        clumps = "particle_shape" in spec.effects and spec.params["particle_aspect_ratio"] > 1.0
        seeds = liggghts_seeds(spec.seed, 3 + len(classes))
        for k, cls in enumerate(classes):
            cls["seed"] = seeds[3 + k]
            cls["offset_m"] = cls["radius_m"] * (spec.params["particle_aspect_ratio"] - 1.0) if clumps else 0.0
        return classes, clumps, seeds

    @staticmethod
    def _cylinder(c, solid_volume: float, r: float, r_max: float) -> dict:
        """The lifted cylinder: its fill, its height and how far it is lifted."""
        cyl_r = c["cylinder_radius_mm"] * 1e-3
        if cyl_r < 3 * r_max:
            raise ResponseError("render_error", "cylinder_radius_mm must be at least 3 particle radii")
        fill_radius = cyl_r - 1.05 * r_max
        fill_height = solid_volume / (FILL_SOLID_FRACTION * math.pi * fill_radius**2)
        settled_height = solid_volume / (0.55 * math.pi * fill_radius**2)
        return {"fill_radius_m": fill_radius, "cylinder_height_m": fill_height * 1.1 + 4 * r,
                "lift_distance_m": 1.3 * settled_height + 4 * r,  # the rim must clear the heap's apex
                "fill_bottom_m": 1.05 * r_max, "fill_top_m": fill_height + 1.05 * r_max}

    @staticmethod
    def _funnel(c, solid_volume: float, r_max: float) -> dict:
        top_r, out_r = c["funnel_top_diameter_mm"] * 5e-4, c["funnel_outlet_diameter_mm"] * 5e-4
        height, outlet = c["funnel_height_mm"] * 1e-3, c["outlet_height_mm"] * 1e-3
        if out_r >= top_r:
            raise ResponseError("render_error", "funnel_outlet_diameter_mm must be smaller than funnel_top_diameter_mm")
        if out_r < 2.5 * r_max:
            raise ResponseError("render_error", "funnel_outlet_diameter_mm must be at least 5 particle radii")
        # the fill region: the funnel's interior, kept one radius off the wall
        low_r, high_r = out_r - 1.5 * r_max, top_r - 1.5 * r_max
        z_low, z_high = outlet + 1.05 * r_max, outlet + height - 1.05 * r_max
        capacity = math.pi * (z_high - z_low) * (low_r**2 + low_r * high_r + high_r**2) / 3
        if FILL_SOLID_FRACTION * capacity < solid_volume:
            held = FILL_SOLID_FRACTION * capacity / solid_volume
            raise ResponseError("render_error", f"the funnel holds about {held:.0%} of particle_count at insertion: "
                                "make it larger or use fewer particles")
        baffle_half_x, baffle_half_y = 3.0 * out_r, 1.7 * out_r  # wine lees: 100 x 55 mm under a 33-mm outlet
        pull = 2 * baffle_half_x + 2 * r_max  # until the baffle has cleared the outlet
        return {"fill_radius_low_m": low_r, "fill_radius_m": high_r, "fill_bottom_m": z_low, "fill_top_m": z_high,
                "funnel_top_radius_m": top_r, "funnel_outlet_radius_m": out_r, "funnel_bottom_m": outlet,
                "funnel_top_m": outlet + height, "baffle_z_m": outlet - 0.5 * r_max,
                "baffle_half_x_m": baffle_half_x, "baffle_half_y_m": baffle_half_y, "pull_distance_m": pull,
                "baffle_reach_m": baffle_half_x + pull}

    def extra_files(self, spec, ctx) -> dict[str, str]:
        if ctx["funnel"]:
            return {"funnel.stl": frustum_stl(ctx["funnel_outlet_radius_m"], ctx["funnel_top_radius_m"],
                                              ctx["funnel_bottom_m"], ctx["funnel_top_m"], name="funnel"),
                    "baffle.stl": rectangle_stl(-ctx["baffle_half_x_m"], ctx["baffle_half_x_m"],
                                                -ctx["baffle_half_y_m"], ctx["baffle_half_y_m"], ctx["baffle_z_m"],
                                                name="baffle")}
        return {"cylinder.stl": cylinder_stl(spec.conds["cylinder_radius_mm"] * 1e-3, ctx["cylinder_height_m"])}

    def responses(self, raw, spec) -> dict:
        values = raw.values
        ctx = self.context(spec)
        for stage in ("fill_ke", "heap_ke"):
            if stage not in values:
                raise ResponseError("missing_output", f"the deck did not report {stage}")
            if values[stage] >= ctx["ke_tolerance_J"] and spec.conds["settle_mode"] == "kinetic_energy":
                raise ResponseError("not_settled", f"{stage} = {values[stage]:g} J still above the tolerance "
                                    f"{ctx['ke_tolerance_J']:g} J after settle_max_time_s")
        inserted, final = int(values.get("inserted", 0)), int(values.get("final", 0))
        if inserted < spec.conds["particle_count"] * ctx["spheres_per_particle"]:
            raise ResponseError("missing_output", f"only {inserted} of {spec.conds['particle_count']} particles "
                                "fitted in the cylinder")
        lost = inserted - final
        if lost > spec.conds["max_lost_fraction"] * inserted:
            raise ResponseError("lost_particles", f"{lost} of {inserted} particles left the domain "
                                f"(allowed: {spec.conds['max_lost_fraction']:g} of them)")
        dump = raw.file("final.dump")
        if not dump.exists():
            raise ResponseError("missing_output", "final.dump was not written")
        particles = heap.read_dump(dump)[:, 2:6]
        retained = 0
        if ctx["funnel"]:  # particles still in the funnel are not part of the heap
            in_heap = particles[:, 2] < ctx["funnel_bottom_m"]
            retained = int((~in_heap).sum())
            particles = particles[in_heap]
        band = (spec.conds["fit_band_low"], spec.conds["fit_band_high"])
        angles = heap.heap_angles(particles, band)
        flanks = [angles[k] for k in ("left", "right", "front", "back")]
        if not all(np.isfinite(flanks)):
            raise ResponseError("no_response", "too few silhouette points on a flank to fit a line")
        radius, height = heap.radial_profile(particles)
        return {
            "angle_of_repose_deg": float(np.mean(flanks)),
            "solver_steps": float(values.get("steps", float("nan"))),
            "angle_left_deg": angles["left"],
            "angle_right_deg": angles["right"],
            "angle_difference_deg": angles["left"] - angles["right"],
            "heap_height_mm": angles["height"] * 1e3,
            "particles_lost": float(lost),
            "particles_retained": float(retained),
            "surface_profile": Curve.of("radius_mm", "height_mm", radius * 1e3, height * 1e3),
        }
