"""`demcal diagnose`: which physical effect, missing from the model, would explain the misfit.

Every number a verdict rests on is measured with real solver runs:

1. At the calibrated point: the residual of every element, the sensitivities to the calibrated
   parameters (finite differences, common random numbers; evaluation/sensitivity.py), and for each candidate
   effect probes at several magnitudes across its plausible range (probes.py).
2. Refits (refit.py): the baseline (the calibrated parameters alone) and each candidate (those plus the
   effect's magnitude) get the same budget of real evaluations on fresh seeds; each hypothesis's chi2 is
   the lowest it measured. The baseline's refit also says whether the calibration it starts from was at
   a local optimum.
3. Signatures: across tests of one geometry that differ in a condition (heap size, pressure, speed) the
   residual trend in the observable's unit, and the trend each candidate produces in its probes. A
   candidate that would change the level but pushes the trend the wrong way is not the answer.
4. Verdict (candidates ranked by AIC), one of: "missing" (one candidate lowers chi2 beyond noise,
   matches the trends, and no other comes close), "indistinguishable" (another that matches the trends
   and improves the fit plausibly, by AIC and chi2_95 of its parameters, lies within noise of it by AIC,
   against the seed noise of the two refit chi2 values: the tests that would separate them are named),
   "nothing" (the refitted baseline is within noise and no candidate is beyond it), "outside" (the
   misfit exceeds noise and no registered candidate explains it).

Beyond noise: the chi2 reduction over the refitted baseline exceeds the 99 % point of chi-square with
as many degrees of freedom as the effect has parameters, twice that number (AIC), and three standard
deviations of the difference of two measured chi2 values (their seed noise), and the probes see the
effect in at least one element.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.stats import chi2 as chi2_dist

from ..errors import Problem, StudyInvalid
from ..evaluation.elements import elements
from ..evaluation.evaluator import (Evaluator, calibrated_point, distinct_runs, element_means, failures_of,
                                    values_by_element)
from ..evaluation.seeds import comparison_seeds
from ..evaluation.sensitivity import calibrated_unknown, measure_resolved
from ..geometries import GEOMETRIES
from ..model import EFFECTS
from ..params import PARAMETERS
from ..study import Study, TestDef, model_problems
from .compare import trend_groups
from .output import write_result
from .probes import make_probe, moot_tests, probe_points, setting
from .refit import (EXTRA_ROUNDS, ROUNDS, Evaluation, Hypothesis, adapt_trust, chi2_noise_sd, correction, propose,
                    score, unfinished)

CALIBRATED_STEP = 0.2  # coded units: 10 % of the calibration range
REFIT_SEED_BASE = 2000  # refit evaluations: seeds 2001, 2002, ...: fresh for every hypothesis alike
WITHIN_NOISE_Z = 3.0
# the misfit is beyond noise when chi2 exceeds this quantile of chi-square (dof = elements - parameters): a
# 95 % point alone calls one correct model in twenty incomplete, before the laboratory's model-form
# differences (its tools, its packing, its post-processing) add their share
WITHIN_NOISE_QUANTILE = 0.99
# two candidates tie when their AIC differ by less than this many sd of their two refit chi2 values' seed
# noise (or chi2(1) 95 %)
TIE_Z = 3.0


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


def separating_geometries(study: Study, a: str, b: str) -> list[tuple[str, str]]:
    """Geometries on the study's solvers whose declared responses differ between effects a and b, as
    (geometry, why); those the study does not use yet first."""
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
            out.append((name in used, name, f"{name} ({', '.join(only)} respond to {who} only; declared)"))
    return [(name, text) for _, name, text in sorted(out)]


def _separating_test(study: Study, geometry: str) -> TestDef:
    """A test of `geometry` at its documented small size, on a solver of the study."""
    g = GEOMETRIES[geometry]
    solver = sorted({t.solver for t in study.tests.values()} & set(g.solvers))[0]
    return TestDef(f"separating_{geometry}", geometry, solver, {**g.defaults(), **dict(g.tiny_conditions)}, {},
                   timeout_s=600.0)


def _predicted_difference(evaluator: Evaluator, study: Study, point: dict[str, float], tie: dict,
                          rows: dict[str, dict], seeds: list[int]) -> None:
    """Run the first separating test of a tie at both candidates' refitted points (real runs): the
    difference the laboratory would see, per declared observable, in its unit."""
    if not tie["separating"]:
        return
    geometry = tie["separating"][0][0]
    test = _separating_test(study, geometry)
    points = []
    for effect in tie["effects"]:
        variant = replace(study.with_effect(effect), tests={**study.tests, test.name: test})
        row = rows[effect]
        points.append((variant, {**point, **row["recalibrated"], **row["parameters"]}, [test.name]))
    results = evaluator.run(points, seeds, label=f"diagnose: {geometry} to separate {' and '.join(tie['effects'])}")
    g = GEOMETRIES[geometry]
    units = {o.name: o.unit for o in g.observables}
    observables = sorted(set(g.reveals.get(tie["effects"][0], ())) ^ set(g.reveals.get(tie["effects"][1], ())))
    values = []
    for got in results:
        ok = [r.responses for r in got.get(test.name, []) if r.ok]
        values.append({o: np.array([v[o] for v in ok], float) for o in observables
                       if ok and all(isinstance(v.get(o), (int, float)) for v in ok)})
    failures = sorted({f"{r.failure.reason.name.lower()}: {r.failure.message}" for got in results for rs in got.values()
                       for r in rs if not r.ok})
    a, b = tie["effects"]
    shown = {}
    for o in observables:
        if o in values[0] and o in values[1]:
            va, vb = values[0][o], values[1][o]
            shown[o] = {a: float(np.mean(va)), b: float(np.mean(vb)), "unit": units[o],
                        "separates": separates(va, vb)}
    tie["predicted_difference"] = {
        "test": geometry, "conditions": dict(g.tiny_conditions), "seeds": seeds, "failures": failures,
        "values": shown, "runs": distinct_runs(*results)}


def separates(a: np.ndarray, b: np.ndarray) -> bool:
    """Do two sets of replicate values of one observable differ beyond their seed scatter (3 standard
    errors of the difference of the means), and by more than 1 % of their size? Equal deterministic
    values do not: the test would not tell the two refitted points apart."""
    diff = abs(float(np.mean(a)) - float(np.mean(b)))
    se = math.sqrt((np.var(a, ddof=1) / len(a) if len(a) > 1 else 0.0) + (np.var(b, ddof=1) / len(b) if len(b) > 1 else 0.0))
    return bool(diff > 3.0 * se and diff > 0.01 * max(abs(float(np.mean(a))), abs(float(np.mean(b))), 1e-12))


def _chosen_candidates(study: Study, candidates: list[str] | None) -> tuple[list[str], dict[str, str]]:
    allowed, refused = candidate_effects(study, candidates)
    if candidates:
        unknown = [c for c in candidates if c not in allowed]
        if unknown:
            raise StudyInvalid([Problem("--candidates", c, refused.get(c, "not an effect" if c not in EFFECTS else
                                        "already in the model"), ", ".join(allowed)) for c in unknown])
        allowed = candidates
    return allowed, refused


def diagnose(study: Study, replicates: int = 3, workers: int | None = None, quiet: bool = False,
             candidates: list[str] | None = None, evaluator: Evaluator | None = None, write: bool = True) -> dict:
    evaluator = evaluator or Evaluator(workers, quiet)
    point, source = calibrated_point(study)
    allowed, refused = _chosen_candidates(study, candidates)
    items = elements(study)
    calibrated = [calibrated_unknown(study, n, point[n], CALIBRATED_STEP)
                  for n, s in study.parameters.items() if s.calibrated]
    seeds = comparison_seeds(max(2, replicates))
    sens = measure_resolved(evaluator, study, point, calibrated, items, seeds, "diagnose: sensitivities")
    base_runs = evaluator.count.runs
    probes, probe_runs = _probes(evaluator, study, point, allowed, items, seeds)
    hypotheses = [Hypothesis("baseline", None)] + [Hypothesis(c, probes[c]) for c in allowed]
    refit_seeds = [REFIT_SEED_BASE + i for i in range(1, len(seeds) + 1)]
    _refit(evaluator, study, point, calibrated, sens, hypotheses, refit_seeds, items)
    _controls(evaluator, study, point, calibrated, sens, hypotheses, refit_seeds, items)
    result = analyse(study, sens, calibrated, hypotheses, items)
    rows = {c["effect"]: c for c in result["candidates"]}
    for tie in result["indistinguishable"]:
        _predicted_difference(evaluator, study, point, tie, rows, refit_seeds)
    result["verdict"] = _tie_text(result)
    result.pop("verdict_template")
    for c in result["candidates"]:
        c["runs"] = {"probes": probe_runs[c["effect"]], "refit": next(h.runs for h in hypotheses
                                                                      if h.name == c["effect"])}
    result["baseline"]["runs"] = {"sensitivities": base_runs, "refit": hypotheses[0].runs}
    result.update({"parameters": point, "parameters_from": source, "seeds": seeds, "refit_seeds": refit_seeds,
                   "refused": refused, "runs": vars(evaluator.count), "failures": sens.failures})
    if write:
        write_result(study, "diagnosis", result, diagnosis_markdown(result))
    return result


def _probes(evaluator: Evaluator, study: Study, point: dict[str, float], allowed: list[str], items, seeds):
    """Every candidate's probes in one batch (every core busy), with the base point's seeds."""
    points, owner = [(study, point, list(study.tests))], []
    for c in allowed:
        mine = probe_points(study, point, c)
        points += mine
        owner += [c] * len(mine)
    results = evaluator.run(points, seeds, label="diagnose: probes")
    base_values = values_by_element(results[0], items)
    probes, runs = {}, {}
    for c in allowed:
        mine = [r for r, o in zip(results[1:], owner) if o == c]
        values = [values_by_element(r, items) for r in mine]
        probes[c] = make_probe(c, base_values, values, items, sorted({f for got in mine for f in failures_of(got)}))
        runs[c] = distinct_runs(*mine)
    return probes, runs


def _refit(evaluator: Evaluator, study: Study, point: dict[str, float], calibrated, sens, hypotheses, seeds, items):
    """ROUNDS real evaluations of every hypothesis (all hypotheses of a round in one batch), then up to
    EXTRA_ROUNDS more for each hypothesis whose surrogate, corrected at its real points, still predicts
    a chi2 lower than that point's by more than noise (a steep response overshot, a step cut by the trust
    region): the same rule for the baseline and every candidate, so no hypothesis is judged on a refit
    that had not finished. Each hypothesis's trust region follows its own real runs (`adapt_trust`);
    its steps start from its best real point once that beats the calibrated point, else from the
    calibrated point."""
    r, jw, sigma = sens.residual, sens.columns([u.name for u in calibrated]), sens.sigma
    x0 = np.array([u.x0 for u in calibrated])
    lower, upper = np.array([u.lower for u in calibrated]), np.array([u.upper for u in calibrated])
    measured = np.array([e.measured for e in items])
    required = np.isfinite(r)
    tau = _tau(sens)
    chi2_start = float(np.sum(r[required] ** 2))  # the calibrated point: where every refit starts
    for k in range(ROUNDS + EXTRA_ROUNDS):
        active, proposals, points, centres = [], [], [], []
        for h in hypotheses:
            centre = h.best.coded if h.best is not None and h.best.chi2 < chi2_start else x0
            ev = propose(r, jw, sigma, x0, lower, upper, h.probe, correction(h, r, jw, sigma, x0, chi2_start), centre,
                         h.trust)
            if k >= ROUNDS and not unfinished(h.best, ev, tau):
                continue
            active.append(h)
            proposals.append(ev)
            centres.append(centre)
            values = {**point, **{u.name: u.actual(x) for u, x in zip(calibrated, ev.coded)}}
            variant = study
            if h.probe is not None:
                values.update(setting(h.name, ev.magnitude))
                variant = study.with_effect(h.name)
            points.append((variant, values, list(study.tests)))
        if not active:
            break
        label = f"diagnose: refit round {k + 1} of {ROUNDS}" if k < ROUNDS else \
            f"diagnose: refit round {k + 1} ({', '.join(h.name for h in active)}: not finished)"
        results = evaluator.run(points, seeds, label=label)
        for h, ev, runs, centre in zip(active, proposals, results, centres):
            reference = min(chi2_start, h.best.chi2) if h.best is not None else chi2_start
            score(ev, element_means(values_by_element(runs, items), items), measured, sigma, required)
            ev.failures = failures_of(runs)
            h.evaluations.append(ev)
            h.runs += distinct_runs(runs)
            adapt_trust(h, ev, reference, centre)


def _controls(evaluator: Evaluator, study: Study, point: dict[str, float], calibrated, sens, hypotheses, seeds,
              items) -> None:
    """The baseline at each candidate's refitted calibrated coordinates, the effect off (one real point per
    candidate that beat the baseline, in one batch). A candidate's gain is the effect's only when the
    calibrated parameters alone, moved where its refit moved them, do not reach it too: a calibration that
    had stalled (a jumpy response, a step the trust region kept too short) is so not taken for a missing
    effect. These points join the baseline's refit; its chi2 stays the lowest it measured."""
    base = hypotheses[0]
    measured = np.array([e.measured for e in items])
    required = np.isfinite(sens.residual)
    reference = base.best.chi2 if base.best is not None else math.inf
    chosen = [h for h in hypotheses[1:] if h.best is not None and h.best.chi2 < reference
              and not any(np.allclose(h.best.coded, e.coded) for e in base.evaluations)]
    if not chosen:
        return
    points = [(study, {**point, **{u.name: u.actual(x) for u, x in zip(calibrated, h.best.coded)}}, list(study.tests))
              for h in chosen]
    results = evaluator.run(points, seeds, label="diagnose: the baseline where each candidate's refit went")
    for h, runs in zip(chosen, results):
        ev = Evaluation(h.best.coded.copy(), np.zeros(0), np.full(len(items), math.nan), origin=h.name)
        score(ev, element_means(values_by_element(runs, items), items), measured, sens.sigma, required)
        ev.failures = failures_of(runs)
        base.evaluations.append(ev)
        base.runs += distinct_runs(runs)


