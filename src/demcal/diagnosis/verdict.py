"""The diagnosis's judgement: from the refits' measured chi2 values, the candidates' rows (AIC, beyond
noise, plausible, trends across conditions), their ranking, the ties and the verdict (diagnose.py's
module text says what each verdict means)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2 as chi2_dist

from ..evaluation.scatter import chi2_noise_sd, seed_noise
from ..geometries import GEOMETRIES
from ..model import EFFECTS
from ..solvers import solvers_running
from ..study import Study
from .compare import TREND_Z, mean_se, trend_groups
from .probes import moot_tests, setting
from .refit import REFIT_RESOLUTION, Hypothesis

WITHIN_NOISE_Z = 3.0
# the misfit is beyond noise when chi2 exceeds this quantile of chi-square (dof = elements - parameters): a
# 95 % point alone calls one correct model in twenty incomplete, before the laboratory's model-form
# differences (its tools, its packing, its post-processing) add their share
WITHIN_NOISE_QUANTILE = 0.99
# two candidates tie when their AIC differ by less than this many sd of their two refit chi2 values' seed
# noise, or less than the refits resolve (refit.REFIT_RESOLUTION: a refit stops once the further gain it
# predicts is below it, so a smaller gap between two refits may be only where each stopped)
TIE_Z = 3.0
# a refit reproduces the trends when the sum of its left trends' squared z is within this quantile of
# chi-square (one degree of freedom per trend): several trends are judged together, not each at 2 sd
TREND_QUANTILE = 0.95
# coded units (1 % of a calibration range): a calibrated parameter closer to a bound of its range than this is
# held there by the range, and may stand in for physics the model lacks
BOUND_MARGIN = 0.02
# the direction of a candidate's signature: the trend its probes produce, per unit of magnitude (a slope
# through the off point over every probed magnitude, one parameter at a time), in sd of that slope;
# beyond SIGNATURE_Z it moves the trends the way the measurements go
SIGNATURE_Z = 2.0
# a numerical resolution for a probe's trend, as a fraction of the measurement's std: a deterministic test's
# seeds agree, and a zero seed scatter must not make every slope infinitely significant
SIGNATURE_RESOLUTION = 0.1


def leads(candidate: dict) -> bool:
    """Can this candidate be the answer: beyond noise, and matching the trends across conditions."""
    return bool(candidate["beyond_noise"] and candidate["matches_trends"])


def held_at_bounds(calibrated, coded) -> dict[str, str]:
    """The calibrated parameters that coded point `coded` holds at a bound of their range: name -> low|high."""
    out = {}
    for u, x in zip(calibrated, coded):
        if x >= u.upper - BOUND_MARGIN:
            out[u.name] = "high"
        elif x <= u.lower + BOUND_MARGIN:
            out[u.name] = "low"
    return out


def separating_geometries(study: Study, a: str, b: str) -> list[tuple[str, str]]:
    """Geometries on the study's solvers whose declared responses differ between effects a and b, as
    (geometry, why); those the study does not use yet first."""
    solvers = {t.solver for t in study.tests.values()}
    used = {t.geometry for t in study.tests.values()}
    out = []
    for name, g in GEOMETRIES.items():
        if (not solvers & set(solvers_running("geometries", name)) or a in g.unsupported_effects
                or b in g.unsupported_effects):
            continue
        ra, rb = set(g.reveals.get(a, ())), set(g.reveals.get(b, ()))
        if (ra or rb) and ra != rb:
            only = sorted(ra - rb) or sorted(rb - ra)
            who = a if ra - rb else b
            out.append((name in used, name, f"{name} ({', '.join(only)} respond to {who} only; declared)"))
    return [(name, text) for _, name, text in sorted(out)]


def _trend_signatures(groups: list[dict], items, sens, probe, magnitude: np.ndarray, best) -> list[dict]:
    """Per trend group: the residual trend seen at the calibrated point (unit, standard error of the
    means), the one the candidate produces in its probes at `magnitude`, and the one left after its refit
    (real runs on fresh seeds). It fails to match when its probes push the seen trend further the wrong
    way (beyond 2 sd of both); after its refit, a trend is left when the residual still changes by more
    than TREND_Z of its standard error (shown; `_reproduces` judges the trends together)."""
    out = []
    measured = np.array([e.measured for e in items])
    resid = sens.mean - measured
    now = sens.replicates

    def se(i: int, seeds: int) -> float:
        return mean_se(items[i].measured_std, items[i].replicates, float(sens.sim_std[i]), seeds)

    for g in groups:
        a, b = g["order"][0], g["order"][-1]
        seen = float(resid[b] - resid[a])
        sd = math.hypot(se(a, now), se(b, now))
        shift = probe.at(magnitude) if probe is not None else np.zeros(len(items))
        produced = float(shift[b] - shift[a])
        probe_se = probe.se_at(magnitude) if probe is not None else np.zeros(len(items))
        produced_sd = float(math.hypot(probe_se[a], probe_se[b]))
        significant = abs(seen) > TREND_Z * sd
        wrong_way = significant and produced * seen > 0 and abs(produced) > 2.0 * produced_sd
        row = {"condition": g["condition"], "observable": g["observable"], "unit": items[a].unit,
               "from": g["values"][0], "to": g["values"][-1], "seen": seen, "seen_sd": sd,
               "significant": bool(significant), "produced": produced, "produced_sd": produced_sd,
               "matches": not wrong_way}
        if probe is not None and significant:
            row["toward_z"] = _toward(probe, a, b, seen, items, sens, now)
        if best is not None and np.isfinite(best.z[[a, b]]).all():
            left = best.z * sens.sigma  # the residual in the unit at the refitted point (z = residual / sigma)
            seeds = best.seeds or now
            after, after_sd = float(left[b] - left[a]), math.hypot(se(a, seeds), se(b, seeds))
            # the model's part alone: two refits' trends differ by their seeds' scatter, not the laboratory's
            seed_sd = _trend_seed_sd(sens, a, b, seeds)
            row.update({"after_refit": after, "after_refit_sd": after_sd, "after_refit_seed_sd": seed_sd,
                        "left_after_refit": bool(abs(after) > TREND_Z * after_sd)})
        out.append(row)
    return out


def _trend_seed_sd(sens, a: int, b: int, seeds: int) -> float:
    """The model's seed scatter of one trend from element a to b, each end a mean of `seeds` seeds."""
    return math.hypot(float(sens.sim_std[a]), float(sens.sim_std[b])) / math.sqrt(max(seeds, 1))


