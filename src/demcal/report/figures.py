"""The report's 2-D figures (matplotlib, drawn off-screen). Each function takes what the study has
done and returns the figures it could draw from it: nothing when the study has not done that step."""
from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # off-screen: no display, nothing interactive
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import stats  # noqa: E402

from ..core.fileio import atomic_write
from ..study import CurveMeasurement  # noqa: E402
from .collect import StudyRecord  # noqa: E402

FAIL_Z = 2.0
COLOURS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


@dataclass(frozen=True)
class Figure:
    section: str
    name: str  # file stem: <name>.png
    title: str
    caption: str

    def path(self, folder: Path) -> Path:
        return folder / f"{self.name}.png"


def _save(fig, folder: Path, figure: Figure) -> Figure:
    fig.tight_layout()
    image = io.BytesIO()
    fig.savefig(image, format="png", dpi=110)
    atomic_write(figure.path(folder), image.getvalue())
    plt.close(fig)
    return figure


def slug(text: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in text).strip("_")


def _short(name: str, width: int = 28) -> str:
    return name if len(name) <= width else name[:width - 1] + "…"


# --- comparison: curves, parity, z-scores ---------------------------------------------------------

def curve_figures(record: StudyRecord, folder: Path) -> list[Figure]:
    """Measured curve with its band against every version's simulated curves (one line per seed)."""
    out = []
    current = record.study
    for test in current.tests.values():
        for observable, m in test.measurements.items():
            if not isinstance(m, CurveMeasurement):
                continue
            fig, ax = plt.subplots(figsize=(7, 4.2))
            mx, my = np.asarray(m.x_values), np.asarray(m.y_values)
            band = m.std if m.std is not None else 0.05 * float(np.max(np.abs(my)))
            ax.fill_between(mx, my - band, my + band, color="0.8", label=f"measured ± {band:.3g}"
                            + (" (5 % of peak, assumed)" if m.std is None else ""))
            ax.plot(mx, my, color="k", lw=2, label="measured")
            x_label, y_label = m.x, m.y
            for k, version in enumerate(record.versions):
                for i, run in enumerate(version.runs.get(test.name, [])):
                    curve = run.responses.get(observable) if run.ok else None
                    if curve is None:
                        continue
                    sx, sy = curve.arrays()
                    ax.plot(sx, sy, color=COLOURS[k % len(COLOURS)], lw=1.2, alpha=0.85,
                            label=f"{version.label}, seed {run.spec.seed}" if i == 0 else None)
                    x_label, y_label = curve.x_name, curve.y_name
            ax.set_xlabel(x_label)
            ax.set_ylabel(y_label)
            ax.set_title(f"{test.name}: {observable}")
            ax.legend(fontsize=8)
            out.append(_save(fig, folder, Figure(
                "comparison", f"curve_{slug(test.name)}_{slug(observable)}", f"{test.name}: {observable}",
                f"Measured {observable} (black, grey band: its uncertainty) and the simulated curves of every "
                f"model version at its calibrated parameters (one line per seed).")))
    return out


def _scalar_rows(version) -> list[dict]:
    return [r for r in (version.comparison or {}).get("elements", []) if not r["region"]]


def parity_figure(record: StudyRecord, folder: Path) -> list[Figure]:
    versions = [v for v in record.versions if _scalar_rows(v)]
    if not versions:
        return []
    names = [r["element"] for r in _scalar_rows(versions[-1])]
    fig, axes = plt.subplots(1, len(names), figsize=(max(4.0, 3.2 * len(names)), 3.6), squeeze=False)
    for ax, name in zip(axes[0], names):
        for k, version in enumerate(versions):
            row = next((r for r in _scalar_rows(version) if r["element"] == name), None)
            if row is None or not math.isfinite(row["simulated"]):
                continue
            ax.errorbar(row["measured"], row["simulated"], xerr=row["measured_std"], yerr=row["simulated_std"],
                        fmt="o", color=COLOURS[k % len(COLOURS)], capsize=3, label=version.label)
        lo, hi = ax.get_xlim()
        lo2, hi2 = ax.get_ylim()
        lo, hi = min(lo, lo2), max(hi, hi2)
        ax.plot([lo, hi], [lo, hi], "k--", lw=1)
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        unit = next(r["unit"] for r in _scalar_rows(versions[-1]) if r["element"] == name)
        ax.set_xlabel(f"measured ({unit})")
        ax.set_ylabel(f"simulated ({unit})")
        ax.set_title(_short(name, 34), fontsize=9)
    axes[0][0].legend(fontsize=7)
    return [_save(fig, folder, Figure(
        "comparison", "parity", "Parity of the scalar observables",
        "Simulated against measured for every scalar observable and model version (bars: the measurement's std "
        "and the seed scatter); on the dashed line the model reproduces the measurement."))]


