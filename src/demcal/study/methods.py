"""What each calibration method reads from the study file: one entry per method.

A method's entry names its sub-tables of [calibration] and, for each setting, the kind the checker
enforces, its allowed values or range, and its default. The study floor checks a method's settings from
this entry alone; the method's engine (calibrate/, one floor up) declares which entry it implements, and
calibrate/registry.py lists the engines. Adding a method: one entry here, one engine there.
"""
from __future__ import annotations

from dataclasses import dataclass

from .definitions import Bound


@dataclass(frozen=True)
class Setting:
    kind: str  # "choice", "int", "number" or "string"
    allowed: object  # the choices (a tuple) or the Bound of a number; None for a string
    default: object


@dataclass(frozen=True)
class MethodSettings:
    name: str  # [calibration] method = name
    tables: dict[str, dict[str, Setting]]  # sub-table of [calibration] -> its settings
    fits_curves: bool = False  # may target a measured curve, not only scalars


ALPHA = Bound(0.0, 0.5, lower_open=True)
TOLERANCE_Z = Bound(0.0, 10.0, lower_open=True)
SCREENING_DESIGNS = ("plackett_burman", "full_factorial", "fractional_factorial")
RSM_DESIGNS = ("box_behnken", "central_composite")
CCD_FACES = ("face_centred", "inscribed", "circumscribed")
OPTUNA_SAMPLERS = ("tpe", "cmaes", "gp", "random", "qmc")

DOE = MethodSettings("doe", {
    "screening": {"design": Setting("choice", SCREENING_DESIGNS, "plackett_burman"),
                  "runs": Setting("int", Bound(0.0, 1000.0), 0), "centre": Setting("int", Bound(0.0, 50.0), 1),
                  "alpha": Setting("number", ALPHA, 0.1), "generators": Setting("string", None, "")},
    "ascent": {"step": Setting("number", Bound(0.0, 5.0, lower_open=True), 0.5),
               "max_steps": Setting("int", Bound(1.0, 50.0), 6)},
    "rsm": {"design": Setting("choice", RSM_DESIGNS, "box_behnken"),
            "face": Setting("choice", CCD_FACES, "face_centred"), "centre": Setting("int", Bound(1.0, 50.0), 3),
            "alpha": Setting("number", ALPHA, 0.05),
            "model": Setting("choice", ("linear", "interaction", "quadratic"), "quadratic"),
            "rounds": Setting("int", Bound(1.0, 10.0), 3)},
})

LEAST_SQUARES = MethodSettings("least_squares", {"least_squares": {
    "step": Setting("number", Bound(0.01, 1.0), 0.2), "trust": Setting("number", Bound(0.02, 2.0), 0.5),
    "max_iterations": Setting("int", Bound(1.0, 100.0), 20), "tolerance_z": Setting("number", TOLERANCE_Z, 1.0),
    "max_runs": Setting("int", Bound(1.0, 1e6), 400)}})

OPTUNA = MethodSettings("optuna", {"optuna": {
    "sampler": Setting("choice", OPTUNA_SAMPLERS, "tpe"), "seed": Setting("int", Bound(0.0, 2.0**31), 0),
    "trials": Setting("int", Bound(1.0, 1e6), 50), "storage": Setting("string", None, ""),
    "curve_objective": Setting("choice", ("rmse", "thesis"), "rmse"), "w1": Setting("number", Bound(0.0), 300.0),
    "w2": Setting("number", Bound(0.0), 10.0), "tolerance_z": Setting("number", TOLERANCE_Z, 1.0),
    "max_runs": Setting("int", Bound(1.0, 1e7), 2000), "patience": Setting("int", Bound(0.0, 1e6), 0),
    "seed_trials": Setting("int", Bound(0.0, 1e5), 0)}}, fits_curves=True)

SURROGATE = MethodSettings("surrogate", {"surrogate": {
    "design": Setting("choice", ("latin_hypercube", "sobol", "central_composite", "store"), "latin_hypercube"),
    "samples": Setting("int", Bound(4.0, 1e5), 30), "centre": Setting("int", Bound(0.0, 50.0), 3),
    "seed": Setting("int", Bound(0.0, 2.0**31), 0), "iterations": Setting("int", Bound(1.0, 100.0), 3),
    "tolerance_z": Setting("number", TOLERANCE_Z, 1.0)}})

METHODS: dict[str, MethodSettings] = {m.name: m for m in (DOE, LEAST_SQUARES, OPTUNA, SURROGATE)}
DEFAULT_METHOD = "doe"