def _toward(probe, a: int, b: int, seen: float, items, sens, seeds: int) -> list[float]:
    """Per parameter of the effect: how far its probes move the residual trend from element a to b towards
    the measured one (against the seen residual trend), in sd. The probed trend at every magnitude, fitted
    by one slope through the off point; its sd from the model's pooled seed scatter (a difference of two
    means of `seeds` seeds each, common random numbers ignored, so conservative) and the numerical
    resolution: a probe's own two-seed se has one degree of freedom and may be near zero by chance."""
    m = probe.magnitudes[1:]
    # a probe's trend is a difference of two points' trends: sqrt(2) times one trend's seed scatter
    scatter = math.sqrt(2.0) * _trend_seed_sd(sens, a, b, seeds)
    sd = math.hypot(scatter, SIGNATURE_RESOLUTION * math.hypot(items[a].measured_std, items[b].measured_std))
    if sd <= 0:
        return [0.0] * probe.shift.shape[0]
    out = []
    for k in range(probe.shift.shape[0]):
        y = probe.shift[k, 1:, b] - probe.shift[k, 1:, a]
        ok = np.isfinite(y)
        if not ok.any():
            out.append(0.0)
            continue
        weight = float(np.sum(m[ok] ** 2))
        slope = float(np.sum(m[ok] * y[ok])) / weight
        out.append(-math.copysign(1.0, seen) * slope * math.sqrt(weight) / sd)
    return out


def signature_z(trends: list[dict]) -> float | None:
    """How far the candidate's probes move the significant trends seen across conditions the way the
    measurements go: per parameter, the trends' `toward_z` combined (their sum over the square root of their
    number), and the best parameter's (None: no trend seen beyond its standard error)."""
    rows = [t["toward_z"] for t in trends if t.get("toward_z") is not None]
    if not rows:
        return None
    return float(max(sum(z[k] for z in rows) / math.sqrt(len(rows)) for k in range(len(rows[0]))))


def _reproduces(trends: list[dict]) -> dict:
    """Does the refit leave the trends across conditions? The sum of their squared z after it against the
    TREND_QUANTILE point of chi-square with one degree of freedom per trend (none measured: it does)."""
    z2 = [(t["after_refit"] / t["after_refit_sd"]) ** 2 for t in trends
          if "after_refit" in t and t["after_refit_sd"] > 0]
    chi2 = float(sum(z2))
    bar = float(chi2_dist.ppf(TREND_QUANTILE, len(z2))) if z2 else math.inf
    return {"trend_chi2_after": chi2, "trend_bar": bar if z2 else None, "reproduces_trends": bool(chi2 <= bar)}