def _tau(sens) -> np.ndarray:
    """Seed noise of a simulated mean over the replicates, in units of each element's sigma."""
    n = max((len(v) for v in sens.base_values.values()), default=1)
    return sens.sim_std / math.sqrt(n) / sens.sigma


def _trend_signatures(groups: list[dict], items, sens, probe, magnitude: np.ndarray) -> list[dict]:
    """Per trend group: the residual trend seen at the calibrated point (unit, sd) and the one the
    candidate produces in its probes at `magnitude`; matches when it pushes against the seen one."""
    out = []
    resid = sens.mean - np.array([e.measured for e in items])
    for g in groups:
        a, b = g["order"][0], g["order"][-1]
        seen = float(resid[b] - resid[a])
        sd = float(math.hypot(sens.sigma[a], sens.sigma[b]))
        shift = probe.at(magnitude) if probe is not None else np.zeros(len(items))
        produced = float(shift[b] - shift[a])
        se = probe.se_at(magnitude) if probe is not None else np.zeros(len(items))
        produced_sd = float(math.hypot(se[a], se[b]))
        significant = abs(seen) > 2.0 * sd
        matches = (not significant) or (produced * seen < 0 and abs(produced) > 2.0 * produced_sd)
        out.append({"condition": g["condition"], "observable": g["observable"], "unit": items[a].unit,
                    "from": g["values"][0], "to": g["values"][-1], "seen": seen, "seen_sd": sd,
                    "significant": bool(significant), "produced": produced, "produced_sd": produced_sd,
                    "matches": bool(matches)})
    return out


