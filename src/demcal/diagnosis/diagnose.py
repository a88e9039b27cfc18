"""`demcal diagnose`: which physical effect, missing from the model, would explain the misfit.

Every number a verdict rests on is measured with real solver runs:

1. At the calibrated point: the residual of every element, the sensitivities to the calibrated
   parameters (finite differences, common random numbers; evaluation/sensitivity.py), and for each candidate
   effect probes at several magnitudes across its plausible range (probes.py).
2. Refits (refit.py): the baseline (the calibrated parameters alone) and each candidate (those plus the
   effect's magnitude) get the same budget of real evaluations on fresh seeds. The best point of the
   baseline and of each candidate that beat it is then run again on seeds of its own, twice as many
   (`_confirm`), and the calibrated point with them: the chi2 judged is that point's, not the luckiest of
   several noisy values, and carries less seed noise. When no candidate leads, one whose gain passes
   every bar of "beyond noise" but the seed noise's is settled by more seeds (`settle`): its point and
   the baseline's run on twice the confirmation's seeds. A refit whose confirmed point is worse than
   the refit measured it by more than noise (its few seeds were lucky) continues on the confirmation's
   seeds, and the baseline's with it (`continue_unheld`). A candidate whose refit did not beat the
   baseline's refit but lies below the baseline's confirmation is confirmed too (`confirm_rest`): no
   chi2 of a refit's few seeds is judged against a confirmed one.
   The baseline's refit also says whether the calibration it starts from was at a local optimum.
3. Signatures: across tests of one geometry that differ in a condition (heap size, pressure, speed) the
   residual trend in the observable's unit with the standard errors of the means, the trend each
   candidate produces in its probes, and the trend left after its refit. A candidate that would change
   the level but pushes the trend the wrong way is not the answer; of two within noise by chi2, one
   whose refit leaves a trend the other's does not is set apart, when the two refits' trends differ
   beyond the model's seed scatter (both are measured against the same laboratory means); of refits
   still tied, one whose probes move the trends the way the measurements go leads, and one whose probes
   do not and whose refit leaves them is set apart (verdict.signature_z).
4. Verdict (candidates ranked by AIC), one of: "missing" (one candidate lowers chi2 beyond noise,
   matches the trends, and no other comes close), "indistinguishable" (another that matches the trends
   and improves the fit plausibly, by AIC and chi2_95 of its parameters, lies within noise of it by AIC,
   against the seed noise of the two refit chi2 values: the tests that would separate them are named),
   "nothing" (no candidate is beyond noise and every element of the refitted baseline lies within 3
   combined sd; its chi2 may still exceed the chi-square bar, which assumes the model reproduces the
   test as run: a laboratory's tools, packing and post-processing leave a misfit spread over every
   element that no physical effect removes, and the verdict then says so), "outside" (no candidate is
   beyond noise and some element stays beyond 3 sd: no registered effect explains it).

The judging of 3-4 is verdict.py's; the Markdown, output.py's.

Beyond noise: the chi2 reduction over the refitted baseline exceeds the 99 % point of chi-square with
as many degrees of freedom as the effect has parameters, twice that number (AIC), and three standard
deviations of the difference of two measured chi2 values (their seed noise), and the probes see the
effect in at least one element.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..errors import Problem, StudyInvalid
from ..evaluation.elements import elements
from ..evaluation.evaluator import (Evaluator, calibrated_point, distinct_runs, element_means, failures_of,
                                    values_by_element)
from ..evaluation.scatter import seed_noise
from ..evaluation.seeds import REFIT_SEED_BASE, comparison_seeds
from ..evaluation.sensitivity import calibrated_unknown, finite_differences, measure_resolved
from ..geometries import GEOMETRIES
from ..model import EFFECTS
from ..params import PARAMETERS
from ..solvers import solvers_running
from ..study import Study, TestDef, model_problems
from .output import diagnosis_markdown, write_result
from .probes import make_probe, probe_points, setting
from .refit import (CONFIRM_FACTOR, EXTRA_ROUNDS, HOLD_ROUNDS, ROUNDS, SETTLE_FACTOR, TRUST_START, Evaluation,
                    Hypothesis, adapt_trust, correction, held, propose, score, unfinished)
from .spread import replicate_scatter
from .verdict import analyse, leads, tie_text

CALIBRATED_STEP = 0.2  # coded units: 10 % of the calibration range
CONFIRM_SEED_BASE = 3000  # confirmations of the best points: seeds 3001, 3002, ...
RECONFIRM_SEED_BASE = 4000  # confirmations of the best points of refits continued on the confirmation's seeds
MAX_CONFIRMED = 3  # candidates confirmed besides the baseline (those of the lowest refit chi2)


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
        elif (slow := solvers & set(solvers_running("slow_effects", name))) and name not in (asked or []):
            refused[name] = (f"slow on {', '.join(sorted(slow))} (many times a sphere run): name it in "
                             "--candidates to try it")
        else:
            chosen.append(name)
    return chosen, refused


def _separating_test(study: Study, geometry: str) -> TestDef:
    """A test of `geometry` at its documented small size, on a solver of the study."""
    g = GEOMETRIES[geometry]
    solver = sorted({t.solver for t in study.tests.values()} & set(solvers_running("geometries", geometry)))[0]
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
    # the seed scatter every sigma of the diagnosis uses: pooled over the calibration's and the comparisons'
    # runs (these sensitivities' among them), never a diagnosis's own refits (seeds REFIT_SEED_BASE and up),
    # so a diagnosis run again from the same calibration judges by the same sigma as the first
    sens = measure_resolved(evaluator, study, point, calibrated, items, seeds, "diagnose: sensitivities",
                            below_seed=REFIT_SEED_BASE)
    scatter = replicate_scatter(items, sens.sim_std, sens.sim_dof)
    base_runs = evaluator.count.runs
    probes, probe_runs = _probes(evaluator, study, point, allowed, items, seeds)
    hypotheses = [Hypothesis("baseline", None)] + [Hypothesis(c, probes[c]) for c in allowed]
    refit_seeds = [REFIT_SEED_BASE + i for i in range(1, len(seeds) + 1)]
    _refit(evaluator, study, point, calibrated, sens, hypotheses, refit_seeds, items)
    _controls(evaluator, study, point, calibrated, sens, hypotheses, refit_seeds, items)
    confirm_seeds = [CONFIRM_SEED_BASE + i for i in range(1, CONFIRM_FACTOR * len(refit_seeds) + 1)]
    _confirm(evaluator, study, point, calibrated, sens, hypotheses, confirm_seeds, items)
    reconfirm_seeds = [RECONFIRM_SEED_BASE + i for i in range(1, len(confirm_seeds) + 1)]
    continued = continue_unheld(evaluator, study, point, calibrated, sens, hypotheses, confirm_seeds, reconfirm_seeds,
                                items)
    late = confirm_rest(evaluator, study, point, calibrated, sens, hypotheses, confirm_seeds, items)
    result = analyse(study, sens, calibrated, hypotheses, items, scatter)
    undecided = to_settle(result)
    settle_seeds = []
    if undecided:
        settle_seeds = [CONFIRM_SEED_BASE + i for i in range(1, SETTLE_FACTOR * len(confirm_seeds) + 1)]
        settle(evaluator, study, point, calibrated, sens, hypotheses, undecided, settle_seeds, items)
        late += confirm_rest(evaluator, study, point, calibrated, sens, hypotheses, confirm_seeds, items)
        result = analyse(study, sens, calibrated, hypotheses, items, scatter)
    rows = {c["effect"]: c for c in result["candidates"]}
    for tie in result["indistinguishable"]:
        _predicted_difference(evaluator, study, point, tie, rows, refit_seeds)
    result["verdict"] = tie_text(result)
    result.pop("verdict_template")
    for c in result["candidates"]:
        c["runs"] = {"probes": probe_runs[c["effect"]], "refit": next(h.runs for h in hypotheses
                                                                      if h.name == c["effect"])}
    result["baseline"]["runs"] = {"sensitivities": base_runs, "refit": hypotheses[0].runs}
    result.update({"parameters": point, "parameters_from": source, "seeds": seeds, "refit_seeds": refit_seeds,
                   "confirm_seeds": confirm_seeds,
                   "continued": {"hypotheses": continued, "seeds": confirm_seeds if continued else [],
                                 "reconfirm_seeds": reconfirm_seeds if continued else []},
                   "confirmed_late": late,
                   "settled": {"candidates": undecided, "seeds": settle_seeds},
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


def _surrogate(sens, calibrated):
    """What every refit's surrogate is built from: the calibrated point's residual, the sensitivities to the
    calibrated parameters and the sigmas (z units), and the calibrated point and bounds (coded units)."""
    return (sens.residual, sens.columns([u.name for u in calibrated]), sens.sigma, np.array([u.x0 for u in calibrated]),
            np.array([u.lower for u in calibrated]), np.array([u.upper for u in calibrated]))


def _refit(evaluator: Evaluator, study: Study, point: dict[str, float], calibrated, sens, hypotheses, seeds, items):
    """ROUNDS real evaluations of every hypothesis (all hypotheses of a round in one batch), then up to
    EXTRA_ROUNDS more for each hypothesis whose surrogate, corrected at its real points, still predicts
    a chi2 lower than that point's by more than noise (a steep response overshot, a step cut by the trust
    region): the same rule for the baseline and every candidate, so no hypothesis is judged on a refit
    that had not finished. Each hypothesis's trust region follows its own real runs (`adapt_trust`);
    its steps start from its best real point once that beats the calibrated point, else from the
    calibrated point."""
    r, jw, sigma, x0, lower, upper = _surrogate(sens, calibrated)
    measured = np.array([e.measured for e in items])
    required = np.isfinite(r)
    tau = seed_noise(sens)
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
            points.append(_point_of(study, point, calibrated, h, ev))
        if not active:
            break
        label = f"diagnose: refit round {k + 1} of {ROUNDS}" if k < ROUNDS else \
            f"diagnose: refit round {k + 1} ({', '.join(h.name for h in active)}: not finished)"
        results = evaluator.run(points, seeds, label=label)
        for h, ev, runs, centre in zip(active, proposals, results, centres):
            reference = min(chi2_start, h.best.chi2) if h.best is not None else chi2_start
            _record(h, ev, runs, items, measured, sigma, required)
            adapt_trust(h, ev, reference, centre)


def _at(point: dict[str, float], calibrated, coded: np.ndarray) -> dict[str, float]:
    """The calibrated point with the calibrated parameters at coded coordinates `coded`."""
    return {**point, **{u.name: u.actual(x) for u, x in zip(calibrated, coded)}}


def _point_of(study: Study, point: dict[str, float], calibrated, h: Hypothesis, ev: Evaluation):
    """What the evaluator runs for evaluation `ev` of hypothesis h: (study variant, values, tests). A
    baseline control runs the baseline (the effect off)."""
    values = _at(point, calibrated, ev.coded)
    if h.probe is None or ev.origin:
        return study, values, list(study.tests)
    return study.with_effect(h.name), {**values, **setting(h.name, ev.magnitude)}, list(study.tests)


def _record(h: Hypothesis, ev: Evaluation, runs, items, measured: np.ndarray, sigma: np.ndarray,
            required: np.ndarray) -> None:
    """Score one real point of hypothesis h and add it (and its solver runs) to h's refit."""
    score(ev, element_means(values_by_element(runs, items), items), measured, sigma, required)
    ev.failures = failures_of(runs)
    h.evaluations.append(ev)
    h.runs += distinct_runs(runs)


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
    points = [(study, _at(point, calibrated, h.best.coded), list(study.tests)) for h in chosen]
    results = evaluator.run(points, seeds, label="diagnose: the baseline where each candidate's refit went")
    for h, runs in zip(chosen, results):
        ev = Evaluation(h.best.coded.copy(), np.zeros(0), np.full(len(items), math.nan), origin=h.name)
        _record(base, ev, runs, items, measured, sens.sigma, required)