def _hypothesis_row(h: Hypothesis, items, calibrated, n: int, p: int) -> dict:
    best = h.best
    k = len(EFFECTS[h.name].off_values) if h.probe is not None else 0
    chi2 = best.chi2 if best is not None else math.inf
    return {"chi2_after": chi2, "error_after": math.sqrt(chi2 / n) if n and math.isfinite(chi2) else math.nan,
            "max_abs_z_after": float(np.nanmax(np.abs(best.z))) if best is not None else math.nan,
            "z_after": {e.name: float(z) for e, z in zip(items, best.z)} if best is not None else {},
            "recalibrated": {u.name: u.actual(x) for u, x in zip(calibrated, best.coded)} if best is not None else {},
            "rounds": [{"magnitude": ev.magnitude.tolist(),
                        "predicted_chi2": None if ev.origin or ev.confirmed else ev.predicted_chi2, "chi2": ev.chi2,
                        "failures": ev.failures, **({"at_refit_of": ev.origin} if ev.origin else {}),
                        **({"confirmation": True, "seeds": ev.seeds} if ev.confirmed else {}),
                        **({"continued": True, "seeds": ev.seeds} if ev.continued else {}),
                        **({"at_calibrated_point": True} if ev.at_calibrated else {})}
                       for ev in h.evaluations],
            "parameters_added": k, "aic": chi2 + 2 * (p + k), "bic": chi2 + (p + k) * math.log(max(n, 1))}


@dataclass(frozen=True)
class _Reference:
    """What every candidate is judged against: the baseline's best refit and the study's elements."""
    names: list[str]
    n: int  # finite elements
    p: int  # calibrated parameters
    tau: np.ndarray  # seed noise per element
    chi2_0: float  # the baseline's best chi2 (refit or as calibrated)
    sd_0: float  # its seed-noise sd
    failing: list[str]  # elements beyond 2 sd now
    groups: list  # trend groups across conditions
    held: dict  # calibrated parameters the baseline holds at a bound of their range (`held_at_bounds`)


def _candidate_row(study: Study, h: Hypothesis, items, calibrated, sens, ref: _Reference) -> dict:
    names = ref.names
    row = _hypothesis_row(h, items, calibrated, ref.n, ref.p)
    best = h.best
    found = best.magnitude if best is not None else np.zeros(len(h.probe.parameters))
    # the trend the effect produces: where the refit put it, or at full magnitude when the refit left it off
    magnitude = found if np.any(found > 0) else np.full(len(found), float(h.probe.magnitudes[-1]))
    zc = best.z if best is not None else np.full(len(names), math.nan)
    k = row["parameters_added"]
    reduction = ref.chi2_0 - row["chi2_after"]
    own_sd = chi2_noise_sd(zc, seed_noise(sens, best.seeds) if best is not None else ref.tau)
    noise_sd = math.hypot(ref.sd_0, own_sd)
    floor = max(float(chi2_dist.ppf(0.99, k)), 2.0 * k)
    threshold = max(floor, 3.0 * noise_sd)
    seen = h.probe.seen(items)
    trends = _trend_signatures(ref.groups, items, sens, h.probe, magnitude, best)
    beyond = bool(reduction > threshold and seen.any())
    matches = all(t["matches"] for t in trends)
    # an alternative to a candidate beyond noise: it must improve the fit by the information criteria
    # alone (the seed-noise bar asks whether anything is missing, not which)
    plausible = bool(reduction > _bar_95(k) and seen.any())
    left = zc[np.isfinite(zc)]
    within_after = bool(row["chi2_after"] <= chi2_dist.ppf(WITHIN_NOISE_QUANTILE, max(1, ref.n - ref.p - k))
                        and np.all(np.abs(left) <= WITHIN_NOISE_Z))
    per_element = lambda a, j: {names[i]: a[j, :, i].tolist() for i in range(len(names))}  # noqa: E731
    row.update({
        "effect": h.name, "physics": EFFECTS[h.name].physics,
        "magnitude": {n: float(a) for n, a in zip(h.probe.parameters, found)},
        "parameters": setting(h.name, found),
        "fraction_explained": max(0.0, reduction) / ref.chi2_0 if ref.chi2_0 > 0 else 0.0,
        "chi2_reduction": reduction, "noise_threshold": threshold, "chi2_noise_sd": noise_sd,
        "chi2_own_noise_sd": own_sd,
        "beyond_noise": beyond, "plausible": plausible, "within_noise_after": within_after,
        # past every bar of "beyond noise" but the seed noise's: more seeds decide it (diagnose.py's settle)
        "undecided": bool(not beyond and reduction > floor and seen.any() and matches),
        "matches_trends": matches, "trends": trends, "signature_z": signature_z(trends),
        **_reproduces(trends),
        "reveals_measured": [names[i] for i in range(len(names)) if seen[i]],
        "not_run_on": sorted(moot_tests(study, h.name)),
        "probe": {"magnitudes": h.probe.magnitudes.tolist(),
                  "shift": {par: per_element(h.probe.shift, j) for j, par in enumerate(h.probe.parameters)},
                  "se": {par: per_element(h.probe.se, j) for j, par in enumerate(h.probe.parameters)},
                  "failures": h.probe.failures},
        "fixes": [names[i] for i in range(len(names)) if names[i] in ref.failing and np.isfinite(zc[i])
                  and abs(zc[i]) <= 2.0],
        # the parameters the baseline holds at a bound that this refit leaves inside their range
        "frees": [] if best is None else sorted(set(ref.held) - set(held_at_bounds(calibrated, best.coded)))})
    return row


