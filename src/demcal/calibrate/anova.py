"""Response-surface regression with a Design-Expert-shaped ANOVA (statsmodels OLS underneath).

Models: linear (main effects), interaction (+ two-factor interactions), quadratic (+ squares), or a
formula of terms such as "A + B + A*B + A^2". Sums of squares are partial (Type III: the increase of
the residual sum of squares when the term alone is dropped), as Design-Expert reports them.
Quantities that are undefined are reported as null with a note saying why, never as inf or NaN.
"""
from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import statsmodels.api as sm
from scipy import stats

Term = tuple[str, ...]  # sorted factor names; ("A", "A") is A^2


class ModelError(ValueError):
    pass


def term_name(term: Term) -> str:
    if len(term) == 2 and term[0] == term[1]:
        return f"{term[0]}^2"
    return "*".join(term)


def model_terms(kind: str, factors: list[str]) -> list[Term]:
    linear = [(f,) for f in factors]
    pairs = [tuple(p) for p in itertools.combinations(factors, 2)]
    squares = [(f, f) for f in factors]
    if kind == "linear":
        return linear
    if kind == "interaction":
        return linear + pairs
    if kind == "quadratic":
        return linear + pairs + squares
    return parse_formula(kind, factors)


def parse_formula(formula: str, factors: list[str]) -> list[Term]:
    """'A + B + A*B + A^2' (also A:B, A**2, I(A**2)); every name must be a factor."""
    terms: list[Term] = []
    for raw in formula.split("+"):
        text = raw.strip()
        if not text:
            continue
        text = re.sub(r"^I\((.*)\)$", r"\1", text).replace("**", "^").replace(":", "*")
        parts: list[str] = []
        for piece in text.split("*"):
            name, _, power = piece.strip().partition("^")
            name = name.strip()
            if name not in factors:
                raise ModelError(f"formula term '{raw.strip()}': '{name}' is not a factor ({', '.join(factors)})")
            parts += [name] * (int(power) if power else 1)
        if len(parts) > 2:
            raise ModelError(f"formula term '{raw.strip()}': at most second-order terms")
        term = tuple(sorted(parts))
        if term not in terms:
            terms.append(term)
    if not terms:
        raise ModelError(f"formula '{formula}' has no terms")
    return terms


def _columns(data: pd.DataFrame, terms: list[Term]) -> np.ndarray:
    cols = [np.ones(len(data))]
    for term in terms:
        col = np.ones(len(data))
        for name in term:
            col = col * data[name].to_numpy(dtype=float)
        cols.append(col)
    return np.column_stack(cols)


def _fmt(value):
    return None if value is None or not math.isfinite(value) else float(value)


@dataclass
class Anova:
    response: str
    factors: list[str]
    terms: list[Term]
    n: int
    fit: object  # statsmodels results (coded)
    table: list[dict]
    model: dict
    residual: dict
    lack_of_fit: dict | None
    pure_error: dict | None
    total: dict
    r2: float
    r2_adj: float
    r2_pred: float | None
    cv_percent: float | None
    adeq_precision: float | None
    coefficients_coded: dict
    coefficients_actual: dict | None
    ranking: list[str]
    effects: dict
    notes: list[str] = field(default_factory=list)
    steps: list[dict] = field(default_factory=list)

    def predict(self, coded: pd.DataFrame | dict) -> np.ndarray:
        """Predicted response at coded points: a DataFrame, or a dict of factor -> value(s)."""
        if isinstance(coded, dict):
            coded = pd.DataFrame({k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in coded.items()})
        return _columns(coded, self.terms) @ np.asarray(self.fit.params)

    def predict_point(self, values: dict[str, float]) -> float:
        """Fast prediction at one coded point (for optimisers)."""
        beta = np.asarray(self.fit.params)
        total = beta[0]
        for coef, term in zip(beta[1:], self.terms):
            product = coef
            for name in term:
                product *= values[name]
            total += product
        return float(total)

    def significant(self, alpha: float) -> list[str]:
        return [r["term"] for r in self.table if r["p"] is not None and r["p"] < alpha]

    def to_json(self) -> dict:
        return {
            "response": self.response, "n": self.n, "r2": self.r2, "r2_adj": self.r2_adj,
            "r2_pred": self.r2_pred, "cv_percent": self.cv_percent, "adeq_precision": self.adeq_precision,
            "model": self.model, "terms": self.table, "residual": self.residual,
            "lack_of_fit": self.lack_of_fit, "pure_error": self.pure_error, "total": self.total,
            "coefficients_coded": self.coefficients_coded, "coefficients_actual": self.coefficients_actual,
            "effects": self.effects, "ranking": self.ranking, "notes": self.notes, "elimination": self.steps,
        }

    def markdown(self) -> str:
        def p_text(p):
            return "" if p is None else ("< 0.0001" if p < 1e-4 else f"{p:.4f}")

        def row(source, d):
            f = d.get("f")
            ms = d.get("ms", d["ss"] / d["df"] if d["df"] else 0)
            return (f"| {source} | {d['ss']:.6g} | {d['df']} | {ms:.6g} | "
                    f"{'' if f is None else f'{f:.4g}'} | {p_text(d.get('p'))} |")

        lines = [f"ANOVA for {self.response} ({len(self.terms)}-term model, {self.n} runs)", "",
                 "| Source | Sum of Squares | df | Mean Square | F-value | p-value |", "|---|---|---|---|---|---|",
                 row("Model", self.model)]
        lines += [row(r["term"], r) for r in self.table]
        lines.append(row("Residual", self.residual))
        if self.lack_of_fit:
            lines.append(row("Lack of Fit", self.lack_of_fit))
        if self.pure_error:
            lines.append(row("Pure Error", self.pure_error))
        lines.append(f"| Cor Total | {self.total['ss']:.6g} | {self.total['df']} | | | |")
        fmt = lambda v, spec: "undefined" if v is None else format(v, spec)  # noqa: E731
        lines += ["", f"R² {self.r2:.4f}, adjusted R² {self.r2_adj:.4f}, predicted R² {fmt(self.r2_pred, '.4f')}, "
                      f"CV {fmt(self.cv_percent, '.2f')} %, adequate precision {fmt(self.adeq_precision, '.3f')}"]
        lines += [f"Note: {n}" for n in self.notes]
        return "\n".join(lines) + "\n"


