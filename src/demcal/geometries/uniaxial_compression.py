"""Compression of a bonded cylinder between plates (YADE): axial (UCS-like, a rock or cemented
specimen standing on its end) or radial (the Caragana branch lying between plates). The plates act
on the specimen's end particles (bonded, frictionless platens): YADE's infinite walls lost contact
with the moving specimen in 2023.02a tests, the particle platens do not.

Responses: force-displacement curve, peak force, displacement at peak, elastic slope, work to peak,
peak stress (axial: force over the cross-section) and strain at peak, bonds broken, and the
quasi-static check (bottom reaction / top force at the peak).
"""
from __future__ import annotations

import math

import numpy as np

from ..core.curve import Curve
from ..responses import curves
from .base import Condition, ConditionsView, FinalState, Geometry, Observable, ResponseError, register
from .common import bond_contacts_condition, tools_condition
from .three_point_bending import quasi_static_warning


@register
class UniaxialCompression(Geometry):
    name = "uniaxial_compression"
    description = "bonded cylinder compressed between plates, standing (axial) or lying (radial)"
    timestep_condition = "timestep_safety"
    required_effects = ("bonds",)
    unsupported_effects = ("particle_shape", "size_distribution", "cohesion")  # built from spheres of the material radius
    final_state = FinalState("final_spheres.vtk", "broken_bonds", "the specimen after the test, coloured by the bonds each particle lost")
    reveals = {"bonds": ("peak_force_N", "elastic_slope_N_mm", "strain_at_peak", "force_displacement"),
               "bond_moment": ("peak_force_N", "elastic_slope_N_mm", "force_displacement"),
               "bond_strength_scatter": ("peak_force_N", "strain_at_peak", "work_to_peak_mJ", "force_displacement")}
    conditions = (
        bond_contacts_condition(),
        tools_condition("plates"),
        Condition("orientation", "", "axial", "axial: standing on its end; radial: lying on its side",
                  choices=("axial", "radial")),
        Condition("diameter_mm", "mm", 10.0, "specimen diameter", 0.5, 1000.0),
        Condition("length_mm", "mm", 20.0, "specimen length (height when axial)", 0.5, 2000.0),
        Condition("plate_speed_m_s", "m/s", 0.005, "constant speed of the top plate", 1e-6, 100.0),
        Condition("density_scaling", "1", 1.0, "particle density multiplier (speeds up; check quasi-statics)",
                  1.0, 1e6),
        Condition("max_strain", "1", 0.03, "stop at this displacement / specimen size", 1e-4, 0.5),
        Condition("stop_force_fraction", "1", 0.5, "stop once the force falls below this fraction of the peak",
                  0.0, 1.0),
        Condition("radius_spread", "1", 0.2, "relative spread of particle radii in the packing (rRelFuzz)", 0.0, 0.5),
        Condition("spheres_in_cell", "1", 400, "periodic cell size of randomDensePack", 50, 20000, integer=True),
        Condition("contact_radius_ratio", "1", 1.2, "bonds join particles whose spheres enlarged by this ratio "
                  "overlap (EDEM's contact radius / radius; the shell paper: 0.6 / 0.5)", 1.0, 2.0),
        Condition("platen_depth_radii", "1", 3.0, "particles this close (in radii) to the top or bottom are "
                  "driven by / held at the plates", 0.1, 10.0),
        Condition("numerical_damping", "1", 0.2, "YADE local (non-viscous) damping", 0.0, 0.99),
        Condition("timestep_safety", "1", 0.5, "time step as a fraction of the P-wave critical step", 0.01, 1.0),
        Condition("curve_points", "1", 400, "recorded points up to max_strain", 10, 100000, integer=True),
    )
    observables = (
        Observable("peak_force_N", "N", "highest plate force"),
        Observable("displacement_at_peak_mm", "mm", "plate displacement at the peak force"),
        Observable("elastic_slope_N_mm", "N/mm", "slope of the pre-peak segment, 10-50 % of the peak"),
        Observable("work_to_peak_mJ", "mJ", "area under the curve up to the peak"),
        Observable("peak_stress_MPa", "MPa", "peak force / cross-section (axial only; radial: force / (D L))"),
        Observable("strain_at_peak", "1", "displacement at peak / specimen size along the load"),
        Observable("quasi_static_ratio", "1", "bottom reaction / top force at the peak (1 = quasi-static)"),
        Observable("bonds_broken_fraction", "1", "fraction of the initial bonds broken at the end"),
        Observable("force_displacement", "N", "plate force against plate displacement", curve=True),
    )
    direction = 1  # the top plate moves down

    def template_name(self, solver: str) -> str:
        return "uniaxial_compression.j2"

    first_measurements = ("peak_force_N", "elastic_slope_N_mm")
    first_calibrated = ("bond_normal_strength_Pa", "bond_normal_stiffness_N_m3")
    tiny_conditions = {"diameter_mm": 5.0, "length_mm": 10.0, "density_scaling": 10.0, "spheres_in_cell": 200}

    def _along_load(self, c) -> float:
        return (c["length_mm"] if c["orientation"] == "axial" else c["diameter_mm"]) * 1e-3

    def specimen_volume_m3(self, spec) -> float:
        return math.pi / 4.0 * spec.conds["diameter_mm"] ** 2 * spec.conds["length_mm"] * 1e-9

    def context(self, spec) -> dict:
        c, r = spec.conds, spec.mat["particle_radius_m"]
        if c["diameter_mm"] * 1e-3 < 4 * r:
            raise ResponseError("render_error", "diameter_mm must be at least 4 particle radii")
        return {"diameter_m": c["diameter_mm"] * 1e-3, "length_m": c["length_mm"] * 1e-3,
                "max_displacement_m": c["max_strain"] * self._along_load(c), "direction": self.direction,
                "orientation": c["orientation"], "rigid_tools": c.get("tools", "particles") == "rigid"}

    def responses(self, raw, spec) -> dict:
        c = spec.conds
        d = raw.series.get("displacement_m", np.zeros(0)) * 1e3
        force = raw.series.get("plate_force_N", np.zeros(0))
        reaction = raw.series.get("support_force_N", np.zeros(0))
        if d.size < 3:
            raise ResponseError("missing_output", "fewer than 3 recorded points on the force curve")
        if curves.peak(d, force)[2] <= 0:
            raise ResponseError("no_response", "the plate never carried a positive force")
        result = curves.loading_test(d, force, reaction)
        area = (math.pi * (c["diameter_mm"] * 1e-3) ** 2 / 4 if c["orientation"] == "axial"
                else c["diameter_mm"] * c["length_mm"] * 1e-6)
        height = raw.values.get("specimen_height_m", self._along_load(c))
        return {**result, "peak_stress_MPa": result["peak_force_N"] / area / 1e6,
                "strain_at_peak": result["displacement_at_peak_mm"] * 1e-3 / height,
                "bonds_broken_fraction": curves.broken_fraction(raw.values),
                "force_displacement": Curve.of("displacement_mm", "force_N", d, force)}

    def warnings(self, responses) -> list[str]:
        return quasi_static_warning(responses)