def analyse(study: Study, sens, calibrated, hypotheses: list[Hypothesis], items, scatter: dict | None = None) -> dict:
    r = sens.residual
    finite = np.isfinite(r)
    names = [e.name for e in items]
    n, p = int(finite.sum()), len(calibrated)
    tau = seed_noise(sens)
    chi2_now = float(np.sum(r[finite] ** 2))
    base = hypotheses[0]
    base_row = _hypothesis_row(base, items, calibrated, n, p)
    # the baseline's chi2: its best refit point's when lower than the calibrated point's, or whenever the
    # calibrated point was run again on seeds of its own (the confirmation, settle): one measurement per point,
    # the best measured
    refit = base.best is not None and (base_row["chi2_after"] < chi2_now
                                       or any(e.at_calibrated for e in base.evaluations))
    z0, chi2_0 = (base.best.z, base.best.chi2) if refit else (r, chi2_now)
    tau_0 = seed_noise(sens, base.best.seeds) if refit else tau
    sd_now, sd_0 = chi2_noise_sd(r, tau), chi2_noise_sd(z0, tau_0)
    converge_threshold = max(float(chi2_dist.ppf(0.99, max(p, 1))), 3.0 * math.hypot(sd_now, sd_0))
    base_row.update({"chi2_now": chi2_now, "chi2_best": chi2_0, "improvement": chi2_now - chi2_0,
                     "noise_threshold": converge_threshold,
                     "converged": bool(chi2_now - chi2_0 <= converge_threshold)})
    dof = max(1, n - p)
    # every element within 3 sd: the tolerance of "nothing"; the chi-square bar on top: "within noise"
    within_tolerance = bool(np.all(np.abs(z0[np.isfinite(z0)]) <= WITHIN_NOISE_Z))
    bar = float(chi2_dist.ppf(WITHIN_NOISE_QUANTILE, dof))
    within_noise = bool(within_tolerance and chi2_0 <= bar)
    failing = [names[i] for i in range(len(names)) if finite[i] and abs(r[i]) > 2.0]
    # held at a bound where the calibration ended or where the baseline's refit went
    held = {**held_at_bounds(calibrated, [u.x0 for u in calibrated]),
            **(held_at_bounds(calibrated, base.best.coded) if refit else {})}
    ref = _Reference(names, n, p, tau, chi2_0, sd_0, failing, trend_groups(study, items), held)
    ranked = [_candidate_row(study, h, items, calibrated, sens, ref) for h in hypotheses[1:]]
    # by AIC: a candidate with more parameters must lower chi2 by 2 per parameter to rank above another
    ranked.sort(key=lambda c: (not leads(c), c["aic"], c["chi2_after"]))
    best, tied, set_apart = _leader(ranked)
    if best is not None:
        ranked.remove(best)
        ranked.insert(0, best)
    ties = _ties(study, best, tied, items) if best is not None else []
    base_row.update({"within_tolerance": within_tolerance, "chi2_bar": bar})
    kind, verdict = _verdict(within_noise, ranked, best, ties, set_apart, failing, base_row)
    if held:
        verdict += _bounds_note(held, ranked, base_row, calibrated)
    if scatter and scatter["excess"]:
        verdict += _scatter_note(scatter)
    out = {"study": study.name, "effects": list(study.model.effects), "elements": names,
           "z_now": {names[i]: float(r[i]) for i in range(len(names)) if finite[i]},
           "simulation_std": {names[i]: float(sens.sim_std[i]) for i in range(len(names))},
           "sigma": {names[i]: float(sens.sigma[i]) for i in range(len(names))},
           "chi2_now": chi2_now, "chi2_recalibrated": chi2_0, "weighted_error_now": math.sqrt(chi2_now / n),
           "dof": dof, "within_noise": within_noise, "failing": failing, "baseline": base_row,
           "candidates": ranked, "indistinguishable": ties, "set_apart_by_trend": [c["effect"] for c in set_apart],
           "verdict_template": verdict, "verdict_kind": kind, "held_at_bounds": held,
           **({"scatter": scatter} if scatter is not None else {}),
           "calibrated_sensitivity_t": {u.name: {names[i]: float(sens.t_values()[i, j]) for i in range(len(names))}
                                        for j, u in enumerate(calibrated)}}
    out["verdict"] = tie_text(out)
    return out


