"""The report's 2-D figures (matplotlib, drawn off-screen). Each function takes what the study has
done and returns the figures it could draw from it: nothing when the study has not done that step.
This module: the comparison, the diagnosis and the ladder; calibration_figures.py: the methods'."""
from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # off-screen: no display, nothing interactive
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core.fileio import atomic_write
from ..geometries import GEOMETRIES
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


def save(fig, folder: Path, figure: Figure) -> Figure:
    fig.tight_layout()
    image = io.BytesIO()
    fig.savefig(image, format="png", dpi=110)
    atomic_write(figure.path(folder), image.getvalue())
    plt.close(fig)
    return figure


def slug(text: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in text).strip("_")


def short(name: str, width: int = 28) -> str:
    return name if len(name) <= width else name[:width - 1] + "…"


# --- comparison: curves, parity, z-scores ---------------------------------------------------------

def curve_figures(record: StudyRecord, folder: Path) -> list[Figure]:
    """Every curve each test gives (force-displacement, stress-strain, heap profile), measured or not: the
    measured curve with its band when the study has one, and every version's simulated curves (one line
    per seed)."""
    out = []
    for test in record.study.tests.values():
        for observable in (o.name for o in GEOMETRIES[test.geometry].observables if o.curve):
            m = test.measurements.get(observable)
            m = m if isinstance(m, CurveMeasurement) else None
            drawn = [(k, version, run) for k, version in enumerate(record.versions)
                     for run in version.runs.get(test.name, []) if run.ok and run.responses.get(observable) is not None]
            if m is None and not drawn:
                continue
            out.append(_curve_figure(folder, test.name, observable, m, drawn))
    return out


def _curve_figure(folder: Path, test: str, observable: str, m, drawn: list) -> Figure:
    fig, ax = plt.subplots(figsize=(7, 4.2))
    x_label = y_label = ""
    if m is not None:
        mx, my = np.asarray(m.x_values), np.asarray(m.y_values)
        band = m.std if m.std is not None else 0.05 * float(np.max(np.abs(my)))
        ax.fill_between(mx, my - band, my + band, color="0.8", label=f"measured ± {band:.3g}"
                        + (" (5 % of peak, assumed)" if m.std is None else ""))
        ax.plot(mx, my, color="k", lw=2, label="measured")
        x_label, y_label = m.x, m.y
    labelled = set()
    for k, version, run in drawn:
        curve = run.responses[observable]
        sx, sy = curve.arrays()
        first = version.number not in labelled
        labelled.add(version.number)
        ax.plot(sx, sy, color=COLOURS[k % len(COLOURS)], lw=1.2, alpha=0.85,
                label=f"{version.label}, seeds {', '.join(str(r.spec.seed) for _, v, r in drawn if v is version)}"
                if first else None)
        x_label, y_label = curve.x_name, curve.y_name
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.set_title(f"{test}: {observable}")
    ax.legend(fontsize=8)
    what = (f"Measured {observable} (black, grey band: its uncertainty) and the" if m is not None
            else f"{observable} (not measured in this study): the")
    return save(fig, folder, Figure(
        "comparison", f"curve_{slug(test)}_{slug(observable)}", f"{test}: {observable}",
        f"{what} simulated curves of every model version at its calibrated parameters (one line per seed)."))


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
        ax.set_title(short(name, 34), fontsize=9)
    axes[0][0].legend(fontsize=7)
    return [save(fig, folder, Figure(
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
    ax.set_yticklabels([short(n, 40) for n in names], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("z = (simulated − measured) / sqrt(σ_meas² + σ_sim²)   (clipped at ±20)")
    ax.legend(fontsize=8)
    return [save(fig, folder, Figure(
        "comparison", "zscores", "Where the model fails: z-score per observable",
        "z of every observable (curves: one bar per region) for each model version; beyond the red lines "
        f"(|z| > {FAIL_Z:g}) the model disagrees with the measurement by more than the noise allows."))]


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
    return [save(fig, folder, Figure(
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
    return [save(fig, folder, Figure(
        "diagnosis", "ladder", "The error ladder across model versions",
        "Weighted error of every model version against all measurements (the table below adds AIC and BIC)."))]