@register
class DirectTension(UniaxialCompression):
    """The same bonded cylinder pulled apart: the end particles are bonded to the grips (the
    specimen's own end layers), the top grip moves up. Responses as for compression, with the force
    counted positive in tension; peak_stress_MPa is the tensile strength."""

    name = "direct_tension"
    description = "bonded cylinder pulled apart by its end particles (direct tension)"
    direction = -1
    conditions = tuple(
        Condition(c.name, c.unit, c.default, c.description.replace("top plate", "top grip"), c.lower, c.upper,
                  c.integer, c.choices) if c.name != "max_strain" else
        Condition("max_strain", "1", 0.01, "stop at this elongation / specimen length", 1e-4, 0.5)
        for c in UniaxialCompression.conditions if c.name not in ("orientation", "tools"))  # grips glued to the ends
    # an axial pull barely bends the bonds: bond moment hardly shows, strength scatter does
    reveals = {"bonds": ("peak_force_N", "elastic_slope_N_mm", "force_displacement"),
               "bond_strength_scatter": ("peak_force_N", "strain_at_peak", "force_displacement")}
    observables = tuple(
        Observable(o.name, o.unit, o.description.replace("plate", "grip").replace("bottom reaction / top force",
                                                                                   "bottom grip / top grip force"),
                   o.curve) for o in UniaxialCompression.observables)

    def _along_load(self, c) -> float:
        return c["length_mm"] * 1e-3

    def context(self, spec) -> dict:
        return super().context(ConditionsView(spec, orientation="axial"))  # tension specimens stand on their end

    def responses(self, raw, spec) -> dict:
        return super().responses(raw, ConditionsView(spec, orientation="axial"))