def _close(best: dict, other: dict) -> bool:
    """Within noise of each other: the AIC gap (chi2 and 2 per parameter) against the seed noise of the two
    refit chi2 values alone (the baseline's noise enters each candidate's bar of "beyond noise", not their
    difference), or below what the refits resolve."""
    gap = other["aic"] - best["aic"]
    return gap < max(REFIT_RESOLUTION, TIE_Z * math.hypot(best["chi2_own_noise_sd"], other["chi2_own_noise_sd"]))


def trends_differ(a: dict, b: dict) -> dict:
    """Do two refits leave different trends? Both are measured against the same laboratory means, so their
    difference is the difference of the two simulated trends, uncertain by the seeds' scatter alone: the
    sum of the squared differences over that against the TREND_QUANTILE point of chi-square (one degree
    of freedom per trend). One refit leaving a trend and another not is no evidence by itself when their
    trends are the same within that noise (the one is just past the bar, the other just short of it)."""
    other = {(t["condition"], t["observable"]): t for t in b["trends"] if "after_refit_seed_sd" in t}
    z2 = []
    for t in a["trends"]:
        u = other.get((t["condition"], t["observable"]))
        if u is None or "after_refit_seed_sd" not in t:
            continue
        diff, sd = t["after_refit"] - u["after_refit"], math.hypot(t["after_refit_seed_sd"], u["after_refit_seed_sd"])
        z2.append((diff / sd) ** 2 if sd > 0 else (0.0 if diff == 0 else math.inf))
    chi2 = float(sum(z2))
    bar = float(chi2_dist.ppf(TREND_QUANTILE, len(z2))) if z2 else math.inf
    return {"chi2": chi2, "bar": bar if z2 else None, "differ": bool(chi2 > bar), "against": b["effect"]}


def _leader(ranked: list[dict]) -> tuple[dict | None, list[dict], list[dict]]:
    """The answer, the candidates tied with it, and those the trends set apart. The first candidate beyond
    noise that matches the trends leads; every other that matches them, improves the fit plausibly (AIC and
    chi2_95 of its parameters: `plausible`) and lies within noise of it is tied, whether or not it clears
    the bar of "something is missing" by itself. Among the tied, a candidate whose refit leaves a trend
    across conditions that the first refit reproducing them does not, by more than the seeds' scatter
    (`trends_differ`, recorded on its row as trend_difference), is set apart: the chi2 of the specimens'
    scatter cannot tell them apart, the trend of the means can (a cohesive powder steepens its small heap
    more, rolling resistance its large one). Only in favour of a refit that can be the answer itself
    (`leads`): one that reproduces the trends without lowering chi2 beyond noise would otherwise be named
    missing on a gain that is noise, and a trend left by the only gain beyond noise stays a tie."""
    leaders = [c for c in ranked if leads(c)]
    if not leaders:
        return None, [], []
    best = leaders[0]
    group = [best] + [o for o in ranked if o is not best and o["matches_trends"] and o["plausible"] and _close(best, o)]
    keep = [c for c in group if c["reproduces_trends"] and leads(c)]
    apart = []
    if keep and len(keep) < len(group):
        for c in group:
            if not c["reproduces_trends"]:
                c["trend_difference"] = trends_differ(c, keep[0])
                if c["trend_difference"]["differ"]:
                    apart.append(c)
    rest = [c for c in group if c not in apart]
    best = rest[0]
    rest = [best] + [o for o in rest[1:] if _close(best, o)]
    if len(rest) > 1:
        best, rest, by_signature = _by_signature(rest)
        apart += by_signature
    return best, rest[1:], apart