def _confirm(evaluator: Evaluator, study: Study, point: dict[str, float], calibrated, sens, hypotheses, seeds,
             items) -> None:
    """The best point of the baseline and of each contender (a candidate whose refit beat the baseline's;
    the MAX_CONFIRMED lowest) run again on `seeds`, all in one batch: the chi2 each is judged by is then
    the chi2 of its point, not the luckiest of several noisy ones, with the seed noise of more seeds. The
    calibrated point runs on them too: the calibration chose it on the seeds its chi2 was measured on, so
    that chi2 carries their luck as a refit's best does, and the baseline is judged by confirmations only."""
    base = hypotheses[0]
    if base.best is None:
        return
    contenders = sorted((h for h in hypotheses[1:] if h.best is not None and h.best.chi2 < base.best.chi2),
                        key=lambda h: h.best.chi2)[:MAX_CONFIRMED]
    n = len(items)
    pairs = [(base, _at_calibrated(calibrated, len(seeds), n))]
    pairs += [(h, _again(h.best, len(seeds), n)) for h in [base] + contenders]
    _run_again(evaluator, study, point, calibrated, sens, pairs, seeds, items,
               "diagnose: the best points on seeds of their own")


def confirm_rest(evaluator: Evaluator, study: Study, point: dict[str, float], calibrated, sens, hypotheses, seeds,
                 items) -> list[str]:
    """Candidates not confirmed (their refit did not beat the baseline's) whose refit chi2 now lies below the
    baseline's confirmed one (that came out worse than its refit): their best points on the confirmation's
    `seeds` too, in one batch, so that no chi2 from a refit's few seeds is judged against a confirmed one.
    Returns the candidates run."""
    base = hypotheses[0]
    if base.best is None or not base.best.confirmed:
        return []
    rest = [h for h in hypotheses[1:] if h.best is not None and not h.best.confirmed and h.best.chi2 < base.best.chi2]
    if rest:
        pairs = [(h, _again(h.best, len(seeds), len(items))) for h in rest]
        _run_again(evaluator, study, point, calibrated, sens, pairs, seeds, items,
                   "diagnose: refits below the baseline's confirmation, on seeds of their own")
    return [h.name for h in rest]


