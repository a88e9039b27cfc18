"""Contact laws and the registry of physical effects.

A model is a contact law plus the effects switched on; together they decide which parameters exist.
Effects are data: each names its parameters and the value that means "off", and each solver that
supports it (its adapter says so: solvers/) has a template block `src/demcal/templates/<solver>/effects/<name>.j2`.
"""
from __future__ import annotations

from dataclasses import dataclass

from .params import PARAMETERS, ParameterDef


@dataclass(frozen=True)
class ContactLaw:
    name: str
    description: str
    parameter_names: tuple[str, ...]

    @property
    def parameters(self) -> tuple[ParameterDef, ...]:
        return tuple(PARAMETERS[n] for n in self.parameter_names)


@dataclass(frozen=True)
class Effect:
    name: str
    physics: str  # one sentence
    off_values: dict  # parameter name -> value that means the effect is off
    order: int  # position in the solver's keyword list (LIGGGHTS: cohesion before rolling_friction)
    between_particles_only: bool = False  # acts only between particles: moot in single-particle tests

    @property
    def parameters(self) -> tuple[ParameterDef, ...]:
        return tuple(PARAMETERS[n] for n in self.off_values)


CONTACT_LAWS: dict[str, ContactLaw] = {c.name: c for c in [
    ContactLaw("hertz_mindlin", "Hertz normal + Mindlin (history) tangential, viscous damping from restitution; "
               "YADE bonded tests use CohFrictMat linear springs kn = E*R (YADE has no Hertz law with bonds)",
               ("friction_pp", "friction_pw", "restitution_pp", "restitution_pw")),
    ContactLaw("cohesive_frictional",
               "YADE CohFrictMat: linear springs kn = E*R (ks = poisson*kn), Coulomb friction, optional bonds",
               ("friction_pp", "friction_pw")),
]}

EFFECTS: dict[str, Effect] = {e.name: e for e in [
    Effect("cohesion", "Particles attract at contact with a force proportional to the contact area "
           "(simplified JKR, LIGGGHTS sjkr; YADE: adhesion of every new contact, the same force at the typical "
           "overlap).",
           {"cohesion_energy_density_J_m3": 0.0}, order=10),
    Effect("rolling_resistance", "A torque opposes relative rolling of touching particles "
           "(LIGGGHTS epsd2 elastic-plastic spring-dashpot; YADE CohFrictMat moment law with etaRoll), "
           "standing in for particle shape and roughness.",
           {"rolling_friction_pp": 0.0, "rolling_friction_pw": 0.0}, order=20),
    Effect("bonds", "Neighbouring particles are glued by bonds (EDEM BondingV2 parameters) that carry normal "
           "and shear force until the stress on the bonded disk exceeds its strength, then break for good.",
           {"bond_normal_stiffness_N_m3": 0.0, "bond_shear_stiffness_N_m3": 0.0,
            "bond_normal_strength_Pa": 0.0, "bond_shear_strength_Pa": 0.0, "bond_radius_m": 0.0},
           order=10,
           between_particles_only=True),
    Effect("bond_moment", "Bonds also resist bending and twisting (moment transfer, YADE CohFrictMat moment law), "
           "elastic: YADE 2023.02a has no moment strength, bonds still break by force.",
           {"bond_rolling_stiffness_ratio": 0.0, "bond_twisting_stiffness_ratio": 0.0}, order=11,
           between_particles_only=True),
    Effect("bond_strength_scatter", "Each bond's strength is drawn from a Weibull distribution of mean 1 times "
           "the nominal strength, so a specimen has weak spots (strength scatter of natural materials).",
           {"bond_strength_cov": 0.0}, order=12, between_particles_only=True),
    Effect("size_distribution", "Particles come in several sizes (a uniform spread around the material radius, or "
           "the material's sieve table) instead of one, which changes packing, flow and heap shape.",
           {"particle_radius_spread": 0.0}, order=30),
    Effect("particle_shape", "Particles are elongated rigid clumps of two overlapping spheres (LIGGGHTS "
           "multisphere, YADE clumps) instead of spheres: they interlock and resist rolling.",
           {"particle_aspect_ratio": 1.0}, order=31),
]}


@dataclass(frozen=True)
class Model:
    contact_law: str
    effects: tuple[str, ...]

    @property
    def parameter_defs(self) -> dict[str, ParameterDef]:
        defs = {p.name: p for p in CONTACT_LAWS[self.contact_law].parameters}
        for name in self.effects:
            defs.update({p.name: p for p in EFFECTS[name].parameters})
        return defs

    def ordered_effects(self) -> list[Effect]:
        return sorted((EFFECTS[n] for n in self.effects), key=lambda e: e.order)