def _by_signature(group: list[dict]) -> tuple[dict, list[dict], list[dict]]:
    """Refits still tied after their trends were compared: the fit cannot tell them apart, the direction
    of each effect's signature can. The candidate whose probes move the seen trends the way the
    measurements go (signature_z beyond SIGNATURE_Z) leads when it can be the answer (`leads`); a tied one
    whose refit leaves the trends, whose probes do not move them (below SIGNATURE_Z) and fall short of the
    leader's by more than 2 sd of the difference of two such z (2 sqrt 2), is set apart: it reproduces the
    level but not the trend (its row records signature_difference). A refit that reproduces the trends
    is not set apart by its probes' direction: the two kinds of evidence would disagree."""
    known = [c for c in group if c.get("signature_z") is not None]
    if len(known) < 2:
        return group[0], group, []
    top = max(known, key=lambda c: c["signature_z"])
    if top["signature_z"] < SIGNATURE_Z or not leads(top):
        return group[0], group, []
    apart = []
    for c in known:
        gap = top["signature_z"] - c["signature_z"]
        if (c is not top and not c["reproduces_trends"] and c["signature_z"] < SIGNATURE_Z
                and gap > 2.0 * math.sqrt(2.0)):
            c["signature_difference"] = {"signature_z": c["signature_z"], "against": top["effect"],
                                         "against_signature_z": top["signature_z"], "bar": SIGNATURE_Z}
            apart.append(c)
    if not apart:
        return group[0], group, []
    rest = [top] + [c for c in group if c is not top and c not in apart]
    return top, rest, apart


def _ties(study: Study, best: dict, tied: list[dict], items) -> list[dict]:
    """Each tied candidate against the answer, with the tests that would separate them."""
    out = []
    used = {test.geometry for test in study.tests.values()}
    for other in tied:
        za, zb = best["z_after"], other["z_after"]
        diff = {e.name: (za[e.name] - zb[e.name]) for e in items if e.name in za and e.name in zb}
        measured = sorted(set(best["reveals_measured"]) ^ set(other["reveals_measured"]))
        out.append({"effects": [best["effect"], other["effect"]], "aic_gap": other["aic"] - best["aic"],
                    "chi2_gap": other["chi2_after"] - best["chi2_after"],
                    "largest_z_difference": max(diff.items(), key=lambda kv: abs(kv[1]), default=(None, 0.0)),
                    "moved_by_one_only": measured,
                    "separating": separating_geometries(study, best["effect"], other["effect"])})
        out[-1]["separating_tests"] = [text for _, text in out[-1]["separating"]]
        out[-1]["separating_used"] = [name in used for name, _ in out[-1]["separating"]]
    return out


def _trends_after(c: dict) -> str:
    return ("; ".join(f"{t['observable']} residual changes {t['after_refit']:+.3g} ± {t['after_refit_sd']:.2g} "
                      f"{t['unit']} as {t['condition']} goes {t['from']:g} -> {t['to']:g}"
                      for t in c["trends"] if "after_refit" in t)
            + f"; chi2 of the trends {c['trend_chi2_after']:.3g}, {TREND_QUANTILE:.0%} bar {c['trend_bar']:.3g}")


def _apart_text(c: dict, best: dict) -> str:
    """Why a candidate within noise of the answer by chi2 is not the answer."""
    head = f" {c['effect']} fits within noise of it by chi2 (chi2 {c['chi2_after']:.3g} after its refit) but "
    if "signature_difference" in c:
        d = c["signature_difference"]
        return (head + f"its probes do not move the trend across conditions the way the measurements go "
                f"(signature z {d['signature_z']:+.2g}, where {best['effect']}'s are {d['against_signature_z']:+.2g}, "
                f"bar {d['bar']:g}; real runs over its probed magnitudes): it reproduces the level, not the trend.")
    return (head + f"leaves the trend across conditions: {_trends_after(c)} (real runs, standard errors of the "
            f"means), where {best['effect']} leaves {best['trend_chi2_after']:.3g}; the two refits' trends "
            f"differ beyond their seeds' scatter (chi2 {c['trend_difference']['chi2']:.3g}, bar "
            f"{c['trend_difference']['bar']:.3g}).")


