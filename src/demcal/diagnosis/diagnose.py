"""`demcal diagnose`: which physical effect, missing from the model, would explain the misfit.

At the calibrated point, real solver runs measure the sensitivity of every element (scaled by its
uncertainty) to each calibrated parameter and to each candidate effect's parameters switched on a
little from "off" (see sensitivity.py). Then, linearised and within bounds (a candidate can only be
switched on, never "below off"):

    chi2_0 = min over the calibrated parameters of ||r + J_cal dx||^2   (what the model can do already)
    chi2_c = min over calibrated + candidate parameters of ||r + [J_cal J_c] dx||^2

The candidate explains the fraction (chi2_0 - chi2_c) / chi2_0 of the misfit beyond what recalibrating
the current parameters would. The reduction is called real (beyond noise) when it exceeds the 99 %
point of chi-square with as many degrees of freedom as the candidate has parameters, and at least one
of its sensitivities is 2.5 standard errors from zero. The misfit itself is within noise when chi2_0 is
below the 95 % point of chi-square with n - p degrees of freedom and no |z| exceeds 3. Two real
candidates cannot be told apart when their predicted corrections to the residual point the same way
(cosine > 0.9) and their chi2_c differ by less than the noise threshold; the geometries' declared
`reveals` then name a test in the library that responds to one and not the other.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2 as chi2_dist

from ..geometries import GEOMETRIES
from ..model import EFFECTS
from ..params import PARAMETERS
from ..study import Study, model_problems
from .elements import Evaluator, calibrated_point, comparison_seeds, elements, write_result
from .sensitivity import Sensitivity, Unknown, calibrated_unknown, candidate_unknowns, linear_fit, measure

CALIBRATED_STEP = 0.2  # coded units: 10 % of the calibration range
CANDIDATE_STEP = 0.25  # a quarter of the way from off to the high end of the default range
SIGNIFICANT_T = 2.5
PARALLEL_COSINE = 0.9


def candidate_effects(study: Study, asked: list[str] | None = None) -> tuple[list[str], dict[str, str]]:
    """Effects not in the model that every test of the study can run; and why the others cannot.
    An effect that is slow on one of the study's solvers is tried only when `asked` names it."""
    chosen, refused = [], {}
    solvers = {t.solver for t in study.tests.values()}
    for name in EFFECTS:
        if name in study.model.effects:
            continue
        trial = study.with_effect(name).model
        problems = [p[1] for t in study.tests.values() for p in model_problems(trial, t.name, t.geometry, t.solver)]
        if problems:
            refused[name] = problems[0]
        elif not all(PARAMETERS[p].admits(off) for p, off in EFFECTS[name].off_values.items()):
            refused[name] = ("its 'off' is not a value of its parameters (it switches on all at once, not a "
                             "little): add it with add-effect and compare the versions in the ladder")
        elif all(GEOMETRIES[t.geometry].is_moot(name) for t in study.tests.values()):
            refused[name] = "no test of the study responds to it"
        elif solvers & set(EFFECTS[name].slow_on) and name not in (asked or []):
            refused[name] = (f"slow on {', '.join(sorted(solvers & set(EFFECTS[name].slow_on)))} (many times a "
                             "sphere run): name it in --candidates to try it")
        else:
            chosen.append(name)
    return chosen, refused


def separating_geometries(study: Study, a: str, b: str) -> list[str]:
    """Geometries on the study's solvers whose declared responses differ between effects a and b."""
    solvers = {t.solver for t in study.tests.values()}
    used = {t.geometry for t in study.tests.values()}
    out = []
    for name, g in GEOMETRIES.items():
        if not solvers & set(g.solvers) or a in g.unsupported_effects or b in g.unsupported_effects:
            continue
        ra, rb = set(g.reveals.get(a, ())), set(g.reveals.get(b, ()))
        if (ra or rb) and ra != rb:
            only = sorted(ra - rb) or sorted(rb - ra)
            who = a if ra - rb else b
            out.append((name in used, f"{name} ({', '.join(only)} respond to {who} only)"))
    return [text for _, text in sorted(out)]


