"""The report's figures of the calibration methods: the DoE chain's Pareto charts, ascent and response
surfaces; Optuna's history and importances; the surrogate's rounds. Drawn as figures.py draws."""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
from scipy import stats

from .collect import StudyRecord
from .figures import Figure, plt, save, short, slug  # figures.py sets the off-screen backend first
from .tables import stage_alpha

# --- DoE chain ----------------------------------------------------------------------------------

def pareto_figures(record: StudyRecord, folder: Path) -> list[Figure]:
    """Screening: standardised effects |t| = |coefficient| / std error, sorted, with the t limit at alpha."""
    out = []
    alpha = stage_alpha(record.study, "screening")
    for target, anova in record.anovas("screen").items():
        terms = [t for t in anova.get("terms", []) if t.get("std_error")]
        if not terms:
            continue
        t_values = [(t["term"], t["coefficient"] / t["std_error"]) for t in terms]
        t_values.sort(key=lambda item: -abs(item[1]))
        dof = anova["residual"]["df"]
        fig, ax = plt.subplots(figsize=(7, 0.4 * len(t_values) + 1.5))
        ax.barh([short(n) for n, _ in t_values], [abs(v) for _, v in t_values],
                color=["tab:orange" if v > 0 else "tab:blue" for _, v in t_values])
        if dof > 0:
            limit = float(stats.t.ppf(1 - alpha / 2, dof))
            ax.axvline(limit, color="r", ls="--", label=f"t limit {limit:.2f} (α = {alpha:g}, {dof} df)")
            ax.legend(fontsize=8)
        ax.invert_yaxis()
        ax.set_xlabel("|standardised effect| (t-value); orange: positive, blue: negative")
        ax.set_title(f"Screening Pareto chart: {target}")
        out.append(save(fig, folder, Figure(
            "screening", f"pareto_{slug(target)}", f"Pareto chart of standardised effects: {target}",
            "Plackett-Burman screening: each factor's effect in units of its standard error; factors beyond the "
            "red line are significant at the screening alpha (dummy columns, if any, estimate the error).")))
    return out


def ascent_figure(record: StudyRecord, folder: Path) -> list[Figure]:
    path = record.table("ascent_path")
    if path is None or path.empty or not record.study.calibration:
        return []
    targets = [c for c in path.columns if "." in c and not c.endswith("_coded")]
    fig, axes = plt.subplots(1, len(targets) + 1, figsize=(3.6 * (len(targets) + 1), 3.4), squeeze=False)
    for ax, target in zip(axes[0], targets):
        test, observable = target.split(".", 1)
        m = record.study.tests[test].measurements.get(observable)
        ax.plot(path["step"], path[target], "o-")
        if m is not None and hasattr(m, "value"):
            ax.axhspan(m.value - m.std, m.value + m.std, color="0.85")
            ax.axhline(m.value, color="k", ls="--", label="measured")
            ax.legend(fontsize=8)
        ax.set_xlabel("step")
        ax.set_title(short(target, 34), fontsize=9)
    ax = axes[0][-1]
    ax.plot(path["step"], 100 * path["relative_error"], "o-", color="tab:red")
    best = int(path["relative_error"].idxmin())
    ax.plot(path["step"][best], 100 * path["relative_error"][best], "*", ms=14, color="k", label="best step")
    ax.set_xlabel("step")
    ax.set_ylabel("relative error (%)")
    ax.legend(fontsize=8)
    ax.set_title("steepest-ascent error")
    return [save(fig, folder, Figure(
        "screening", "ascent_path", "Steepest-ascent (climbing) path",
        "The response at each step along the path of steepest ascent and the mean relative error to the "
        "measured targets; the response surface is fitted around the best step."))]


def _term_value(term: str, coded: dict[str, np.ndarray]) -> np.ndarray:
    if "*" in term:
        a, b = term.split("*", 1)
        return coded[a] * coded[b]
    if term.endswith("^2"):
        return coded[term[:-2]] ** 2
    return coded[term]