def zscore_figure(record: StudyRecord, folder: Path) -> list[Figure]:
    versions = [v for v in record.versions if v.comparison]
    if not versions:
        return []
    names = [r["element"] for r in versions[-1].comparison["elements"]]
    fig, ax = plt.subplots(figsize=(7.5, 0.35 * len(names) * max(1, len(versions)) + 1.4))
    height = 0.8 / len(versions)
    for k, version in enumerate(versions):
        z = {r["element"]: r["z"] for r in version.comparison["elements"]}
        values = [z.get(n, math.nan) for n in names]
        y = np.arange(len(names)) + k * height
        clipped = np.clip(np.nan_to_num(values, nan=0.0), -20, 20)
        ax.barh(y, clipped, height=height, color=COLOURS[k % len(COLOURS)], label=version.label)
    for edge in (-FAIL_Z, FAIL_Z):
        ax.axvline(edge, color="r", ls="--", lw=1)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_yticks(np.arange(len(names)) + 0.4 - height / 2)
    ax.set_yticklabels([_short(n, 40) for n in names], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("z = (simulated − measured) / sqrt(σ_meas² + σ_sim²)   (clipped at ±20)")
    ax.legend(fontsize=8)
    return [_save(fig, folder, Figure(
        "comparison", "zscores", "Where the model fails: z-score per observable",
        "z of every observable (curves: one bar per region) for each model version; beyond the red lines "
        f"(|z| > {FAIL_Z:g}) the model disagrees with the measurement by more than the noise allows."))]


# --- DoE chain ----------------------------------------------------------------------------------

def pareto_figures(record: StudyRecord, folder: Path) -> list[Figure]:
    """Screening: standardised effects |t| = |coefficient| / std error, sorted, with the t limit at alpha."""
    out = []
    alpha = record.study.calibration.table("screening")["alpha"] if record.study.calibration else 0.1
    for target, anova in record.anovas("screen").items():
        terms = [t for t in anova.get("terms", []) if t.get("std_error")]
        if not terms:
            continue
        t_values = [(t["term"], t["coefficient"] / t["std_error"]) for t in terms]
        t_values.sort(key=lambda item: -abs(item[1]))
        dof = anova["residual"]["df"]
        fig, ax = plt.subplots(figsize=(7, 0.4 * len(t_values) + 1.5))
        ax.barh([_short(n) for n, _ in t_values], [abs(v) for _, v in t_values],
                color=["tab:orange" if v > 0 else "tab:blue" for _, v in t_values])
        if dof > 0:
            limit = float(stats.t.ppf(1 - alpha / 2, dof))
            ax.axvline(limit, color="r", ls="--", label=f"t limit {limit:.2f} (α = {alpha:g}, {dof} df)")
            ax.legend(fontsize=8)
        ax.invert_yaxis()
        ax.set_xlabel("|standardised effect| (t-value); orange: positive, blue: negative")
        ax.set_title(f"Screening Pareto chart: {target}")
        out.append(_save(fig, folder, Figure(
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
        ax.set_title(_short(target, 34), fontsize=9)
    ax = axes[0][-1]
    ax.plot(path["step"], 100 * path["relative_error"], "o-", color="tab:red")
    best = int(path["relative_error"].idxmin())
    ax.plot(path["step"][best], 100 * path["relative_error"][best], "*", ms=14, color="k", label="best step")
    ax.set_xlabel("step")
    ax.set_ylabel("relative error (%)")
    ax.legend(fontsize=8)
    ax.set_title("steepest-ascent error")
    return [_save(fig, folder, Figure(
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


def rsm_figures(record: StudyRecord, folder: Path, max_pairs: int = 3) -> list[Figure]:
    """Response-surface contour and 3-D surface per target and factor pair (others at the solution)."""
    design = record.table("rsm_design")
    anovas = record.anovas("rsm")
    if design is None or not anovas:
        return []
    factors = [c[:-6] for c in design.columns if c.endswith("_coded")]
    solution = (record.summary or {}).get("parameters", {})
    out = []
    grid = np.linspace(-1, 1, 41)
    for target, anova in anovas.items():
        test, observable = target.split(".", 1)
        m = record.study.tests[test].measurements.get(observable)
        pairs = [(a, b) for i, a in enumerate(factors) for b in factors[i + 1:]][:max_pairs]
        for a, b in pairs:
            A, B = np.meshgrid(grid, grid)
            coded = {}
            for f in factors:
                if f in (a, b):
                    continue
                pairs_f = design[[f"{f}_coded", f]].drop_duplicates().sort_values(f)
                at = np.interp(solution.get(f, pairs_f[f].median()), pairs_f[f], pairs_f[f"{f}_coded"])
                coded[f] = np.full(A.shape, at)
            coded[a], coded[b] = A, B
            Z = _rsm_predict(anova, coded)
            xa, xb = _actual_axis(design, a), _actual_axis(design, b)
            fig = plt.figure(figsize=(11, 4.4))
            ax = fig.add_subplot(1, 2, 1)
            cs = ax.contourf(xa(A), xb(B), Z, levels=14, cmap="viridis")
            fig.colorbar(cs, ax=ax, label=target)
            if m is not None and hasattr(m, "value") and Z.min() < m.value < Z.max():
                ax.contour(xa(A), xb(B), Z, levels=[m.value], colors="r", linewidths=2)
            ax.scatter(design[a], design[b], c="w", edgecolors="k", s=25, label="design runs")
            if a in solution and b in solution:
                ax.plot(solution[a], solution[b], "r*", ms=14, label="solution")
            ax.set_xlabel(a)
            ax.set_ylabel(b)
            ax.legend(fontsize=7, loc="upper right")
            ax.set_title("contour (red: the measured value)", fontsize=9)
            ax3 = fig.add_subplot(1, 2, 2, projection="3d")
            ax3.plot_surface(A, B, Z, cmap="viridis", edgecolor="none", alpha=0.9)
            ax3.set_xlabel(f"{_short(a, 18)} (coded)", fontsize=7)
            ax3.set_ylabel(f"{_short(b, 18)} (coded)", fontsize=7)
            ax3.set_zlabel(_short(observable, 18), fontsize=7)
            ax3.set_title("response surface", fontsize=9)
            out.append(_save(fig, folder, Figure(
                "response surface", f"rsm_{slug(target)}_{slug(a)}_{slug(b)}", f"Response surface: {target}",
                f"The fitted second-order model of {target} over {a} and {b}, the other factors at the solution: "
                "contour with the design runs and the solution, and the 3-D surface (as the papers' figures).")))
    return out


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


def optimisation_figures(record: StudyRecord, folder: Path) -> list[Figure]:
    study, trials = _optuna_trials(record)
    if not trials:
        return []
    out = []
    numbers = np.array([t.number for t in trials])
    values = np.array([t.value for t in trials])
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.semilogy(numbers, values, "o", ms=4, alpha=0.6, label="trial")
    ax.semilogy(numbers, np.minimum.accumulate(values), "r-", lw=2, label="best so far")
    ax.set_xlabel("trial")
    ax.set_ylabel("objective (Σ scaled errors²)")
    ax.legend()
    out.append(_save(fig, folder, Figure(
        "optimisation", "optuna_history", "Optimisation history",
        "The objective of every completed trial and the best so far.")))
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
    ax.set_xticklabels([_short(n, 22) for n in names], rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("position in its range (0 low, 1 high; log10 for log ranges)", fontsize=8)
    if norm:
        fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="objective (deviation)")
    out.append(_save(fig, folder, Figure(
        "optimisation", "optuna_parallel", "Trials in parallel coordinates",
        "Every trial as a line through its parameter values, coloured by its objective (the thesis's "
        "figure 4.24): the best trials (yellow) show where the parameters are pinned down.")))
    if len(trials) >= 4 and len(names) >= 2:
        try:
            values = parameter_importances(study)
        except (RuntimeError, ValueError) as exc:  # too few distinct trials for the forest
            values = {}
            print(f"report: parameter importances skipped: {exc}")
        if values:
            items = sorted(values.items(), key=lambda kv: kv[1].mean())
            means = np.array([v.mean() for _, v in items])
            spread = np.array([[m - v.min() for (_, v), m in zip(items, means)],
                               [v.max() - m for (_, v), m in zip(items, means)]])
            fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(items) + 1.4))
            ax.barh([_short(k) for k, _ in items], means, xerr=spread, color="tab:green", capsize=3)
            for y, (m, top) in enumerate(zip(means, means + spread[1])):
                ax.text(top, y, f"  {m:.2f}", va="center", fontsize=7)
            ax.set_xlim(0, 1.15 * float((means + spread[1]).max()))
            ax.set_xlabel(f"importance (fANOVA, sums to 1): mean of {len(IMPORTANCE_SEEDS)} forest seeds, min-max",
                          fontsize=8)
            out.append(_save(fig, folder, Figure(
                "optimisation", "optuna_importance", "Parameter importances",
                f"How much of the objective's variation over the {len(trials)} trials each parameter explains "
                f"(fANOVA). The forest is random: bars are the mean over seeds {IMPORTANCE_SEEDS[0]}-"
                f"{IMPORTANCE_SEEDS[-1]}, whiskers their range; wide whiskers mean too few trials to rank.")))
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
        ax.set_title(_short(target, 34), fontsize=9)
        ax.legend(fontsize=7)
    ax = axes[0][-1]
    ax.plot(rounds["round"], rounds["max_abs_z"], "o-", color="tab:red")
    ax.set_xlabel("round")
    ax.set_ylabel("worst |z| of the verified run")
    return [_save(fig, folder, Figure(
        "optimisation", "surrogate_rounds", "Surrogate search",
        "Each round: the neural network's predicted optimum against the real verification run, and the worst "
        "|z| of that run (the network is retrained with each verified point)."))]


# --- diagnosis and ladder -------------------------------------------------------------------------

def diagnosis_figure(record: StudyRecord, folder: Path) -> list[Figure]:
    d = record.diagnosis
    if not d or not d.get("candidates"):
        return []
    candidates = d["candidates"]
    fig, ax = plt.subplots(figsize=(7, 0.5 * len(candidates) + 1.8))
    names = [c["effect"] for c in candidates]
    values = [c["error_after"] for c in candidates]
    ax.barh(names, values, color=["tab:green" if c["beyond_noise"] else "0.6" for c in candidates])
    for y, v in enumerate(values):  # a bar of length 0 (the misfit fully explained) still shows its value
        ax.text(v, y, f" {v:.2f}", va="center", fontsize=8)
    ax.axvline(d["weighted_error_now"], color="r", ls="--", label=f"now {d['weighted_error_now']:.2f}")
    recal = math.sqrt(d["chi2_recalibrated"] / max(len(d["elements"]), 1))
    ax.axvline(recal, color="tab:orange", ls=":", label=f"refitted, no new effect {recal:.2f}")
    ax.invert_yaxis()
    ax.set_xlabel("weighted error after adding the effect and refitting (real runs), sqrt(Σz²/n)")
    ax.legend(fontsize=8)
    ax.set_title("Candidate missing effects (green: beyond noise)")
    return [_save(fig, folder, Figure(
        "diagnosis", "diagnosis_candidates", "Candidate missing effects",
        f"Each candidate effect with the weighted error measured by real runs once it is switched on and "
        f"refitted together with the calibrated parameters. "
        f"Verdict: {d['verdict']}"))]


def ladder_figure(ladder: dict | None, folder: Path) -> list[Figure]:
    rows = (ladder or {}).get("versions", [])
    if not rows:
        return []
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    labels = [f"v{r['version']}\n" + ("+".join(r["effects"]) or "none") for r in rows]
    ax.bar(labels, [r["weighted_error"] for r in rows], color="tab:purple")
    ax.axhline(1.0, color="k", ls="--", lw=1, label="within noise (1)")
    for i, r in enumerate(rows):
        ax.text(i, r["weighted_error"], f"{r['weighted_error']:.2f}", ha="center", va="bottom", fontsize=8)
    ax.set_ylabel("weighted error sqrt(Σz²/n)")
    ax.legend(fontsize=8)
    ax.tick_params(axis="x", labelsize=7)
    return [_save(fig, folder, Figure(
        "diagnosis", "ladder", "The error ladder across model versions",
        "Weighted error of every model version against all measurements (the table below adds AIC and BIC)."))]