def diagnose(study: Study, replicates: int = 3, workers: int | None = None, quiet: bool = False,
             candidates: list[str] | None = None, evaluator: Evaluator | None = None, write: bool = True) -> dict:
    evaluator = evaluator or Evaluator(workers, quiet)
    point, source = calibrated_point(study)
    allowed, refused = candidate_effects(study, candidates)
    if candidates:
        unknown = [c for c in candidates if c not in allowed]
        if unknown:
            from ..errors import Problem, StudyInvalid
            raise StudyInvalid([Problem("--candidates", c, refused.get(c, "not an effect" if c not in EFFECTS else
                                        "already in the model"), ", ".join(allowed)) for c in unknown])
        allowed = candidates
    items = elements(study)
    calibrated = [calibrated_unknown(study, n, point[n], CALIBRATED_STEP)
                  for n, s in study.parameters.items() if s.calibrated]
    cand_unknowns = {c: candidate_unknowns(c, CANDIDATE_STEP) for c in allowed}
    unknowns = calibrated + [u for c in allowed for u in cand_unknowns[c]]
    seeds = comparison_seeds(max(2, replicates))
    sens = measure(evaluator, study, point, unknowns, items, seeds, "diagnose",
                   variants={c: study.with_effect(c) for c in allowed})
    result = _analyse(study, sens, calibrated, cand_unknowns, point)
    result.update({"parameters": point, "parameters_from": source, "seeds": seeds, "refused": refused,
                   "runs": vars(evaluator.count), "failures": sens.failures})
    if write:
        write_result(study, "diagnosis", result, diagnosis_markdown(result))
    return result


def _analyse(study: Study, sens: Sensitivity, calibrated: list[Unknown], cand_unknowns: dict[str, list[Unknown]],
             point: dict[str, float]) -> dict:
    r = sens.residual
    finite = np.isfinite(r)
    names = [e.name for e in sens.elements]
    cal_names = [u.name for u in calibrated]
    base_fit = linear_fit(r, sens.columns(cal_names), calibrated)
    n, p = int(finite.sum()), len(calibrated)
    chi2_now = float(np.sum(r[finite] ** 2))
    dof = max(1, n - p)
    within_noise = bool(base_fit.chi2 <= chi2_dist.ppf(0.95, dof) and np.all(np.abs(r[finite]) <= 3.0))
    failing = [names[i] for i in range(len(names)) if finite[i] and abs(r[i]) > 2.0]
    t_all = sens.t_values()
    index = [u.name for u in sens.unknowns]
    ranked = []
    for effect, unknowns in cand_unknowns.items():
        together = calibrated + unknowns
        fit = linear_fit(r, sens.columns([u.name for u in together]), together)
        q = len(unknowns)
        reduction = base_fit.chi2 - fit.chi2
        threshold = float(chi2_dist.ppf(0.99, q))
        cols = [index.index(u.name) for u in unknowns]
        t_max = float(np.max(t_all[:, cols])) if cols else 0.0
        real = bool(reduction > threshold and t_max >= SIGNIFICANT_T)
        after = fit.predicted
        values = {u.name: u.actual(u.x0 + fit.step[len(calibrated) + k]) for k, u in enumerate(unknowns)}
        recal = {u.name: u.actual(u.x0 + fit.step[k]) for k, u in enumerate(calibrated)}
        ranked.append({
            "effect": effect, "physics": EFFECTS[effect].physics, "parameters": values, "recalibrated": recal,
            "chi2_after": fit.chi2, "predicted_error_after": math.sqrt(fit.chi2 / n) if n else math.nan,
            "fraction_explained": reduction / base_fit.chi2 if base_fit.chi2 > 0 else 0.0,
            "chi2_reduction": reduction, "noise_threshold": threshold, "max_sensitivity_t": t_max,
            "beyond_noise": real,
            "fixes": [names[i] for i in range(len(names)) if names[i] in failing and abs(after[i]) <= 2.0],
            "predicted_z": {names[i]: float(after[i]) for i in range(len(names)) if finite[i]},
            "sensitivity": {u.name: {names[i]: {"dz_per_step": float(sens.weighted_jacobian()[i, index.index(u.name)]
                                                                     * u.step),
                                                "t": float(t_all[i, index.index(u.name)])}
                                     for i in range(len(names))} for u in unknowns},
            "_explained": (after - base_fit.predicted)[finite]})
    ranked.sort(key=lambda c: (not c["beyond_noise"], c["chi2_after"]))
    pairs = _indistinguishable(study, [c for c in ranked if c["beyond_noise"]])
    for c in ranked:
        c.pop("_explained")
    verdict = _verdict(within_noise, ranked, pairs, failing)
    return {"study": study.name, "effects": list(study.model.effects), "elements": names,
            "z_now": {names[i]: float(r[i]) for i in range(len(names)) if finite[i]},
            "simulation_std": {names[i]: float(sens.sim_std[i]) for i in range(len(names))},
            "chi2_now": chi2_now, "chi2_recalibrated": base_fit.chi2, "weighted_error_now": math.sqrt(chi2_now / n),
            "dof": dof, "within_noise": within_noise, "failing": failing, "candidates": ranked,
            "indistinguishable": pairs, "verdict": verdict,
            "calibrated_sensitivity_t": {u.name: {names[i]: float(t_all[i, index.index(u.name)])
                                                  for i in range(len(names))} for u in calibrated}}