def _rsm_predict(anova: dict, coded: dict[str, np.ndarray]) -> np.ndarray:
    coefficients = anova["coefficients_coded"]
    shape = next(iter(coded.values())).shape
    value = np.full(shape, coefficients.get("intercept", 0.0), dtype=float)
    for term, c in coefficients.items():
        if term != "intercept":
            value = value + c * _term_value(term, coded)
    return value


def _actual_axis(design: pd.DataFrame, factor: str):
    """coded -> actual for a factor of the response-surface design (interpolated over its levels)."""
    pairs = design[[f"{factor}_coded", factor]].drop_duplicates().sort_values(f"{factor}_coded")
    return lambda c: np.interp(c, pairs[f"{factor}_coded"], pairs[factor])


def rsm_pairs(anova: dict, factors: list[str]) -> list[tuple[str, str]]:
    """Every factor pair in the order the page shows them: pairs with a significant interaction (p < 0.05,
    most significant first), then the pairs of the largest main effects (by their sum of squares); each
    pair's factors in the design's order (its figure's name does not depend on the ranking)."""
    terms = {t["term"]: t for t in anova.get("terms", [])}

    def interaction(a: str, b: str) -> dict:
        return terms.get(f"{a}*{b}") or terms.get(f"{b}*{a}") or {}

    pairs = [(a, b) for i, a in enumerate(factors) for b in factors[i + 1:]]
    significant = sorted((p, pair) for pair in pairs if (p := interaction(*pair).get("p")) is not None and p < 0.05)
    by_main = sorted(factors, key=lambda f: -float(terms.get(f, {}).get("ss") or 0.0))
    first = [pair for _, pair in significant]
    rest = [tuple(sorted((a, b), key=factors.index)) for i, a in enumerate(by_main) for b in by_main[i + 1:]]
    return first + [pair for pair in rest if pair not in first]  # each pair in the design's factor order


def residual_figures(record: StudyRecord, folder: Path) -> list[Figure]:
    """Per fitted response-surface model: the normal probability plot of its residuals at the design runs
    and the residuals against the predicted values (Design-Expert's two first diagnostics)."""
    design = record.table("rsm_design")
    anovas = record.anovas("rsm")
    if design is None or not anovas:
        return []
    factors = [c[:-6] for c in design.columns if c.endswith("_coded")]
    out = []
    for target, anova in anovas.items():
        if target not in design:
            continue
        observed = design[target].to_numpy(dtype=float)
        predicted = _rsm_predict(anova, {f: design[f"{f}_coded"].to_numpy(dtype=float) for f in factors})
        residual = observed - predicted
        ok = np.isfinite(residual)
        if ok.sum() < 3 or np.ptp(residual[ok]) <= 1e-9 * max(1.0, float(np.max(np.abs(observed[ok])))):
            continue  # an exact fit: nothing to diagnose
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
        (theoretical, ordered), (slope, intercept, _) = stats.probplot(residual[ok], dist="norm")
        ax1.plot(theoretical, ordered, "o", color="tab:blue")
        ax1.plot(theoretical, slope * theoretical + intercept, "-", color="tab:red", lw=1)
        ax1.set_xlabel("normal quantile")
        ax1.set_ylabel(f"residual ({short(target, 30)})")
        ax1.set_title("normal probability plot", fontsize=9)
        ax2.axhline(0.0, color="0.5", lw=1)
        ax2.plot(predicted[ok], residual[ok], "o", color="tab:blue")
        ax2.set_xlabel("predicted")
        ax2.set_ylabel("residual")
        ax2.set_title("residuals vs predicted", fontsize=9)
        out.append(save(fig, folder, Figure(
            "response surface", f"residuals_{slug(target)}", f"Residual diagnostics: {target}",
            f"The response-surface model of {target} at its {int(ok.sum())} design runs: residuals on a line in "
            "the normal probability plot, and without a pattern against the predicted values, are what the "
            "ANOVA's F and p assume.")))
    return out


