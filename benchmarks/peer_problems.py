"""The calibration problems of the peer benchmark (benchmarks/peer_benchmark.py): each a study, the
parameters calibrated with their box, the observables with their measurement std, and the hidden points.

    smoke   drop + inclined plane on LIGGGHTS, 3 parameters: three nearly one-parameter responses
    heap    repose heaps in two cylinder sizes + inclined-plane sliding + drop on LIGGGHTS, 4 parameters
            coupled through the heaps (particle friction, wall friction, rolling friction, restitution);
            heaps scatter between seeds
    bonded  three-point bending + uniaxial compression + direct tension of a bonded material on YADE,
            4 parameters (bond normal and shear strength, bond normal stiffness, particle friction)

Sizes (why): every tool evaluates hundreds of points per hidden point, so the specimens are as small as
the responses stay meaningful: heaps of 150 and 400 particles of 1.5 mm radius lifted at 0.1 m/s with a
time step of 0.2 Rayleigh times (about 3 s of one core each here), a 16 mm beam and 4 x 8 mm cylinders
of 0.5 mm particles (a few seconds each).

Measurements: the hidden point's model measured on `specimens` seeds (501, 502, ...), as a laboratory
measures specimens. An observable with a stated std (smoke, heap; the drop and the inclined plane are
deterministic, with no specimen scatter to take a std from) is the specimens' mean plus Gaussian noise
of that std. One without (bonded) is reported as a laboratory reports it: each specimen's value with
RELATIVE_STD of preparation and instrument scatter on top of its packing's, their mean, and their
sample std. A bonded
specimen of a few hundred particles scatters 15-35 % between packings in compression: a stated 5 % would
put a 3-seed mean several of its own std from the model's expectation, where no answer verifies (the
hidden point itself did not: max |z| 3.99 on point 1). The truth is inside the model class; whether the
hidden point itself verifies is measured and recorded (method "hidden-point"), not assumed.

Hidden points: a seeded Latin hypercube of HIDDEN_POINTS points over the coded box [-1, 1]^d (one
point in each fifth of every parameter's range, the two outer fifths included).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import tomlkit
from scipy.stats import qmc

from studies import GLASS_BEADS, hertz_mindlin

HIDDEN_POINTS = 5
RELATIVE_STD = 0.05  # a std of None: this fraction of the measured value (the bonded tests' laboratory scatter)
HIDDEN_SEED = 2026  # the Latin hypercube's seed: the hidden points are fixed for every run of the benchmark


@dataclass(frozen=True)
class Problem:
    name: str
    base: str  # study.toml without [parameters] and measurements: material, model, tests and conditions
    fixed: dict[str, float]  # parameters held at a value
    box: dict[str, tuple[float, float]]  # calibrated parameters: (low, high)
    observables: list[tuple[str, str, float | None]]  # (test, observable, measurement std; None: RELATIVE_STD)
    replicates: int  # seeds per point for demcal's methods (the study's [calibration] replicates)
    verify_replicates: int  # fresh seeds the harness verifies every answer on
    budget_points: int  # the most points any tool may evaluate (each point: every test once per seed)
    specimens: int = 3  # the hidden point's seeds behind each measured value (the study states n = 5)
    describe: str = ""
    demcal_methods: dict[str, dict] = field(default_factory=dict)  # record's method name -> [calibration] keys

    @property
    def names(self) -> list[str]:
        return list(self.box)

    def coded(self, values: dict[str, float]) -> np.ndarray:
        return np.array([2.0 * (values[n] - lo) / (hi - lo) - 1.0 for n, (lo, hi) in self.box.items()])

    def actual(self, coded: np.ndarray) -> dict[str, float]:
        return {n: lo + (float(c) + 1.0) / 2.0 * (hi - lo) for (n, (lo, hi)), c in zip(self.box.items(), coded)}

    def hidden_points(self) -> list[dict[str, float]]:
        unit = qmc.LatinHypercube(d=len(self.box), seed=HIDDEN_SEED).random(HIDDEN_POINTS)
        return [self.actual(2.0 * u - 1.0) for u in unit]

    def study_text(self, measured: dict[tuple[str, str], tuple[float, float]] | None, method: str,
                   answer: dict[str, float] | None = None) -> str:
        """The study a user would write: the box calibrated, the measurements ((test, observable) -> (value,
        std); None: placeholders, for the study that makes them) and the [calibration] table of `method`;
        with `answer`, every parameter fixed there and no [calibration] (the verification study)."""
        doc = tomlkit.parse(self.base)
        params = tomlkit.table()
        for name, value in self.fixed.items():
            params[name] = value
        for name, (lo, hi) in self.box.items():
            if answer is None:
                entry = tomlkit.inline_table()
                entry.update({"low": lo, "high": hi})
                params[name] = entry
            else:
                params[name] = float(answer[name])
        doc["parameters"] = params
        for test in doc["tests"]:
            table = tomlkit.table()
            for t, obs, _ in self.observables:
                if t == test["name"]:
                    entry = tomlkit.inline_table()
                    value, sd = measured[(t, obs)] if measured else (1.0, 1.0)
                    entry.update({"value": float(value), "std": float(sd), "n": 5})
                    table[obs] = entry
            test["measurements"] = table
        if answer is not None:
            return tomlkit.dumps(doc)  # nothing to calibrate: compared as it stands
        calibration = tomlkit.table()
        calibration["targets"] = [f"{t}.{o}" for t, o, _ in self.observables]
        calibration["replicates"] = self.replicates
        calibration["verify_replicates"] = self.verify_replicates
        calibration.update(self.demcal_methods.get(method, LEAST_SQUARES))
        doc["calibration"] = calibration
        return tomlkit.dumps(doc)


DOE = {"method": "doe"}  # demcal's default method with its default settings
LEAST_SQUARES = {"method": "least_squares"}

def _test(name: str, geometry: str, solver: str, timeout_s: int, **conditions) -> str:
    """One [[tests]] table of a study, its conditions as given."""
    lines = ["[[tests]]", f"name = {json.dumps(name)}", f"geometry = {json.dumps(geometry)}",
             f"solver = {json.dumps(solver)}", f"timeout_s = {timeout_s}", "[tests.conditions]"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in conditions.items()]
    return "\n".join(lines) + "\n"


DROP = _test("drop", "drop_test", "liggghts", 120, drop_height_mm=20.0)
INCLINE = _test("incline", "inclined_plane", "liggghts", 120, angle_step_deg=0.5, max_angle_deg=40.0)
FAST_HEAP = {"lift_speed_m_s": 0.1, "timestep_rayleigh_fraction": 0.2, "settle_speed_m_s": 0.01}
BONDED_SPECIMEN = {"diameter_mm": 4.0, "length_mm": 8.0, "plate_speed_m_s": 0.005, "density_scaling": 10.0}

SMOKE = Problem(
    name="smoke",
    describe="drop + inclined plane (LIGGGHTS), 3 parameters, deterministic",
    base="[study]\nname = \"peer-smoke\"\n" + GLASS_BEADS + hertz_mindlin('["rolling_resistance"]') + DROP + INCLINE,
    fixed={"restitution_pp": 0.5, "friction_pp": 0.5, "rolling_friction_pp": 0.0},
    box={"restitution_pw": (0.3, 0.8), "friction_pw": (0.2, 0.6), "rolling_friction_pw": (0.0, 0.2)},
    observables=[("drop", "restitution_velocity", 0.01), ("incline", "sliding_onset_angle_deg", 0.5),
                 ("incline", "rolling_onset_angle_deg", 0.5)],
    replicates=1, verify_replicates=2, budget_points=300,
    demcal_methods={"demcal-doe": DOE, "demcal-least-squares": LEAST_SQUARES})

HEAP = Problem(
    name="heap",
    describe="two repose heaps + inclined-plane sliding + drop (LIGGGHTS), 4 coupled parameters, seed scatter",
    base="[study]\nname = \"peer-heap\"\n" + GLASS_BEADS + hertz_mindlin('["rolling_resistance"]')
    + _test("heap_small", "angle_of_repose", "liggghts", 300, particle_count=150, cylinder_radius_mm=10.0,
            **FAST_HEAP)
    + _test("heap_large", "angle_of_repose", "liggghts", 300, particle_count=400, cylinder_radius_mm=15.0,
            **FAST_HEAP)
    + INCLINE + DROP,
    fixed={"restitution_pp": 0.5, "rolling_friction_pw": 0.05},
    box={"friction_pp": (0.2, 0.8), "friction_pw": (0.2, 0.6), "rolling_friction_pp": (0.0, 0.2),
         "restitution_pw": (0.3, 0.8)},
    observables=[("heap_small", "angle_of_repose_deg", 1.0), ("heap_large", "angle_of_repose_deg", 1.0),
                 ("incline", "sliding_onset_angle_deg", 0.5), ("drop", "restitution_velocity", 0.01)],
    replicates=2, verify_replicates=3, budget_points=300,
    demcal_methods={"demcal-doe": DOE, "demcal-least-squares": LEAST_SQUARES})

BONDED = Problem(
    name="bonded",
    describe="three-point bending + uniaxial compression + direct tension (YADE), 4 bond parameters",
    base="[study]\nname = \"peer-bonded\"\n" + """[material]