def _lack_of_fit(data: pd.DataFrame, factors: list[str], y: np.ndarray, sse: float, df_res: int, sst: float,
                 notes: list[str]) -> tuple[dict | None, dict | None]:
    """Lack of fit against pure error from the replicated factor settings: (lack, pure), None where the
    design cannot estimate them (said in notes)."""
    groups = data[factors].round(9).astype(str).agg("|".join, axis=1)
    means = pd.Series(y).groupby(groups.to_numpy()).transform("mean").to_numpy()
    ss_pe, df_pe = float(((y - means) ** 2).sum()), int(len(y) - groups.nunique())
    if df_pe == 0:
        notes.append("no replicated factor settings: pure error and lack of fit cannot be estimated")
        return None, None
    pure = {"ss": ss_pe, "df": df_pe, "ms": ss_pe / df_pe}
    ss_lof, df_lof = sse - ss_pe, df_res - df_pe
    if df_lof <= 0:
        notes.append("no degrees of freedom left for lack of fit")
        return None, pure
    if ss_pe <= 1e-12 * max(sst, 1e-300):
        lack = {"ss": ss_lof, "df": df_lof, "ms": ss_lof / df_lof, "f": None, "p": None,
                "note": "pure error is zero (the replicated runs are identical, e.g. deterministic centre "
                        "runs): the lack-of-fit F is undefined"}
        notes.append(lack["note"])
        return lack, pure
    f_lof = (ss_lof / df_lof) / (ss_pe / df_pe)
    return {"ss": ss_lof, "df": df_lof, "ms": ss_lof / df_lof, "f": f_lof,
            "p": float(stats.f.sf(f_lof, df_lof, df_pe))}, pure


def _fit_statistics(X: np.ndarray, y: np.ndarray, fit, mse: float, sst: float, p: int,
                    notes: list[str]) -> tuple[float | None, float | None, float | None]:
    """Predicted R² (from PRESS), CV % and adequate precision, as Design-Expert reports them; None where
    undefined (said in notes)."""
    n = len(y)
    h = np.diag(X @ np.linalg.pinv(X.T @ X) @ X.T)
    resid = y - fit.fittedvalues
    if np.any(h > 1 - 1e-10):
        r2_pred = None
        notes.append("a run has leverage 1, so PRESS and predicted R² are undefined")
    else:
        r2_pred = 1 - float(((resid / (1 - h)) ** 2).sum()) / sst
    cv = math.sqrt(mse) / abs(y.mean()) * 100 if y.mean() != 0 else None
    if y.mean() == 0:
        notes.append("the response mean is 0: CV % is undefined")
    pred = fit.fittedvalues
    adeq = float((pred.max() - pred.min()) / math.sqrt(p * mse / n)) if mse > 0 else None
    return r2_pred, cv, adeq