def _fixed_at_solution(design: pd.DataFrame, factors: list[str], pair: tuple[str, str], solution: dict,
                       shape) -> dict[str, np.ndarray]:
    coded = {}
    for f in factors:
        if f not in pair:
            levels = design[[f"{f}_coded", f]].drop_duplicates().sort_values(f)
            at = np.interp(solution.get(f, levels[f].median()), levels[f], levels[f"{f}_coded"])
            coded[f] = np.full(shape, at)
    return coded


def rsm_figures(record: StudyRecord, folder: Path, max_pairs: int = 3) -> list[Figure]:
    """Response-surface contour and 3-D surface per target, for the pairs that matter (`rsm_pairs`), the
    other factors at the solution, both in actual units; a pair over which the fitted response does not
    change is left out (a flat plot says nothing and its colour bar only shows rounding)."""
    design = record.table("rsm_design")
    anovas = record.anovas("rsm")
    if design is None or not anovas:
        return []
    factors = [c[:-6] for c in design.columns if c.endswith("_coded")]
    solution = (record.summary or {}).get("parameters", {})
    units = {f: record.study.model.parameter_defs[f].unit for f in factors if f in record.study.model.parameter_defs}
    out = []
    A, B = np.meshgrid(np.linspace(-1, 1, 41), np.linspace(-1, 1, 41))
    for target, anova in anovas.items():
        test, observable = target.split(".", 1)
        m = record.study.tests[test].measurements.get(observable)
        shown = 0
        for a, b in rsm_pairs(anova, factors):
            if shown == max_pairs:
                break
            Z = _rsm_predict(anova, {**_fixed_at_solution(design, factors, (a, b), solution, A.shape), a: A, b: B})
            if np.ptp(Z) <= 1e-9 * max(1.0, float(np.max(np.abs(Z)))):
                continue
            shown += 1
            out.append(_rsm_figure(folder, design, target, observable, m, solution, (a, b), units, A, B, Z))
    return out


def _rsm_figure(folder, design, target, observable, m, solution, pair, units, A, B, Z) -> Figure:
    a, b = pair
    xa, xb = _actual_axis(design, a)(A), _actual_axis(design, b)(B)
    label = {f: f"{short(f, 22)} ({units.get(f, '')})" for f in pair}
    fig = plt.figure(figsize=(11, 4.4))
    ax = fig.add_subplot(1, 2, 1)
    cs = ax.contourf(xa, xb, Z, levels=14, cmap="viridis")
    bar = fig.colorbar(cs, ax=ax, label=target)
    bar.formatter.set_useOffset(False)
    bar.update_ticks()
    if m is not None and hasattr(m, "value") and Z.min() < m.value < Z.max():
        ax.contour(xa, xb, Z, levels=[m.value], colors="r", linewidths=2)
    ax.scatter(design[a], design[b], c="w", edgecolors="k", s=25, label="design runs")
    if a in solution and b in solution:
        ax.plot(solution[a], solution[b], "r*", ms=14, label="solution")
    ax.set_xlabel(label[a])
    ax.set_ylabel(label[b])
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("contour (red: the measured value)", fontsize=9)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    ax3.plot_surface(xa, xb, Z, cmap="viridis", edgecolor="none", alpha=0.9)
    ax3.set_xlabel(label[a], fontsize=7)
    ax3.set_ylabel(label[b], fontsize=7)
    ax3.set_zlabel(short(observable, 18), fontsize=7)
    ax3.zaxis.get_major_formatter().set_useOffset(False)
    for axis in (ax3.xaxis, ax3.yaxis):  # few ticks: an actual-unit axis in 1e7 Pa crowds its label
        axis.set_major_locator(matplotlib.ticker.MaxNLocator(4))
        axis.labelpad = 10
    ax3.set_title("response surface", fontsize=9)
    return save(fig, folder, Figure(
        "response surface", f"rsm_{slug(target)}_{slug(a)}_{slug(b)}", f"Response surface: {target}",
        f"The fitted second-order model of {target} over {a} and {b}, the other factors at the solution: "
        "contour with the design runs and the solution, and the 3-D surface (as the papers' figures), in "
        "actual units. Pairs with a significant interaction come first, then those of the largest main effects."))


