"""Shear (YADE): a bonded branch on two supports cut by a blade between them (the Caragana
verification test: tool 1.5 mm thick). The same loading scheme as three-point bending, but the
supports sit right beside the blade (`clearance_mm` away), so the specimen fails in double shear.
The blade pushes the top particles within half its thickness of mid-span; its 150-degree edge is not
modelled (the blade acts on the particles it covers). Responses as bending, plus the mean shear
stress on the two planes, F / (2 A).
"""
from __future__ import annotations

import math

from .base import Condition, ConditionsView, Observable, ResponseError, register
from .three_point_bending import ThreePointBending


@register
class Shear(ThreePointBending):
    name = "shear"
    description = "bonded branch on two close supports cut by a blade between them (double shear)"
    conditions = tuple(c for c in ThreePointBending.conditions if c.name not in ("span_mm", "cross_section")) + (
        Condition("cross_section", "", "round", "round branch (diameter = beam_height_mm) or rectangular",
                  choices=("round", "rectangular")),
        Condition("blade_thickness_mm", "mm", 1.5, "thickness of the cutting blade (Caragana: 1.5)", 0.1, 100.0),
        Condition("clearance_mm", "mm", 0.25, "gap between the blade and each support", 0.0, 100.0),
        Condition("support_width_mm", "mm", 3.0, "width of each support along the specimen", 0.1, 100.0),
    )
    observables = ThreePointBending.observables + (
        Observable("peak_shear_stress_MPa", "MPa", "peak force / (2 x cross-section): two shear planes"),
    )
    first_measurements = ("peak_shear_stress_MPa",)
    first_calibrated = ("bond_shear_strength_Pa",)
    tiny_conditions = {"beam_length_mm": 12.0, "beam_width_mm": 3.0, "beam_height_mm": 3.0, "punch_speed_m_s": 0.02,
                       "density_scaling": 10.0, "max_deflection_mm": 1.0, "blade_thickness_mm": 1.5}

    def template_name(self, solver: str) -> str:
        return "three_point_bending.j2"

    def context(self, spec) -> dict:
        c = spec.conds
        r = spec.mat["particle_radius_m"]
        blade, gap, support = c["blade_thickness_mm"], c["clearance_mm"], c["support_width_mm"]
        span_mm = blade + 2 * gap + support  # support centre to support centre
        if span_mm + support >= c["beam_length_mm"]:
            raise ResponseError("render_error", "the blade and both supports do not fit on beam_length_mm")
        if blade * 1e-3 < r:
            raise ResponseError("render_error", "blade_thickness_mm must be at least one particle radius")
        ctx = super().context(ConditionsView(spec, span_mm=span_mm))
        ctx.update({"support_half_width_m": 0.5 * support * 1e-3, "punch_half_width_m": 0.5 * blade * 1e-3})
        return ctx

    def responses(self, raw, spec) -> dict:
        out = super().responses(raw, spec)
        c = spec.conds
        d, w = c["beam_height_mm"] * 1e-3, c["beam_width_mm"] * 1e-3
        area = math.pi * d * d / 4 if c["cross_section"] == "round" else d * w
        out["peak_shear_stress_MPa"] = out["peak_force_N"] / (2 * area) / 1e6
        return out