def _hypothesis_row(h: Hypothesis, items, calibrated, n: int, p: int) -> dict:
    best = h.best
    k = len(EFFECTS[h.name].off_values) if h.probe is not None else 0
    chi2 = best.chi2 if best is not None else math.inf
    return {"chi2_after": chi2, "error_after": math.sqrt(chi2 / n) if n and math.isfinite(chi2) else math.nan,
            "max_abs_z_after": float(np.nanmax(np.abs(best.z))) if best is not None else math.nan,
            "z_after": {e.name: float(z) for e, z in zip(items, best.z)} if best is not None else {},
            "recalibrated": {u.name: u.actual(x) for u, x in zip(calibrated, best.coded)} if best is not None else {},
            "rounds": [{"magnitude": ev.magnitude.tolist(),
                        "predicted_chi2": None if ev.origin else ev.predicted_chi2, "chi2": ev.chi2,
                        "failures": ev.failures, **({"at_refit_of": ev.origin} if ev.origin else {})}
                       for ev in h.evaluations],
            "parameters_added": k, "aic": chi2 + 2 * (p + k), "bic": chi2 + (p + k) * math.log(max(n, 1))}


def analyse(study: Study, sens, calibrated, hypotheses: list[Hypothesis], items) -> dict:
    r = sens.residual
    finite = np.isfinite(r)
    names = [e.name for e in items]
    n, p = int(finite.sum()), len(calibrated)
    tau = _tau(sens)
    chi2_now = float(np.sum(r[finite] ** 2))
    base = hypotheses[0]
    base_row = _hypothesis_row(base, items, calibrated, n, p)
    z0, chi2_0 = (base.best.z, base.best.chi2) if base_row["chi2_after"] < chi2_now else (r, chi2_now)
    sd_now, sd_0 = chi2_noise_sd(r, tau), chi2_noise_sd(z0, tau)
    converge_threshold = max(float(chi2_dist.ppf(0.99, max(p, 1))), 3.0 * math.hypot(sd_now, sd_0))
    base_row.update({"chi2_now": chi2_now, "chi2_best": chi2_0, "improvement": chi2_now - chi2_0,
                     "noise_threshold": converge_threshold,
                     "converged": bool(chi2_now - chi2_0 <= converge_threshold)})
    dof = max(1, n - p)
    within_noise = bool(chi2_0 <= chi2_dist.ppf(WITHIN_NOISE_QUANTILE, dof)
                        and np.all(np.abs(z0[np.isfinite(z0)]) <= WITHIN_NOISE_Z))
    failing = [names[i] for i in range(len(names)) if finite[i] and abs(r[i]) > 2.0]
    groups = trend_groups(study, items)
    ranked = []
    for h in hypotheses[1:]:
        row = _hypothesis_row(h, items, calibrated, n, p)
        best = h.best
        found = best.magnitude if best is not None else np.zeros(len(h.probe.parameters))
        # the trend the effect produces: where the refit put it, or at full magnitude when the refit left it off
        magnitude = found if np.any(found > 0) else np.full(len(found), float(h.probe.magnitudes[-1]))
        zc = best.z if best is not None else np.full(len(r), math.nan)
        k = row["parameters_added"]
        reduction = chi2_0 - row["chi2_after"]
        own_sd = chi2_noise_sd(zc, tau)
        noise_sd = math.hypot(sd_0, own_sd)
        threshold = max(float(chi2_dist.ppf(0.99, k)), 2.0 * k, 3.0 * noise_sd)
        seen = h.probe.seen(items)
        trends = _trend_signatures(groups, items, sens, h.probe, magnitude)
        beyond = bool(reduction > threshold and seen.any())
        # an alternative to a candidate beyond noise: it must improve the fit by the information criteria
        # alone (the seed-noise bar asks whether anything is missing, not which)
        plausible = bool(reduction > max(float(chi2_dist.ppf(0.95, max(k, 1))), 2.0 * k) and seen.any())
        left = zc[np.isfinite(zc)]
        within_after = bool(row["chi2_after"] <= chi2_dist.ppf(WITHIN_NOISE_QUANTILE, max(1, n - p - k))
                            and np.all(np.abs(left) <= WITHIN_NOISE_Z))
        row.update({
            "effect": h.name, "physics": EFFECTS[h.name].physics,
            "magnitude": {n: float(a) for n, a in zip(h.probe.parameters, found)},
            "parameters": setting(h.name, found),
            "fraction_explained": max(0.0, reduction) / chi2_0 if chi2_0 > 0 else 0.0,
            "chi2_reduction": reduction, "noise_threshold": threshold, "chi2_noise_sd": noise_sd,
            "chi2_own_noise_sd": own_sd,
            "beyond_noise": beyond, "plausible": plausible, "within_noise_after": within_after,
            "matches_trends": all(t["matches"] for t in trends), "trends": trends,
            "reveals_measured": [names[i] for i in range(len(names)) if seen[i]],
            "not_run_on": sorted(moot_tests(study, h.name)),
            "probe": {"magnitudes": h.probe.magnitudes.tolist(),
                      "shift": {par: {names[i]: h.probe.shift[k, :, i].tolist() for i in range(len(names))}
                                for k, par in enumerate(h.probe.parameters)},
                      "se": {par: {names[i]: h.probe.se[k, :, i].tolist() for i in range(len(names))}
                             for k, par in enumerate(h.probe.parameters)},
                      "failures": h.probe.failures},
            "fixes": [names[i] for i in range(len(names)) if names[i] in failing and np.isfinite(zc[i])
                      and abs(zc[i]) <= 2.0]})
        ranked.append(row)
    # by AIC: a candidate with more parameters must lower chi2 by 2 per parameter to rank above another
    ranked.sort(key=lambda c: (not (c["beyond_noise"] and c["matches_trends"]), c["aic"], c["chi2_after"]))
    ties = _ties(study, ranked, items)
    kind, verdict = _verdict(within_noise, ranked, ties, failing, base_row)
    out = {"study": study.name, "effects": list(study.model.effects), "elements": names,
            "z_now": {names[i]: float(r[i]) for i in range(len(names)) if finite[i]},
            "simulation_std": {names[i]: float(sens.sim_std[i]) for i in range(len(names))},
            "sigma": {names[i]: float(sens.sigma[i]) for i in range(len(names))},
            "chi2_now": chi2_now, "chi2_recalibrated": chi2_0, "weighted_error_now": math.sqrt(chi2_now / n),
            "dof": dof, "within_noise": within_noise, "failing": failing, "baseline": base_row,
            "candidates": ranked, "indistinguishable": ties, "verdict_template": verdict, "verdict_kind": kind,
            "calibrated_sensitivity_t": {u.name: {names[i]: float(sens.t_values()[i, j]) for i in range(len(names))}
                                         for j, u in enumerate(calibrated)}}
    out["verdict"] = _tie_text(out)
    return out