def _on_seeds(h: Hypothesis, seeds: int) -> list[Evaluation]:
    """h's measured points on `seeds` seeds of their own: its confirmation and its continued rounds."""
    return [e for e in h.evaluations if e.z.size and e.seeds == seeds and (e.confirmed or e.continued)]


def _refit_measurement(h: Hypothesis, again: Evaluation) -> Evaluation | None:
    """The refit's own measurement of the point that `again` confirmed."""
    same = [e for e in h.evaluations if e.z.size and not e.confirmed and not e.continued
            and np.allclose(e.coded, again.coded) and np.allclose(e.magnitude, again.magnitude)]
    return min(same, key=lambda e: e.chi2) if same else None


def continue_unheld(evaluator: Evaluator, study: Study, point: dict[str, float], calibrated, sens, hypotheses,
                    seeds, fresh, items) -> list[str]:
    """Refits whose confirmed best point did not hold (`held`: worse on its own seeds than in the refit by more
    than noise) continue on the confirmation's `seeds` from the confirmed point, for up to HOLD_ROUNDS rounds
    (after the first, only while `unfinished`), and the baseline with them (the same budget, so a candidate
    is not judged against a reference that was not refitted as hard). Each proposal comes from the surrogate
    with the sensitivities measured at the confirmed point (`_relinearised`), corrected at the points
    measured on those seeds alone (the refit's few seeds misled it). A continued
    refit's new best point is run again on `fresh` seeds; the verdict judges the confirmations. Returns the
    hypotheses continued."""
    n = len(seeds)
    tau_refit, tau_again = seed_noise(sens), seed_noise(sens, n)
    unheld = []
    for h in hypotheses:
        again = h.best if any(e.confirmed for e in h.evaluations) else None
        refit = _refit_measurement(h, again) if again is not None else None
        if refit is not None and not held(refit, again, tau_refit, tau_again):
            unheld.append(h)
    if not unheld:
        return []
    going = [hypotheses[0]] + [h for h in unheld if h is not hypotheses[0]]  # _confirm ran the baseline
    r, _, sigma, x0, lower, upper = _surrogate(sens, calibrated)
    measured, required = np.array([e.measured for e in items]), np.isfinite(r)
    local = _relinearised(evaluator, study, point, calibrated, sens, going, seeds, items)
    for h in going:
        h.trust = TRUST_START  # a new local search: the refit's region had shrunk on noise
    for k in range(HOLD_ROUNDS):
        active = []
        for h in going:
            mine = _on_seeds(h, n)
            best = min(mine, key=lambda e: e.chi2)
            jw = local[h.name]
            ev = propose(r, jw, sigma, x0, lower, upper, h.probe, correction(Hypothesis(h.name, h.probe, mine), r, jw,
                                                                             sigma, x0), best.coded, h.trust)
            if (k and not unfinished(best, ev, tau_again)) or any(
                    np.allclose(ev.coded, e.coded) and np.allclose(ev.magnitude, e.magnitude) for e in mine):
                continue
            ev.seeds, ev.continued = n, True
            active.append((h, ev, best))
        if not active:
            break
        results = evaluator.run([_point_of(study, point, calibrated, h, ev) for h, ev, _ in active], seeds,
                                label=f"diagnose: round {k + 1} on the confirmation's seeds "
                                      f"({', '.join(h.name for h, _, _ in active)}: best points that did not hold)")
        for (h, ev, best), runs in zip(active, results):
            _record(h, ev, runs, items, measured, sigma, required)
            adapt_trust(h, ev, best.chi2, best.coded)
    pairs = []
    for h in going:
        best = min(_on_seeds(h, n), key=lambda e: e.chi2)
        if best.continued:
            pairs.append((h, _again(best, len(fresh), len(items))))
    if pairs:
        _run_again(evaluator, study, point, calibrated, sens, pairs, fresh, items,
                   "diagnose: the continued refits' best points on seeds of their own")
    return [h.name for h in going]


