"""Report pieces without solvers: the ANOVA table in Design-Expert's layout on the shell paper's
published screening (its F values and significance words), the page's self-containment."""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from demcal.calibrate.anova import analyze
from demcal.report import tables
from demcal.report.page import Section, page_html, table_html

REFERENCE = Path(__file__).parent / "golden"  # the two published tables, as the example studies hold them


def test_anova_table_in_design_expert_layout_on_the_shell_screening():
    raw = pd.read_csv(REFERENCE / "shell_bending_pb.csv", comment="#")
    factors = ["X1", "X2", "X3", "X4", "X5"]
    coded = raw.copy()
    for f in factors:  # the published levels are the design's -1 / +1
        lo, hi = raw[f].min(), raw[f].max()
        coded[f] = (2 * raw[f] - lo - hi) / (hi - lo)
    anova = analyze(coded, "F_max", factors, "linear").to_json()
    frame = tables.anova_table(anova)
    rows = frame.set_index("Source")
    assert list(frame.columns) == ["Source", "Sum of Squares", "df", "Mean Square", "F-value", "p-value", ""]
    assert list(rows.index) == ["Model", *factors, "Residual", "Cor Total"]  # no replicates: no lack of fit
    assert round(rows.loc["Model", "F-value"], 2) == 41.50 and round(rows.loc["X1", "F-value"], 2) == 126.07
    assert rows.loc["X1", "p-value"] == "< 0.0001" and rows.loc["X3", "p-value"] == "0.0817"
    assert rows.loc["X1", ""] == rows.loc["X2", ""] == "significant"  # the paper: X1 and X2
    assert {rows.loc[f, ""] for f in ("X3", "X4", "X5")} == {"not significant"}
    assert round(rows.loc["Residual", "Sum of Squares"], 2) == 29.33 and rows.loc["Cor Total", "df"] == 11
    # at the screening alpha of 0.1 the study sets (the Pareto chart's line), X3 (p 0.0817) is significant too
    at_study_alpha = tables.anova_table(anova, 0.1).set_index("Source")
    assert at_study_alpha.loc["X3", ""] == "significant" and at_study_alpha.loc["X4", ""] == "not significant"


def test_page_is_one_file_without_outside_references():
    frame = pd.DataFrame({"a": [1.0, None], "b": ["x<y", "z"]})
    text = page_html("t", ["line"], [Section("s", "intro", [table_html(frame)])])
    assert "x&lt;y" in text and "None" not in text
    assert "http" not in text and "<link" not in text and "src=\"" not in text.replace("src=\"data:", "")


def test_parameter_importances_are_reproducible_and_rank_what_matters():
    import numpy as np
    import optuna
    from demcal.report.calibration_figures import IMPORTANCE_SEEDS, parameter_importances
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=4))
    study.optimize(lambda t: (t.suggest_float("matters", 0, 1) - 0.3) ** 2 + 1e-4 * t.suggest_float("barely", 0, 1),
                   n_trials=40)
    first, again = parameter_importances(study), parameter_importances(study)
    assert set(first) == {"matters", "barely"} and all(len(v) == len(IMPORTANCE_SEEDS) for v in first.values())
    assert all(np.array_equal(first[k], again[k]) for k in first)  # the same figure on every report
    assert first["matters"].min() > 0.9 > 0.1 > first["barely"].max()
    assert np.allclose(first["matters"] + first["barely"], 1.0)


def test_a_calibrated_value_outside_its_range_is_flagged():
    from types import SimpleNamespace as NS
    study = NS(parameters={"friction_pp": NS(low=0.2, high=0.8, calibrated=True),
                           "friction_pw": NS(low=0.1, high=0.5, calibrated=True),
                           "restitution_pp": NS(calibrated=False)},
               model=NS(parameter_defs={"friction_pp": NS(unit="1"), "friction_pw": NS(unit="1"),
                                        "restitution_pp": NS(unit="1")}))
    frame = tables.parameters_table({"parameters": {"friction_pp": 0.95, "friction_pw": 0.3, "restitution_pp": 0.5}},
                                    study)
    assert list(frame["in range"]) == ["OUTSIDE the range", "yes", ""]


def test_response_surface_pairs_significant_interactions_first_then_the_largest_main_effects():
    from demcal.report.calibration_figures import rsm_pairs
    anova = {"terms": [{"term": "a", "ss": 5.0, "p": 0.01}, {"term": "b", "ss": 10.0, "p": 0.001},
                       {"term": "c", "ss": 1.0, "p": 0.3}, {"term": "a*c", "ss": 2.0, "p": 0.01},
                       {"term": "b*c", "ss": 0.1, "p": 0.2}, {"term": "a*b", "ss": 0.5, "p": 0.04}]}
    assert rsm_pairs(anova, ["a", "b", "c"]) == [("a", "c"), ("a", "b"), ("b", "c")]
    anova["terms"] = [t for t in anova["terms"] if "*" not in t["term"]]
    assert rsm_pairs(anova, ["a", "b", "c"]) == [("a", "b"), ("b", "c"), ("a", "c")]


def test_final_equations_in_coded_and_actual_factors_and_the_residual_diagnostics(tmp_path):
    from types import SimpleNamespace as NS

    import numpy as np

    from demcal.report.calibration_figures import residual_figures
    anova = {"response": "heap.angle_of_repose_deg",
             "coefficients_coded": {"intercept": 25.0, "friction_pp": 3.0, "cohesion": 1e-16,
                                    "friction_pp*cohesion": -0.5, "friction_pp^2": 0.25},
             "coefficients_actual": {"intercept": 10.0, "friction_pp": 20.0, "cohesion": 0.0,
                                     "friction_pp*cohesion": -1.0, "friction_pp^2": 2.0}}
    study = NS(parameters={"friction_pp": NS(log=False), "cohesion": NS(log=True)})
    coded, actual = tables.final_equations(anova, study)
    assert coded == ("heap.angle_of_repose_deg = +25 +3*A -0.5*A*B +0.25*A^2   "
                     "(coded factors: A = friction_pp, B = cohesion)")
    assert actual == ("heap.angle_of_repose_deg = +10 +20*friction_pp -1*friction_pp*log10(cohesion) "
                      "+2*friction_pp^2")
    a, b = np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0])
    a, b = a.ravel(), b.ravel()
    noise = np.array([0.3, -0.2, 0.1, 0.0, -0.4, 0.2, 0.1, -0.1, 0.0])
    design = pd.DataFrame({"friction_pp_coded": a, "cohesion_coded": b, "friction_pp": 0.5 + 0.2 * a,
                           "cohesion": 10 ** (3 + b),
                           "heap.angle_of_repose_deg": 25 + 3 * a - 0.5 * a * b + 0.25 * a**2 + noise})
    record = NS(table=lambda name: design if name == "rsm_design" else None,
                anovas=lambda stage: {"heap.angle_of_repose_deg": anova})
    (figure,) = residual_figures(record, tmp_path)
    assert figure.name == "residuals_heap_angle_of_repose_deg" and figure.path(tmp_path).stat().st_size > 5000
    design["heap.angle_of_repose_deg"] -= noise  # an exact fit has nothing to diagnose
    assert residual_figures(record, tmp_path) == []