# --- optimisation ---------------------------------------------------------------------------------

def _optuna_trials(record: StudyRecord):
    if record.method != "optuna":
        return None, None
    import optuna

    from ..calibrate.optuna_search import open_storage, optuna_study_name, storage_url
    url = storage_url(record.study)
    for prefix in ("sqlite:///", "journal:"):  # not calibrated yet: do not create an empty storage
        if url.startswith(prefix) and not Path(url[len(prefix):]).is_file():
            return None, None
    storage = open_storage(url)
    name = optuna_study_name(record.study)
    if name not in optuna.get_all_study_names(storage):
        return None, None
    study = optuna.load_study(study_name=name, storage=storage)
    trials = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE and t.value is not None]
    return study, trials


IMPORTANCE_SEEDS = (0, 1, 2, 3, 4)  # fANOVA forests: the figure is the same on every report


def parameter_importances(study) -> dict[str, np.ndarray]:
    """Optuna's fANOVA importance of each parameter, once per forest seed in IMPORTANCE_SEEDS.

    The forest is random: unseeded, the cemented-sand trials gave shear strength 0.49 / normal
    strength 0.01 in one report and 0.36 / 0.23 with seed 0. Fixed seeds make the figure reproducible,
    and their spread shows how firm the ranking is on this many trials."""
    from optuna.importance import FanovaImportanceEvaluator, get_param_importances
    by_seed = [get_param_importances(study, evaluator=FanovaImportanceEvaluator(seed=seed))
               for seed in IMPORTANCE_SEEDS]
    return {k: np.array([imp[k] for imp in by_seed]) for k in by_seed[0]}


def _history_figure(trials, values: np.ndarray, folder: Path) -> Figure:
    numbers = np.array([t.number for t in trials])
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.semilogy(numbers, values, "o", ms=4, alpha=0.6, label="trial")
    ax.semilogy(numbers, np.minimum.accumulate(values), "r-", lw=2, label="best so far")
    ax.set_xlabel("trial")
    ax.set_ylabel("objective (Σ scaled errors²)")
    ax.legend()
    return save(fig, folder, Figure(
        "optimisation", "optuna_history", "Optimisation history",
        "The objective of every completed trial and the best so far."))


def _parallel_figure(record: StudyRecord, trials, values: np.ndarray, folder: Path) -> Figure:
    names = sorted({k for t in trials for k in t.params})
    settings = record.study.parameters
    matrix = np.zeros((len(trials), len(names)))
    for j, name in enumerate(names):
        s = settings.get(name)
        col = np.array([t.params.get(name, math.nan) for t in trials], dtype=float)
        lo, hi = (s.low, s.high) if s is not None and s.calibrated else (np.nanmin(col), np.nanmax(col))
        if s is not None and s.calibrated and s.log and lo > 0:
            col, lo, hi = np.log10(col), math.log10(lo), math.log10(hi)
        matrix[:, j] = (col - lo) / (hi - lo) if hi > lo else 0.5
    fig, ax = plt.subplots(figsize=(max(6.5, 1.5 * len(names)), 4.2))
    order = np.argsort(-values)  # best drawn last, on top
    norm = matplotlib.colors.LogNorm(vmin=values.min(), vmax=values.max()) if values.min() > 0 else None
    cmap = plt.get_cmap("viridis_r")
    for i in order:
        colour = cmap(norm(values[i])) if norm else cmap(0.5)
        ax.plot(range(len(names)), matrix[i], color=colour, alpha=0.7, lw=1.2)
    for j in range(len(names)):
        ax.axvline(j, color="0.4", lw=0.8)
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels([short(n, 22) for n in names], rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("position in its range (0 low, 1 high; log10 for log ranges)", fontsize=8)
    if norm:
        fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="objective (deviation)")
    return save(fig, folder, Figure(
        "optimisation", "optuna_parallel", "Trials in parallel coordinates",
        "Every trial as a line through its parameter values, coloured by its objective (the thesis's "
        "figure 4.24): the best trials (yellow) show where the parameters are pinned down."))