def _relinearised(evaluator: Evaluator, study: Study, point: dict[str, float], calibrated, sens, hypotheses, seeds,
                  items) -> dict[str, np.ndarray]:
    """Per hypothesis, the sensitivities its continued refit's surrogate uses (jw, as `_surrogate`'s),
    measured at its confirmed point, with the effect on at the confirmed magnitude, on `seeds` (the
    confirmation's: common random numbers with it, and its runs are the base point's). The calibrated
    point's, measured without the effect, misjudge a calibrated parameter whose part the effect changes
    (bond moments carry load the bonds' shear stiffness carried alone), and a refit led by them stalls
    short of the fit; every continued hypothesis, the baseline too, gets its own: the same budget. Their
    runs count in each refit's runs. The correction at the measured points (`correction`) keeps the
    surrogate exact at the confirmed point, so near it the surrogate is the tangent measured there."""
    units = {u.name: u for u in sens.unknowns}
    plan = []
    for h in hypotheses:
        best = min(_on_seeds(h, len(seeds)), key=lambda e: e.chi2)
        here = [units[u.name].at(float(c)) for u, c in zip(calibrated, best.coded)]
        base = _point_of(study, point, calibrated, h, best)
        moved = [(base[0], {**base[1], v.name: v.actual(v.x0 + v.step)}, base[2]) for v in here]
        plan.append((h, here, [base] + moved))
    results = evaluator.run([p for *_, points in plan for p in points], seeds,
                            label="diagnose: sensitivities at the confirmed points of the refits continued")
    out, at = {}, 0
    for h, here, points in plan:
        got = results[at:at + len(points)]
        at += len(points)
        jac, _ = finite_differences(values_by_element(got[0], items), got[1:], here, items)
        h.runs += distinct_runs(*got[1:])
        out[h.name] = jac / sens.sigma[:, None]
    return out


