"""Three-point bending of a bonded beam (YADE): the shell paper's strip test.

Responses: force-displacement curve, peak force (the first crack: the first force the curve then falls
from by `first_crack_drop`), displacement at peak, elastic slope (least-squares line through the pre-peak
segment between 10 % and 50 % of the peak), work to peak, and the quasi-static check: support reaction /
punch force at the peak (1 when inertia is negligible; below 0.9 the loading is too fast for the density).

The peak is the first crack, not the highest force of the stroke: a beam on rigid bars can crack, carry
load again on its crushed contacts and end the stroke above its first-crack force. Which of the two is
higher then changes from seed to seed, and the displacement at peak and the slope read below it jump
with it.
"""
from __future__ import annotations

import numpy as np

from ..core.curve import Curve
from ..responses import curves
from .base import Condition, FinalState, Geometry, Observable, ResponseError, register
from .common import bond_contacts_condition, tools_condition

QUASI_STATIC_MIN = 0.9


@register
class ThreePointBending(Geometry):
    name = "three_point_bending"
    description = "bonded beam on two supports loaded at mid-span by a punch at constant speed"
    timestep_condition = "timestep_safety"
    required_effects = ("bonds",)
    unsupported_effects = ("particle_shape", "size_distribution", "cohesion")  # built from spheres of the material radius
    final_state = FinalState("final_spheres.vtk", "broken_bonds", "the specimen after the test, coloured by the bonds each particle lost")
    reveals = {"bonds": ("peak_force_N", "elastic_slope_N_mm", "displacement_at_peak_mm", "force_displacement"),
               "bond_moment": ("peak_force_N", "elastic_slope_N_mm", "force_displacement"),
               "bond_strength_scatter": ("peak_force_N", "displacement_at_peak_mm", "work_to_peak_mJ",
                                         "force_displacement")}
    conditions = (
        bond_contacts_condition(),
        tools_condition("supports and the punch"),
        Condition("cross_section", "", "rectangular", "rectangular strip (the shell paper) or round beam (a branch, "
                  "diameter = beam_height_mm)", choices=("rectangular", "round")),
        Condition("packing_jitter", "1", 0.02, "each grain of the hexagonal packing shifted and resized by up to this "
                  "fraction of its radius (seeded: replicates differ, cracks need not follow lattice planes; 0 = a "
                  "perfect lattice)", 0.0, 0.02),
        Condition("beam_length_mm", "mm", 60.0, "beam length (along x)", 1.0, 2000.0),
        Condition("beam_width_mm", "mm", 6.0, "beam width (along y)", 0.5, 500.0),
        Condition("beam_height_mm", "mm", 3.0, "beam thickness in the loading direction (z)", 0.5, 500.0),
        Condition("span_mm", "mm", 50.0, "distance between the supports", 1.0, 2000.0),
        Condition("punch_speed_m_s", "m/s", 0.05, "constant punch speed", 1e-6, 100.0),
        Condition("density_scaling", "1", 1.0, "particle density multiplier (speeds up; check quasi-statics)",
                  1.0, 1e6),
        Condition("max_deflection_mm", "mm", 5.0, "stop at this punch displacement", 0.001, 100.0),
        Condition("stop_force_fraction", "1", 0.3, "stop once the force falls below this fraction of the peak",
                  0.0, 1.0),
        Condition("first_crack_drop", "1", 0.1, "the peak is the first force the curve then falls from by this "
                  "fraction (the first crack; 1 = the highest force of the stroke). A first crack of the bonded "
                  "strip dropped the force by 15-100 %, seed noise by up to 5 %", 0.01, 1.0),
        Condition("numerical_damping", "1", 0.2, "YADE local (non-viscous) damping", 0.0, 0.99),
        Condition("timestep_safety", "1", 0.5, "time step as a fraction of the P-wave critical step",
                  0.01, 1.0),
        Condition("curve_points", "1", 400, "recorded points up to max_deflection_mm", 10, 100000, integer=True),
    )
    observables = (
        Observable("peak_force_N", "N", "flexural load at the first crack (first_crack_drop)"),
        Observable("displacement_at_peak_mm", "mm", "punch displacement at the peak force"),
        Observable("elastic_slope_N_mm", "N/mm", "slope of the pre-peak segment, 10-50 % of the peak"),
        Observable("work_to_peak_mJ", "mJ", "area under the curve up to the peak"),
        Observable("quasi_static_ratio", "1", "support reaction / punch force at the peak (1 = quasi-static)"),
        Observable("bonds_broken_fraction", "1", "fraction of the initial bonds broken at the end"),
        Observable("force_displacement", "N", "punch force against punch displacement", curve=True),
    )
    first_measurements = ("peak_force_N", "elastic_slope_N_mm")
    first_calibrated = ("bond_normal_strength_Pa", "bond_normal_stiffness_N_m3")
    tiny_conditions = {"beam_length_mm": 20.0, "beam_width_mm": 3.0, "beam_height_mm": 3.0, "span_mm": 16.0,
                       "punch_speed_m_s": 0.02, "density_scaling": 10.0, "max_deflection_mm": 1.0}

    def context(self, spec) -> dict:
        c = spec.conds
        r = spec.mat["particle_radius_m"]
        for dim in ("beam_width_mm", "beam_height_mm"):
            if c[dim] * 1e-3 < 2 * r:
                raise ResponseError("render_error", f"{dim} is smaller than one particle diameter")
        if c["span_mm"] >= c["beam_length_mm"]:
            raise ResponseError("render_error", "span_mm must be shorter than beam_length_mm")
        return {"length_m": c["beam_length_mm"] * 1e-3, "width_m": c["beam_width_mm"] * 1e-3,
                "height_m": c["beam_height_mm"] * 1e-3, "span_m": c["span_mm"] * 1e-3,
                "max_deflection_m": c["max_deflection_mm"] * 1e-3, "rigid_tools": c["tools"] == "rigid",
                # line supports and a line punch: the particles within one radius of each line
                "support_half_width_m": 1.01 * r, "punch_half_width_m": 1.01 * r}

    def specimen_volume_m3(self, spec) -> float:
        c = spec.conds
        return c["beam_length_mm"] * c["beam_width_mm"] * c["beam_height_mm"] * 1e-9

    def responses(self, raw, spec) -> dict:
        d = raw.series.get("displacement_m", np.zeros(0)) * 1e3
        force = raw.series.get("punch_force_N", np.zeros(0))
        reaction = raw.series.get("support_force_N", np.zeros(0))
        if d.size < 3:
            raise ResponseError("missing_output", "fewer than 3 recorded points on the force curve")
        if curves.peak(d, force)[2] <= 0:
            raise ResponseError("no_response", "the punch never carried a positive force")
        return {
            **curves.loading_test(d, force, reaction, spec.conds["first_crack_drop"]),
            "bonds_broken_fraction": curves.broken_fraction(raw.values),
            "force_displacement": Curve.of("displacement_mm", "force_N", d, force),
        }

    def warnings(self, responses) -> list[str]:
        return quasi_static_warning(responses)


def quasi_static_warning(responses) -> list[str]:
    ratio = responses.get("quasi_static_ratio")
    if ratio is not None and not (QUASI_STATIC_MIN <= ratio <= 1 / QUASI_STATIC_MIN):
        return [f"quasi-static check: support reaction / loading force at the peak = {ratio:.2f} "
                f"(outside [{QUASI_STATIC_MIN}, {1 / QUASI_STATIC_MIN:.2f}]): load slower or scale density less"]
    return []
