"""Study text the benchmarks share: the material and model of the small LIGGGHTS studies (the benchmarks
own their studies; the tests keep theirs)."""

# glass-like beads of 1.5 mm radius with a soft (5 MPa) modulus: fast tiny LIGGGHTS runs
GLASS_BEADS = """[material]
density_kg_m3 = 2500.0
poisson_ratio = 0.3
youngs_modulus_Pa = 5.0e6
particle_radius_m = 0.0015
"""


def hertz_mindlin(effects: str = "[]") -> str:
    """The [model] table of a frictional Hertz-Mindlin model with `effects` (a TOML list)."""
    return f'[model]\ncontact_law = "hertz_mindlin"\neffects = {effects}\n'
