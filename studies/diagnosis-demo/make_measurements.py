"""Make this study's synthetic measurements (run once; the numbers are already in study.toml).

The "laboratory" is the real LIGGGHTS with rolling resistance switched on, a model the study starts
without: friction_pp 0.5, friction_pw 0.4, rolling_friction_pp 0.1, rolling_friction_pw 0.1, averaged
over seeds 501-503, plus Gaussian noise of the stated std (numpy seed 7).

    .venv/bin/python studies/diagnosis-demo/make_measurements.py
"""
from dataclasses import replace
from pathlib import Path

from demcal.diagnosis.synthetic import synthetic_measurements
from demcal.study import load

HIDDEN = {"friction_pp": 0.5, "friction_pw": 0.4, "rolling_friction_pp": 0.1, "rolling_friction_pw": 0.1}
STDS = {("heap", "angle_of_repose_deg"): 1.0, ("incline", "sliding_onset_angle_deg"): 0.5,
        ("incline", "rolling_onset_angle_deg"): 0.5}

if __name__ == "__main__":
    study = load(Path(__file__).parent).with_effect("rolling_resistance")
    study = replace(study, folder=Path("/tmp/demcal-hidden-truth"))  # the truth's runs stay out of this study
    values = {**study.parameter_values(), **HIDDEN}
    for (test, observable), value in synthetic_measurements(study, values, STDS, noise_seed=7).items():
        print(f"{test}.{observable} = {value:.3f} ± {STDS[(test, observable)]}")