def _importance_figure(study, trials, folder: Path) -> list[Figure]:
    try:
        values = parameter_importances(study)
    except (RuntimeError, ValueError) as exc:  # too few distinct trials for the forest
        print(f"report: parameter importances skipped: {exc}")
        return []
    if not values:
        return []
    items = sorted(values.items(), key=lambda kv: kv[1].mean())
    means = np.array([v.mean() for _, v in items])
    spread = np.array([[m - v.min() for (_, v), m in zip(items, means)],
                       [v.max() - m for (_, v), m in zip(items, means)]])
    fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(items) + 1.4))
    ax.barh([short(k) for k, _ in items], means, xerr=spread, color="tab:green", capsize=3)
    for y, (m, top) in enumerate(zip(means, means + spread[1])):
        ax.text(top, y, f"  {m:.2f}", va="center", fontsize=7)
    ax.set_xlim(0, 1.15 * float((means + spread[1]).max()))
    ax.set_xlabel(f"importance (fANOVA, sums to 1): mean of {len(IMPORTANCE_SEEDS)} forest seeds, min-max",
                  fontsize=8)
    return [save(fig, folder, Figure(
        "optimisation", "optuna_importance", "Parameter importances",
        f"How much of the objective's variation over the {len(trials)} trials each parameter explains "
        f"(fANOVA). The forest is random: bars are the mean over seeds {IMPORTANCE_SEEDS[0]}-"
        f"{IMPORTANCE_SEEDS[-1]}, whiskers their range; wide whiskers mean too few trials to rank."))]


def optimisation_figures(record: StudyRecord, folder: Path) -> list[Figure]:
    study, trials = _optuna_trials(record)
    if not trials:
        return []
    values = np.array([t.value for t in trials])
    out = [_history_figure(trials, values, folder), _parallel_figure(record, trials, values, folder)]
    if len(trials) >= 4 and len({k for t in trials for k in t.params}) >= 2:
        out += _importance_figure(study, trials, folder)
    return out


def surrogate_figure(record: StudyRecord, folder: Path) -> list[Figure]:
    rounds = record.table("surrogate_rounds")
    if rounds is None or rounds.empty:
        return []
    targets = [c[len("verified."):] for c in rounds.columns if c.startswith("verified.")]
    fig, axes = plt.subplots(1, len(targets) + 1, figsize=(3.6 * (len(targets) + 1), 3.4), squeeze=False)
    for ax, target in zip(axes[0], targets):
        ax.plot(rounds["round"], rounds[f"predicted.{target}"], "s--", label="network")
        ax.plot(rounds["round"], rounds[f"verified.{target}"], "o-", label="verified run")
        test, observable = target.split(".", 1)
        m = record.study.tests[test].measurements.get(observable)
        if m is not None and hasattr(m, "value"):
            ax.axhspan(m.value - m.std, m.value + m.std, color="0.85", label="measured ± std")
        ax.set_xlabel("round")
        ax.set_title(short(target, 34), fontsize=9)
        ax.legend(fontsize=7)
    ax = axes[0][-1]
    ax.plot(rounds["round"], rounds["max_abs_z"], "o-", color="tab:red")
    ax.set_xlabel("round")
    ax.set_ylabel("worst |z| of the verified run")
    return [save(fig, folder, Figure(
        "optimisation", "surrogate_rounds", "Surrogate search",
        "Each round: the neural network's predicted optimum against the real verification run, and the worst "
        "|z| of that run (the network is retrained with each verified point)."))]
