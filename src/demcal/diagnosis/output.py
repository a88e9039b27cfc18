"""Writing a diagnosis result: STUDY/diagnosis/<name>.json and .md, and the diagnosis as Markdown."""
from __future__ import annotations

from ..core.fileio import atomic_write, output_folder
from ..core.tables import write_json
from ..study import Study


def write_result(study: Study, name: str, data: dict, markdown_text: str) -> None:
    """STUDY/diagnosis/<name>.json and .md (of this version: an archived one writes into its folder)."""
    out = output_folder(study.outputs, "diagnosis")
    write_json(out, name, data)
    atomic_write(out / f"{name}.md", markdown_text)


def trend_difference_text(d: dict | None) -> str:
    """How a refit's trends differ from those of the tied refit that reproduces them (verdict.trends_differ),
    as the printout and the Markdown show it; nothing when it was not compared."""
    if not d or d.get("bar") is None:
        return ""
    return (f"; against {d['against']}'s they differ by chi2 {d['chi2']:.3g} (bar {d['bar']:.3g}, the seeds' "
            f"scatter): {'set apart' if d['differ'] else 'not set apart'}")


def signature_text(z: float | None) -> str:
    """The direction of a candidate's signature over the seen trends (verdict.signature_z), as the printout
    and the Markdown show it; nothing when no trend was seen."""
    if z is None:
        return ""
    return f"; its probes move the seen trends the measurements' way by {z:+.2g} sd"


def diagnosis_markdown(d: dict) -> str:
    b = d["baseline"]
    lines = [f"# Diagnosis: {d['study']} (effects: {', '.join(d['effects']) or 'none'})", "",
             f"**{d['verdict']}**", "",
             f"Weighted error now {d['weighted_error_now']:.3g} (chi2 {d['chi2_now']:.3g}); the current parameters "
             f"refitted with real runs: chi2 {b['chi2_best']:.3g} ({'converged' if b['converged'] else 'not converged'}"
             f"); {'within' if d['within_noise'] else 'beyond'} noise.", "",
             "| rank | effect | error after (real refit) | chi2 after | explains | beyond noise | matches trends | "
             "AIC | fixes | magnitude | runs (probes + refit) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for k, c in enumerate(d["candidates"], 1):
        runs = c.get("runs", {})
        lines.append(f"| {k} | {c['effect']} | {c['error_after']:.3g} | {c['chi2_after']:.3g} | "
                     f"{c['fraction_explained']:.0%} | {'yes' if c['beyond_noise'] else 'no'} | "
                     f"{'yes' if c['matches_trends'] else 'no'} | {c['aic']:.3g} | {', '.join(c['fixes']) or '-'} | "
                     f"{', '.join(f'{v:.2f}' for v in c['magnitude'].values())} | {runs.get('probes', 0)} + {runs.get('refit', 0)} |")
    lines += ["", f"Baseline: AIC {b['aic']:.3g}, BIC {b['bic']:.3g}."]
    trends = [(c["effect"], t) for c in d["candidates"] for t in c["trends"]]
    if trends:
        lines += ["", "## Trends across conditions (residual change, first to last, in the unit; ± the means' "
                  "standard error)", ""]
        for effect, t in trends:
            lines.append(f"- {effect}: {t['observable']} over {t['condition']} {t['from']:g} -> {t['to']:g}: seen "
                         f"{t['seen']:+.3g} ± {t['seen_sd']:.2g} {t['unit']}, the effect produces {t['produced']:+.3g} "
                         f"± {t['produced_sd']:.2g}: {'matches' if t['matches'] else 'does not match'}"
                         + (f"; after its refit {t['after_refit']:+.3g} ± {t['after_refit_sd']:.2g} {t['unit']}"
                            + (" (beyond 2 se)" if t["left_after_refit"] else "") if "after_refit" in t else ""))
        for c in d["candidates"]:
            if c.get("trend_bar") is not None:
                lines.append(f"- {c['effect']}: trends after its refit chi2 {c['trend_chi2_after']:.3g} (95 % bar "
                             f"{c['trend_bar']:.3g}): {'reproduced' if c['reproduces_trends'] else 'left'}"
                             + trend_difference_text(c.get("trend_difference")) + signature_text(c.get("signature_z")))
    s = d.get("scatter")
    if s and s["elements"]:
        lines += ["", "## Scatter of the replicates (laboratory's over the model's seeds, one-sided; not judged)", "",
                  f"Excess chi2 {s['chi2']:.3g} on {s['elements']} elements, 99 % bar {s['bar']:.3g}: "
                  f"{'beyond' if s['excess'] else 'within'} noise.", "",
                  "| element | lab sd / model sd | z |", "|---|---|---|"]
        lines += [f"| {name} | {s['ratio'][name]:.3g} | {z:.2f} |" for name, z in s["z"].items()]
    for p in d["indistinguishable"]:
        lines += ["", f"- {p['effects'][0]} and {p['effects'][1]} cannot be told apart (AIC gap {p['aic_gap']:.3g}, "
                  f"chi2 gap {p['chi2_gap']:.3g}); "
                  f"tests that would separate them: {'; '.join(p['separating_tests']) or 'none in the library'}"]
    if d["refused"]:
        lines += ["", "Not tried: " + "; ".join(f"{k} ({v})" for k, v in d["refused"].items())]
    return "\n".join(lines) + "\n"