density_kg_m3 = 2200.0
poisson_ratio = 0.4
youngs_modulus_Pa = 1.0e9
particle_radius_m = 0.0005
[model]
contact_law = "cohesive_frictional"
effects = ["bonds"]
"""
    + _test("bending", "three_point_bending", "yade", 600, tools="rigid", beam_length_mm=16.0, beam_width_mm=2.5,
            beam_height_mm=2.5, span_mm=13.0, punch_speed_m_s=0.005, density_scaling=10.0, max_deflection_mm=1.0)
    + _test("compression", "uniaxial_compression", "yade", 600, **BONDED_SPECIMEN, max_strain=0.06)
    + _test("tension", "direct_tension", "yade", 600, **BONDED_SPECIMEN, max_strain=0.02),
    fixed={"friction_pw": 0.3, "bond_radius_m": 0.0005, "bond_shear_stiffness_N_m3": 5.0e11},
    box={"bond_normal_strength_Pa": (2.0e6, 2.0e7), "bond_shear_strength_Pa": (2.0e6, 2.0e7),
         "bond_normal_stiffness_N_m3": (2.0e11, 2.0e12), "friction_pp": (0.2, 0.8)},
    observables=[("bending", "peak_force_N", None), ("bending", "elastic_slope_N_mm", None),
                 ("compression", "peak_force_N", None), ("compression", "elastic_slope_N_mm", None),
                 ("tension", "peak_force_N", None)],
    replicates=2, verify_replicates=3, budget_points=300, specimens=5,
    demcal_methods={"demcal-doe": DOE, "demcal-least-squares": LEAST_SQUARES})

PROBLEMS = {p.name: p for p in (SMOKE, HEAP, BONDED)}