def _verdict(within_noise: bool, ranked: list[dict], best: dict | None, ties: list[dict], set_apart: list[dict],
             failing: list[str], baseline: dict) -> tuple[str, str]:
    note = ""
    if not baseline["converged"]:
        note = (f" The calibration was not at a local optimum: refitting its own parameters lowered chi2 from "
                f"{baseline['chi2_now']:.3g} to {baseline['chi2_best']:.3g} (real runs); the candidates were judged "
                f"against that refit. To go on from that refit, give each calibrated parameter its value as the "
                f"start of its range ({', '.join(f'{k} start = {v:.4g}' for k, v in baseline['recalibrated'].items())}) "
                "and run `demcal calibrate` again (it starts where the ranges say).")
    wrong_trend = [c["effect"] for c in ranked if c["beyond_noise"] and not c["matches_trends"]]
    trend_note = (f" {', '.join(wrong_trend)} would lower the error but pushes the trend across conditions the "
                  "wrong way, so it is not the answer." if wrong_trend else "")
    if best is None:
        note = _hint_note(ranked, baseline) + note
        if within_noise:
            return "nothing", ("The misfit is within noise: nothing is missing (no candidate reduces the error "
                               "beyond noise)." + trend_note + note)
        if baseline["within_tolerance"]:
            return "nothing", (f"Nothing in the registry is missing: no candidate reduces the error beyond noise, "
                               f"and every element is within {WITHIN_NOISE_Z:g} sd after the baseline's refit. Its "
                               f"chi2 {baseline['chi2_best']:.3g} exceeds the 99 % bar {baseline['chi2_bar']:.3g} "
                               "of a model that reproduces the tests as run, spread over the elements: look at how "
                               "the tests were run (tools, packing, post-processing) before adding physics."
                               + trend_note + note)
        return "outside", ("No candidate reduces the error beyond noise, although the misfit exceeds it"
                           + (f" ({', '.join(failing)})" if failing else "") + ": check the measurements and the "
                           "tests' conditions, or the misfit needs an effect outside the registry."
                           + _unconfirmed_note(ranked, baseline) + trend_note + note)
    text = (f"Most likely missing: {best['effect']} (explains {best['fraction_explained']:.0%} of the misfit; "
            f"weighted error after a real refit {best['error_after']:.2f}, chi2 {best['chi2_after']:.3g} against "
            f"{baseline['chi2_best']:.3g} without it)")
    apart = "".join(_apart_text(c, best) for c in set_apart)
    if ties:
        other = [e for t in ties for e in t["effects"] if e != best["effect"]]
        text = (f"Cannot be told apart with these tests: {best['effect']} (first) and {', '.join(other)} (refit "
                f"chi2 within noise of each other)")
        return "indistinguishable", text + "{separating}." + apart + trend_note + note
    if not best["within_noise_after"]:
        text += ("; it explains only part of the misfit: after it, "
                 + ", ".join(f"{k} (z {v:+.1f})" for k, v in best["z_after"].items() if abs(v) > 2.0)
                 + " still exceed noise, so more is missing or the tests' conditions differ")
    if not best["reproduces_trends"]:
        text += (f"; after its refit the residual still changes across conditions ({_trends_after(best)}), so "
                 "more is missing or the tests' conditions differ")
    return "missing", text + "." + apart + trend_note + note


def _bar_95(k: int) -> float:
    """The gain in chi2 a candidate of k added parameters must pass to improve the fit at all: the 95 % test,
    and at least AIC's 2 per parameter."""
    return max(float(chi2_dist.ppf(0.95, max(k, 1))), 2.0 * k)


def _hint_note(ranked: list[dict], baseline: dict) -> str:
    """The candidate nearest to the bar when none passes it: one that lowers chi2 past the 95 % test of its
    added parameters and keeps the trends, short of the bar that says something is missing. A hint for the
    next tests, not a finding (with several candidates, one passes the 95 % test now and then by chance)."""
    near = next((c for c in ranked if c["plausible"] and c["matches_trends"] and not c["beyond_noise"]), None)
    if near is None:
        return ""
    k = near["parameters_added"]
    bar_95 = _bar_95(k)
    return (f" Nearest to the bar: {near['effect']}, whose refit lowers chi2 from {baseline['chi2_best']:.3g} to "
            f"{near['chi2_after']:.3g} (by {near['chi2_reduction']:.3g}: past the 95 % test {bar_95:.3g} of "
            f"{k} added parameter{'s' if k != 1 else ''}, short of the bar {near['noise_threshold']:.3g} that says "
            f"it is missing); a hint, not a finding: tests that {near['effect']} moves more would settle it.")