def to_settle(result: dict) -> list[str]:
    """The undecided candidates (the MAX_CONFIRMED lowest) when no candidate leads: more seeds then decide
    whether anything is missing. With a leader, the ties and their separating tests answer which, as
    they are (more seeds for one of two tied candidates would break a tie by its seeds, not its physics)."""
    if any(leads(c) for c in result["candidates"]):
        return []
    return [c["effect"] for c in result["candidates"] if c["undecided"]][:MAX_CONFIRMED]


def settle(evaluator: Evaluator, study: Study, point: dict[str, float], calibrated, sens, hypotheses,
           undecided: list[str], seeds, items) -> None:
    """Candidates whose gain over the baseline passes every bar of "beyond noise" but the seed noise's
    (`undecided` on their rows): the baseline at the calibrated point and at its best point, and each
    such candidate's best point, run on `seeds` (the confirmation's and more; those already run come from
    the store), all in one batch. The comparison is then decided by means over more seeds, as a
    laboratory tests more specimens when two means lie within their scatter; the calibrated point's own
    measurement on these seeds replaces its comparison's (`analyse`), so the baseline is judged by one
    measurement per point."""
    base = hypotheses[0]
    if base.best is None:
        return
    n = len(items)
    pairs = [(base, _at_calibrated(calibrated, len(seeds), n)), (base, _again(base.best, len(seeds), n))]
    pairs += [(h, _again(h.best, len(seeds), n)) for h in hypotheses[1:] if h.name in undecided and h.best is not None]
    _run_again(evaluator, study, point, calibrated, sens, pairs, seeds, items,
               f"diagnose: {', '.join(undecided)} undecided by the seed noise: more seeds")


def _at_calibrated(calibrated, seeds: int, n: int) -> Evaluation:
    """A new measurement of the calibrated point itself, the baseline's, on `seeds` seeds of their own."""
    return Evaluation(np.array([u.x0 for u in calibrated]), np.zeros(0), np.full(n, math.nan), confirmed=True,
                      seeds=seeds, at_calibrated=True)


def _again(best: Evaluation, seeds: int, n: int) -> Evaluation:
    """A new measurement of a hypothesis's best point on `seeds` seeds of their own."""
    return Evaluation(best.coded.copy(), best.magnitude.copy(), np.full(n, math.nan), origin=best.origin,
                      confirmed=True, seeds=seeds, at_calibrated=best.at_calibrated)


def _run_again(evaluator: Evaluator, study: Study, point: dict[str, float], calibrated, sens, pairs, seeds, items,
               label: str) -> None:
    """Run each (hypothesis, evaluation) pair's point on `seeds` in one batch and record it."""
    points = [_point_of(study, point, calibrated, h, ev) for h, ev in pairs]
    results = evaluator.run(points, seeds, label=label)
    measured = np.array([e.measured for e in items])
    required = np.isfinite(sens.residual)
    for (h, ev), runs in zip(pairs, results):
        _record(h, ev, runs, items, measured, sens.sigma, required)