def analyze(data: pd.DataFrame, response: str, factors: list[str], model: str = "linear",
            actual: pd.DataFrame | None = None, terms: list[Term] | None = None) -> Anova:
    """Fit `model` to `response` on coded factor columns of data; actual (same factor columns in
    actual or log10 units) gives the actual-unit coefficients."""
    terms = terms if terms is not None else model_terms(model, factors)
    y = data[response].to_numpy(dtype=float)
    n, p = len(y), len(terms) + 1
    if n <= p:
        raise ModelError(f"{n} runs cannot fit a {p}-coefficient model: use a smaller model or more runs")
    X = _columns(data, terms)
    if np.linalg.matrix_rank(X) < p:
        raise ModelError("the model's terms are aliased in this design (the model matrix is singular): "
                         "use a smaller model")
    fit = sm.OLS(y, X).fit()
    sse, df_res = float(fit.ssr), int(n - p)
    sst = float(((y - y.mean()) ** 2).sum())
    if sse <= 1e-20 * max(sst, 1e-300):  # rounding noise of an exact fit (e.g. a quadratic through 3 levels)
        sse = 0.0
    mse = sse / df_res
    notes: list[str] = []
    rows = []
    for i, term in enumerate(terms):
        reduced = np.delete(X, i + 1, axis=1)
        ss = max(float(sm.OLS(y, reduced).fit().ssr) - sse, 0.0)
        f = ss / mse if mse > 0 else None
        rows.append({"term": term_name(term), "ss": ss, "df": 1, "ms": ss, "f": _fmt(f),
                     "p": _fmt(float(stats.f.sf(f, 1, df_res))) if f is not None else None,
                     "coefficient": float(fit.params[i + 1]), "std_error": _fmt(float(fit.bse[i + 1]))})
    ss_model = sst - sse
    f_model = (ss_model / (p - 1)) / mse if mse > 0 else None
    model_row = {"ss": ss_model, "df": p - 1, "ms": ss_model / (p - 1), "f": _fmt(f_model),
                 "p": _fmt(float(stats.f.sf(f_model, p - 1, df_res))) if f_model is not None else None}
    if mse == 0:
        notes.append("the model fits every run exactly (residual 0): F and p are undefined")
    lack, pure = _lack_of_fit(data, factors, y, sse, df_res, sst, notes)
    r2_pred, cv, adeq = _fit_statistics(X, y, fit, mse, sst, p, notes)
    coded = {"intercept": float(fit.params[0]), **{r["term"]: r["coefficient"] for r in rows}}
    actual_coefs = None
    if actual is not None:
        actual_fit = sm.OLS(y, _columns(actual, terms)).fit()
        actual_coefs = {"intercept": float(actual_fit.params[0]),
                        **{term_name(t): float(c) for t, c in zip(terms, actual_fit.params[1:])}}
    linear = [r for r in rows if "*" not in r["term"] and "^" not in r["term"]]
    effects = {r["term"]: 2 * r["coefficient"] for r in linear}
    ranking = [r["term"] for r in sorted(rows, key=lambda r: -(r["ss"]))]
    return Anova(response, factors, terms, n, fit, rows, model_row,
                 {"ss": sse, "df": df_res, "ms": mse}, lack, pure, {"ss": sst, "df": n - 1},
                 float(fit.rsquared), float(fit.rsquared_adj), _fmt(r2_pred), _fmt(cv), _fmt(adeq),
                 coded, actual_coefs, ranking, effects, notes)


def _contains(big: Term, small: Term) -> bool:
    return big != small and all(big.count(f) >= small.count(f) for f in set(small))


def reduce(data: pd.DataFrame, response: str, factors: list[str], model: str, alpha: float,
           actual: pd.DataFrame | None = None, hierarchy: bool = True) -> Anova:
    """Backward elimination: drop the least significant term with p > alpha, refit, repeat.
    With hierarchy, a term stays while a higher-order term containing it remains."""
    terms = model_terms(model, factors)
    steps = []
    while True:
        result = analyze(data, response, factors, terms=terms, actual=actual)
        candidates = [(r["p"], t) for r, t in zip(result.table, terms) if r["p"] is not None and r["p"] > alpha
                      and not (hierarchy and any(_contains(o, t) for o in terms))]
        if not candidates or len(terms) == 1:
            result.steps = steps
            return result
        p, worst = max(candidates)
        terms = [t for t in terms if t != worst]
        steps.append({"removed": term_name(worst), "p": p, "terms_left": [term_name(t) for t in terms]})