def _indistinguishable(study: Study, real: list[dict]) -> list[dict]:
    out = []
    for i, a in enumerate(real):
        for b in real[i + 1:]:
            ua, ub = a["_explained"], b["_explained"]
            norm = np.linalg.norm(ua) * np.linalg.norm(ub)
            cosine = float(ua @ ub / norm) if norm > 0 else 0.0
            close = abs(a["chi2_after"] - b["chi2_after"]) < max(a["noise_threshold"], b["noise_threshold"])
            if cosine > PARALLEL_COSINE and close:
                out.append({"effects": [a["effect"], b["effect"]], "cosine": cosine,
                            "separating_tests": separating_geometries(study, a["effect"], b["effect"])})
    return out


def _verdict(within_noise: bool, ranked: list[dict], pairs: list[dict], failing: list[str]) -> str:
    real = [c for c in ranked if c["beyond_noise"]]
    if within_noise and not real:
        return "The misfit is within noise: nothing is missing (no candidate reduces the error beyond noise)."
    if not real:
        return ("No candidate reduces the error beyond noise, although the misfit exceeds it"
                + (f" ({', '.join(failing)})" if failing else "") + ": check the measurements and the tests' "
                "conditions, or the misfit needs an effect outside the registry.")
    best = real[0]
    text = (f"Most likely missing: {best['effect']} (explains {best['fraction_explained']:.0%} of the misfit; "
            f"predicted weighted error {best['predicted_error_after']:.2f})")
    tied = [p for p in pairs if best["effect"] in p["effects"]]
    if tied:
        other = [e for p in tied for e in p["effects"] if e != best["effect"]]
        tests = sorted({t for p in tied for t in p["separating_tests"]})
        text += (f"; it cannot be told apart from {', '.join(other)} with the current tests"
                 + (f": add {'; or '.join(tests)}" if tests else ""))
    return text + "."


def diagnosis_markdown(d: dict) -> str:
    lines = [f"# Diagnosis: {d['study']} (effects: {', '.join(d['effects']) or 'none'})", "",
             f"**{d['verdict']}**", "",
             f"Weighted error now {d['weighted_error_now']:.3g} (chi2 {d['chi2_now']:.3g}); after recalibrating "
             f"the current parameters (linearised) chi2 {d['chi2_recalibrated']:.3g}; "
             f"{'within' if d['within_noise'] else 'beyond'} noise.", "",
             "| rank | effect | predicted error after | fraction explained | beyond noise | fixes | parameters |",
             "|---|---|---|---|---|---|---|"]
    for k, c in enumerate(d["candidates"], 1):
        params = ", ".join(f"{n} = {v:.3g}" for n, v in c["parameters"].items())
        lines.append(f"| {k} | {c['effect']} | {c['predicted_error_after']:.3g} | {c['fraction_explained']:.0%} | "
                     f"{'yes' if c['beyond_noise'] else 'no'} | {', '.join(c['fixes']) or '-'} | {params} |")
    for p in d["indistinguishable"]:
        lines += ["", f"- {p['effects'][0]} and {p['effects'][1]} cannot be told apart (cosine {p['cosine']:.2f}); "
                  f"tests that would separate them: {'; '.join(p['separating_tests']) or 'none in the library'}"]
    if d["refused"]:
        lines += ["", "Not tried: " + "; ".join(f"{k} ({v})" for k, v in d["refused"].items())]
    return "\n".join(lines) + "\n"