def _ties(study: Study, ranked: list[dict], items) -> list[dict]:
    """The best candidate beyond noise that matches the trends, and every other candidate that matches
    them, improves the fit plausibly (AIC and chi2_95 of its parameters: `plausible`) and lies within
    noise of it: the data cannot tell them apart, whether or not the other clears the bar of "something
    is missing" by itself."""
    leaders = [c for c in ranked if c["beyond_noise"] and c["matches_trends"]]
    if not leaders:
        return []
    best, out = leaders[0], []
    for other in ranked:
        if other is best or not (other["matches_trends"] and other["plausible"]):
            continue
        # the AIC gap (chi2 and 2 per parameter), against the seed noise of the two refit chi2 values alone:
        # the baseline's noise enters each candidate's bar of "beyond noise", not their difference
        gap = other["aic"] - best["aic"]
        if gap < max(float(chi2_dist.ppf(0.95, 1)),
                     TIE_Z * math.hypot(best["chi2_own_noise_sd"], other["chi2_own_noise_sd"])):
            za, zb = best["z_after"], other["z_after"]
            diff = {e.name: (za[e.name] - zb[e.name]) for e in items if e.name in za and e.name in zb}
            measured = sorted(set(best["reveals_measured"]) ^ set(other["reveals_measured"]))
            out.append({"effects": [best["effect"], other["effect"]], "aic_gap": gap,
                        "chi2_gap": other["chi2_after"] - best["chi2_after"],
                        "largest_z_difference": max(diff.items(), key=lambda kv: abs(kv[1]), default=(None, 0.0)),
                        "moved_by_one_only": measured,
                        "separating": separating_geometries(study, best["effect"], other["effect"])})
            out[-1]["separating_tests"] = [text for _, text in out[-1]["separating"]]
    return out


