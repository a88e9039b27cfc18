"""The report's tables as data frames: comparison, verification, ANOVA in Design-Expert's layout,
diagnosis candidates, the ladder. Each is written as CSV and Markdown next to the page."""
from __future__ import annotations

import math

import pandas as pd

SIGNIFICANT_P = 0.05


def stage_alpha(study, stage: str) -> float:
    """A DoE stage's significance level as the study sets it ("screening", "rsm"); SIGNIFICANT_P when the
    study's method has no such stage. The ANOVA tables' "significant" and the Pareto chart's line use it."""
    tables = study.calibration.tables if study.calibration else {}
    return float(tables.get(stage, {}).get("alpha", SIGNIFICANT_P))


def comparison_table(comparison: dict) -> pd.DataFrame:
    rows = comparison["elements"]
    return pd.DataFrame([{"element": r["element"], "unit": r["unit"], "measured": r["measured"],
                          "measured std": r["measured_std"], "simulated": r["simulated"],
                          "simulated std": r["simulated_std"], "seeds": r["replicates"],
                          "relative error %": 100 * r["relative_error"], "z": r["z"]} for r in rows])


def verification_table(summary: dict) -> pd.DataFrame | None:
    verification = (summary or {}).get("verification")
    if not verification:
        return None
    return pd.DataFrame([{"target": k, "measured": v["measured"], "measured std": v["measured_std"],
                          "simulated": v["simulated"], "simulated std": v["simulated_std"],
                          "relative error %": 100 * v["relative_error"], "z": v["z"],
                          "within uncertainty": "yes" if v["within_uncertainty"] else "NO"}
                         for k, v in verification.items()])


def parameters_table(summary: dict, study) -> pd.DataFrame | None:
    values = (summary or {}).get("parameters")
    if not values:
        return None
    rows = []
    for name, value in values.items():
        s = study.parameters.get(name)
        unit = study.model.parameter_defs[name].unit if name in study.model.parameter_defs else ""
        calibrated = s is not None and s.calibrated
        # steepest ascent may leave the screening box, as the papers' did: the page must say so
        outside = calibrated and not (min(s.low, s.high) <= value <= max(s.low, s.high))
        rows.append({"parameter": name, "unit": unit, "value": value,
                     "range": f"{s.low:g} – {s.high:g}" if calibrated else "fixed",
                     "in range": ("OUTSIDE the range" if outside else "yes") if calibrated else ""})
    return pd.DataFrame(rows)


def _p_text(p) -> str:
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return ""
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


def anova_table(anova: dict, alpha: float = SIGNIFICANT_P) -> pd.DataFrame:
    """Design-Expert's ANOVA layout: Source, Sum of Squares, df, Mean Square, F-value, p-value, and the
    significance word; Residual, Lack of Fit, Pure Error and Cor Total below the terms."""
    def row(source, part, word=True):
        if not part:
            return None
        p = part.get("p")
        significance = ""
        if word and p is not None:
            significance = "significant" if p < alpha else "not significant"
        return {"Source": source, "Sum of Squares": part.get("ss"), "df": part.get("df"),
                "Mean Square": part.get("ms", part["ss"] / part["df"] if part.get("df") else None),
                "F-value": part.get("f"), "p-value": _p_text(p), "": significance}
    rows = [row("Model", anova["model"])]
    rows += [row(t["term"], t) for t in anova.get("terms", [])]
    rows += [row("Residual", anova.get("residual"), word=False), row("Lack of Fit", anova.get("lack_of_fit")),
             row("Pure Error", anova.get("pure_error"), word=False), row("Cor Total", anova.get("total"), word=False)]
    return pd.DataFrame([r for r in rows if r is not None])


def fit_statistics(anova: dict) -> pd.DataFrame:
    residual = anova.get("residual") or {}
    std_dev = math.sqrt(residual["ms"]) if residual.get("ms") is not None else math.nan
    cv = anova.get("cv_percent")
    mean = 100 * std_dev / cv if cv else math.nan
    items = [("Std. Dev.", std_dev), ("Mean", mean), ("C.V. %", cv), ("R²", anova.get("r2")),
             ("Adjusted R²", anova.get("r2_adj")), ("Predicted R²", anova.get("r2_pred")),
             ("Adeq Precision", anova.get("adeq_precision"))]
    return pd.DataFrame([{"statistic": k, "value": v} for k, v in items])


def candidates_table(diagnosis: dict) -> pd.DataFrame:
    return pd.DataFrame([{"rank": k, "effect": c["effect"],
                          "error after (real refit)": c["error_after"],
                          "explains %": 100 * c["fraction_explained"],
                          "beyond noise": "yes" if c["beyond_noise"] else "no",
                          "matches trends": "yes" if c["matches_trends"] else "no",
                          "solver runs": c["runs"]["probes"] + c["runs"]["refit"],
                          "fixes": ", ".join(c["fixes"]),
                          "refitted parameters": ", ".join(f"{n} = {v:.3g}" for n, v in c["parameters"].items())}
                         for k, c in enumerate(diagnosis["candidates"], 1)])


def ladder_table(ladder: dict) -> pd.DataFrame:
    return pd.DataFrame([{"version": r["version"], "effects": ", ".join(r["effects"]) or "none",
                          "calibrated parameters": r["calibrated_parameters"],
                          "weighted error": r["weighted_error"], "worst |z|": r["max_abs_z"],
                          "AIC": r["aic"], "BIC": r["bic"],
                          "solver runs": r["calibration_runs"] + r["compare_runs"] + r["diagnosis_runs"]}
                         for r in ladder["versions"]])


def _equation(coefficients: dict, names: dict[str, str]) -> str:
    """'+21.87 -1.631*B +3.216*B^2': Design-Expert's form, each term with its sign."""
    parts = [f"{coefficients.get('intercept', 0.0):+.4g}"]
    for term, c in coefficients.items():
        if term == "intercept" or abs(c) < 1e-12 * max(1.0, abs(coefficients.get("intercept", 0.0))):
            continue  # rounding noise of a term with no effect
        # factor by factor ("a*b", "a^2"): a name is never replaced inside another
        shown = "*".join(names[f.removesuffix("^2")] + ("^2" if f.endswith("^2") else "") for f in term.split("*"))
        parts.append(f"{c:+.4g}*{shown}")
    return " ".join(parts)


def final_equations(anova: dict, study) -> tuple[str, str]:
    """The fitted model as Design-Expert prints it: in terms of coded factors (A, B, ... as listed) and of
    actual factors (log10 of a log-scaled one)."""
    coded, actual = anova.get("coefficients_coded", {}), anova.get("coefficients_actual", {})
    factors = list(dict.fromkeys([part.removesuffix("^2") for t in coded if t != "intercept" for part in t.split("*")]))
    letters = {f: chr(ord("A") + i) for i, f in enumerate(factors)}
    key = ", ".join(f"{letters[f]} = {f}" for f in factors)
    logs = {f: f"log10({f})" if getattr(study.parameters.get(f), "log", False) else f for f in factors}
    response = anova.get("response", "response")
    return (f"{response} = {_equation(coded, letters)}   (coded factors: {key})",
            f"{response} = {_equation(actual, logs)}" if actual else "")