def _unconfirmed_note(ranked: list[dict], baseline: dict) -> str:
    """Candidates whose refit fitted beyond noise on the refit's own seeds, where its point run again on
    fresh seeds did not: the diagnosis's short refit could not settle them (a response that scatters
    between seeds, a region its linear model did not reach), and a calibration with the effect on can."""
    effects, parts = [], []
    for c in ranked:
        on_refit_seeds = [r["chi2"] for r in c["rounds"]
                          if not (r.get("confirmation") or r.get("continued") or r.get("at_refit_of"))]
        again = [r["chi2"] for r in c["rounds"] if r.get("confirmation")]
        if not on_refit_seeds or not again or c["beyond_noise"]:
            continue
        lowest = min(on_refit_seeds)
        if baseline["chi2_best"] - lowest > c["noise_threshold"]:
            effects.append(c["effect"])
            parts.append(f"{c['effect']} (chi2 {lowest:.3g} on its refit's seeds, {again[0]:.3g} on fresh seeds"
                         + (f", {again[-1]:.3g} after continuing" if len(again) > 1 else "") + ")")
    if not parts:
        return ""
    it = "it" if len(parts) == 1 else "them"
    return (f" Fitted only on the refit's own seeds: {'; '.join(parts)}, against {baseline['chi2_best']:.3g} "
            f"without: the short refit could not settle {it}. To test {it}, `demcal add-effect STUDY {effects[0]}` "
            "and `demcal calibrate STUDY` (a full calibration with the effect on).")


def tie_text(d: dict) -> str:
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
        # a test the study has already did not separate them on these measurements: say so, not "add"
        already = t.get("separating_used", [False])[0]
        parts.append(f"{'the study already has ' if already else 'add '}{t['separating_tests'][0]}{shown}"
                     + ("; no other test in the library is declared to separate them" if already else ""))
    return template.replace("{separating}", "; " + "; ".join(parts))


def _bounds_note(held: dict, ranked: list[dict], baseline: dict, calibrated) -> str:
    """What the verdict adds when the baseline needs a calibrated parameter at a bound of its range: which
    candidates' refits leave it inside, at what chi2 (shown, not judged: a range is the user's prior, and
    a parameter pressed against it may stand in for missing physics, or the range may be too narrow)."""
    # a dimensionless parameter ("1") is shown as a bare number
    units = {u.name: (u.factor.unit if u.factor is not None and u.factor.unit != "1" else "") for u in calibrated}
    shown = ", ".join(f"{name} at the {side} end" for name, side in held.items())
    freeing = [c for c in ranked if c["frees"]]
    text = (f" The model without any candidate holds {shown} of its calibration range: a parameter pressed "
            "against its range may stand in for physics the model lacks (or the range is too narrow).")
    if not freeing:
        return text + " No candidate's refit moves it inside."
    parts = [f"{c['effect']} (chi2 {c['chi2_after']:.3g} against {baseline['chi2_best']:.3g}; "
             + ", ".join(f"{n} {c['recalibrated'][n]:.3g} {units[n]}".rstrip() for n in c["frees"]) + ")"
             for c in freeing]
    return text + f" The refits that leave it inside: {'; '.join(parts)}."


def _scatter_note(scatter: dict) -> str:
    """What the verdict adds when the laboratory's replicates scatter beyond the model's seeds (spread.py)."""
    worst = sorted(scatter["z"].items(), key=lambda kv: -kv[1])[:3]
    shown = ", ".join(f"{name} {scatter['ratio'][name]:.2g}x" for name, z in worst if z > 0)
    return (f" The laboratory's replicates scatter more than the model's seeds ({shown}; excess chi2 "
            f"{scatter['chi2']:.3g} on {scatter['elements']} elements against the 99 % bar {scatter['bar']:.3g}): "
            "the diagnosis judges the means, not the scatter; a strength scatter or a size spread would show "
            "there, and so would specimens prepared less alike than the model's.")