def _verdict(within_noise: bool, ranked: list[dict], ties: list[dict], failing: list[str],
             baseline: dict) -> tuple[str, str]:
    note = ""
    if not baseline["converged"]:
        note = (f" The calibration was not at a local optimum: refitting its own parameters lowered chi2 from "
                f"{baseline['chi2_now']:.3g} to {baseline['chi2_best']:.3g} (real runs); the candidates were judged "
                f"against that refit. Run `demcal calibrate` again to continue it.")
    real = [c for c in ranked if c["beyond_noise"] and c["matches_trends"]]
    wrong_trend = [c["effect"] for c in ranked if c["beyond_noise"] and not c["matches_trends"]]
    trend_note = (f" {', '.join(wrong_trend)} would lower the error but pushes the trend across conditions the "
                  "wrong way, so it is not the answer." if wrong_trend else "")
    if not real:
        if within_noise:
            return "nothing", ("The misfit is within noise: nothing is missing (no candidate reduces the error "
                               "beyond noise)." + trend_note + note)
        return "outside", ("No candidate reduces the error beyond noise, although the misfit exceeds it"
                           + (f" ({', '.join(failing)})" if failing else "") + ": check the measurements and the "
                           "tests' conditions, or the misfit needs an effect outside the registry." + trend_note + note)
    best = real[0]
    text = (f"Most likely missing: {best['effect']} (explains {best['fraction_explained']:.0%} of the misfit; "
            f"weighted error after a real refit {best['error_after']:.2f}, chi2 {best['chi2_after']:.3g} against "
            f"{baseline['chi2_best']:.3g} without it)")
    if ties:
        other = [e for t in ties for e in t["effects"] if e != best["effect"]]
        text = (f"Cannot be told apart with these tests: {best['effect']} (first) and {', '.join(other)} (refit "
                f"chi2 within noise of each other)")
        return "indistinguishable", text + "{separating}." + trend_note + note
    if not best["within_noise_after"]:
        text += ("; it explains only part of the misfit: after it, "
                 + ", ".join(f"{k} (z {v:+.1f})" for k, v in best["z_after"].items() if abs(v) > 2.0)
                 + " still exceed noise, so more is missing or the tests' conditions differ")
    return "missing", text + "." + trend_note + note


