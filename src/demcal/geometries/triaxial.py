"""Drained triaxial compression (YADE), the cemented-sand thesis test.

A prismatic specimen width x width x height between six frictionless rigid plates (YADE's
TriaxialStressController; the thesis's cylinder with a flexible membrane is approximated by a prism
of the same height-to-width ratio). Isotropic compaction by the plates to the confining pressure;
with `bonds` the packing is then cemented; then strain-controlled axial loading at constant
confining pressure. Responses: deviator stress and volumetric strain against axial strain, the peak
(failure) point, the failure stress sigma_1 = q + sigma_3, the initial modulus, the porosity after
compaction, and a quasi-static check (bottom / top plate stress at the peak).
"""
from __future__ import annotations

import math

import numpy as np

from ..core.curve import Curve
from ..responses import curves
from .base import Condition, FinalState, Geometry, Observable, ResponseError, register
from .three_point_bending import quasi_static_warning


@register
class Triaxial(Geometry):
    name = "triaxial"
    description = "drained triaxial compression of a prism between six plates, at constant confining pressure"
    conditions = (
        Condition("width_mm", "mm", 38.0, "specimen width (x and z)", 1.0, 2000.0),
        Condition("height_mm", "mm", 76.0, "specimen height (y, the axial direction)", 1.0, 4000.0),
        Condition("confining_pressure_kPa", "kPa", 1000.0, "confining pressure sigma_3", 0.1, 1e6),
        Condition("axial_strain_rate_s", "1/s", 0.2, "axial strain rate of the loading", 1e-6, 100.0),
        Condition("max_axial_strain", "1", 0.1, "stop at this axial strain", 0.001, 0.5),
        Condition("radius_spread", "1", 0.3, "relative spread of particle radii around the material radius", 0.0, 0.9),
        Condition("initial_solid_fraction", "1", 0.3, "solid fraction of the loose cloud before compaction",
                  0.05, 0.55),
        Condition("contact_radius_ratio", "1", 1.2, "with bonds: bond particles whose spheres enlarged by this "
                  "ratio overlap", 1.0, 2.0),
        Condition("balance_tolerance", "1", 0.01, "compaction ends when YADE's unbalanced force is below this",
                  1e-5, 1.0),
        Condition("numerical_damping", "1", 0.2, "YADE local (non-viscous) damping", 0.0, 0.99),
        Condition("curve_points", "1", 300, "recorded points up to max_axial_strain", 10, 100000, integer=True),
    )
    final_state = FinalState("final_spheres.vtk", "displacement_mm", "the specimen at the end of loading, coloured by displacement since the start of loading (mm)")
    reveals = {"cohesion": ("peak_deviator_kPa", "failure_stress_kPa", "deviator_curve"),
               "rolling_resistance": ("peak_deviator_kPa", "failure_stress_kPa", "volumetric_strain_at_peak",
                                      "deviator_curve", "volumetric_curve"),
               "particle_shape": ("peak_deviator_kPa", "failure_stress_kPa", "volumetric_strain_at_peak",
                                  "initial_modulus_MPa", "porosity", "deviator_curve", "volumetric_curve"),
               "size_distribution": ("porosity", "initial_modulus_MPa", "volumetric_curve"),
               "bonds": ("peak_deviator_kPa", "initial_modulus_MPa", "deviator_curve"),
               "bond_strength_scatter": ("peak_deviator_kPa", "axial_strain_at_peak", "deviator_curve")}
    observables = (
        Observable("peak_deviator_kPa", "kPa", "highest deviator stress q = sigma_1 - sigma_3"),
        Observable("axial_strain_at_peak", "1", "axial strain at the peak deviator"),
        Observable("failure_stress_kPa", "kPa", "sigma_1 at the peak: q_peak + sigma_3"),
        Observable("initial_modulus_MPa", "MPa", "slope of q against axial strain, 10-50 % of the peak"),
        Observable("volumetric_strain_at_peak", "1", "volumetric strain at the peak (compression positive)"),
        Observable("porosity", "1", "porosity after isotropic compaction"),
        Observable("quasi_static_ratio", "1", "bottom / top plate stress at the peak (1 = quasi-static)"),
        Observable("bonds_broken_fraction", "1", "with bonds: fraction broken at the end"),
        Observable("deviator_curve", "kPa", "deviator stress against axial strain", curve=True),
        Observable("volumetric_curve", "1", "volumetric strain against axial strain", curve=True),
    )
    first_measurements = ("peak_deviator_kPa", "initial_modulus_MPa")
    first_calibrated = ("friction_pp",)
    tiny_conditions = {"width_mm": 8.0, "height_mm": 16.0, "confining_pressure_kPa": 100.0,
                       "max_axial_strain": 0.05, "axial_strain_rate_s": 0.2}

    def specimen_volume_m3(self, spec) -> float:
        return spec.conds["width_mm"] ** 2 * spec.conds["height_mm"] * 1e-9

    def context(self, spec) -> dict:
        c, r = spec.conds, spec.mat["particle_radius_m"]
        width, height = c["width_mm"] * 1e-3, c["height_mm"] * 1e-3
        if width < 6 * r:
            raise ResponseError("render_error", "width_mm must be at least 6 particle radii")
        count = int(c["initial_solid_fraction"] * width * width * height / (4 / 3 * math.pi * r**3))
        clumps = "particle_shape" in spec.effects and spec.params["particle_aspect_ratio"] > 1.0
        if clumps and "size_distribution" in spec.effects:
            raise ResponseError("render_error", "the triaxial test builds clumps of one size: particle_shape and "
                                "size_distribution cannot be combined")
        psd = None  # size_distribution: a sieve table (YADE psd) or a spread (overrides radius_spread)
        spread = c["radius_spread"]
        if "size_distribution" in spec.effects:
            sieve = spec.mat.get("sieve")
            if sieve:
                scale = sieve.get("scale", 1.0)
                psd = {"sizes_m": [d * 1e-3 * scale for d in sieve["sizes_mm"]],
                       "cumulative": [p / 100.0 for p in sieve["passing_percent"]]}
            else:
                spread = spec.params["particle_radius_spread"]
        return {"psd": psd, "radius_fuzz": spread, "clumps": clumps, "clump_offset_m": r * (spec.params.get("particle_aspect_ratio", 1.0) - 1.0),
                "width_m": width, "height_m": height, "confining_Pa": c["confining_pressure_kPa"] * 1e3,
                "cloud_count": max(count, 10), "plate_max_speed_m_s": 1.0,
                "max_compaction_checks": 400}

    def responses(self, raw, spec) -> dict:
        strain = raw.series.get("axial_strain", np.zeros(0))
        q = raw.series.get("deviator_Pa", np.zeros(0)) / 1e3
        vol = raw.series.get("volumetric_strain", np.zeros(0))
        ratio = raw.series.get("bottom_over_top", np.zeros(0))
        if strain.size < 5:
            raise ResponseError("missing_output", "fewer than 5 recorded points on the deviator curve")
        i, e_peak, q_peak = curves.peak(strain, q)
        if q_peak <= 0:
            raise ResponseError("no_response", "the deviator stress never became positive")
        sigma3 = raw.values["confining_Pa"] / 1e3
        window = slice(max(0, i - 2), i + 3)
        return {
            "peak_deviator_kPa": q_peak, "axial_strain_at_peak": e_peak, "failure_stress_kPa": q_peak + sigma3,
            "initial_modulus_MPa": curves.elastic_slope(strain, q) / 1e3,
            "volumetric_strain_at_peak": float(vol[i]), "porosity": float(raw.values["porosity"]),
            "quasi_static_ratio": float(np.mean(ratio[window])),
            "bonds_broken_fraction": curves.broken_fraction(raw.values),
            "deviator_curve": Curve.of("axial_strain", "deviator_kPa", strain, q),
            "volumetric_curve": Curve.of("axial_strain", "volumetric_strain", strain, vol),
        }

    def warnings(self, responses) -> list[str]:
        return quasi_static_warning(responses)
