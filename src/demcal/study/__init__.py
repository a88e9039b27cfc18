"""The study file (`study.toml` in a study folder): loading and validation.

Validation reports every problem at once, each with the file, the field and what is allowed, and
happens before anything runs or is written. A valid study also renders every test's input once in
memory, so a geometry that cannot be built from its conditions is an error before any solver starts.

A package: definitions (the typed study), checker, sections, calibration, guards, loader.
"""
from .definitions import (PLACEHOLDER, STUDY_FILE, CalibrationConfig, CurveMeasurement, ParameterSetting,
                          ScalarMeasurement, Study, TestDef)
from .guards import ALLOW_LARGE
from .loader import load
from .sections import model_problems

__all__ = ["ALLOW_LARGE", "PLACEHOLDER", "STUDY_FILE", "CalibrationConfig", "CurveMeasurement", "ParameterSetting",
           "ScalarMeasurement", "Study", "TestDef", "load", "model_problems"]