def _tie_text(d: dict) -> str:
    """The verdict with the separating test of each tie and the difference it would show."""
    template = d["verdict_template"]
    if "{separating}" not in template:
        return template
    parts = []
    for t in d["indistinguishable"]:
        if not t["separating_tests"]:
            parts.append(f"no test in the library is declared to separate {' and '.join(t['effects'])}")
            continue
        diff = t.get("predicted_difference", {})
        values = diff.get("values", {})
        shown = "; ".join(f"{o} {v[t['effects'][0]]:.3g} vs {v[t['effects'][1]]:.3g} {v['unit']}"
                          for o, v in values.items())
        if shown and not any(v.get("separates", True) for v in values.values()):
            shown = (f": at the two refitted points it gives {shown} (real runs, {diff['runs']}), no difference "
                     "beyond its seed scatter: at these points it would not separate them either")
        elif shown:
            shown = f": at the two refitted points it gives {shown} (real runs, {diff['runs']})"
        elif diff.get("failures"):
            shown = f" (its runs at the refitted points failed: {'; '.join(diff['failures'])})"
        parts.append(f"add {t['separating_tests'][0]}{shown}")
    return template.replace("{separating}", "; " + "; ".join(parts))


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
        lines += ["", "## Trends across conditions (residual change, first to last, in the unit)", ""]
        for effect, t in trends:
            lines.append(f"- {effect}: {t['observable']} over {t['condition']} {t['from']:g} -> {t['to']:g}: seen "
                         f"{t['seen']:+.3g} ± {t['seen_sd']:.2g} {t['unit']}, the effect produces {t['produced']:+.3g} "
                         f"± {t['produced_sd']:.2g}: {'matches' if t['matches'] else 'does not match'}")
    for p in d["indistinguishable"]:
        lines += ["", f"- {p['effects'][0]} and {p['effects'][1]} cannot be told apart (AIC gap {p['aic_gap']:.3g}, "
                  f"chi2 gap {p['chi2_gap']:.3g}); "
                  f"tests that would separate them: {'; '.join(p['separating_tests']) or 'none in the library'}"]
    if d["refused"]:
        lines += ["", "Not tried: " + "; ".join(f"{k} ({v})" for k, v in d["refused"].items())]
    return "\n".join(lines) + "\n"
