"""The diagnosis's arithmetic and the version bookkeeping, without solver runs: curve regions, z-scores,
the bounded linearised fit, the ranking / noise / indistinguishability rules on hand-made
sensitivities, add-effect's edits and refusals."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import REPO, demcal, write_study

from demcal.diagnosis.compare import _trends, comparison_scatter, element_row, weighted_error
from demcal.diagnosis.diagnose import candidate_effects
from demcal.diagnosis.verdict import analyse, separating_geometries
from demcal.diagnosis.probes import MAGNITUDES, Probe
from demcal.diagnosis.refit import Evaluation, Hypothesis, correction, propose, unfinished, usable_magnitudes
from demcal.evaluation.elements import Element, elements
from demcal.evaluation.factors import Factor
from demcal.evaluation.sensitivity import Sensitivity, Unknown, linear_fit
from demcal.responses.curves import regions
from demcal.results import EffectChange
from demcal.study import load
from demcal.versions import add_effect, archived

DEMO = (REPO / "studies" / "diagnosis-demo" / "study.toml").read_text()


def test_regions_of_a_failure_curve_and_of_a_profile():
    x = np.linspace(0, 10, 11)
    y = np.array([0, 2, 4, 6, 8, 9.6, 10, 9.7, 7, 5, 3], float)
    got = {name: list(idx) for name, idx in regions(x, y)}
    assert got == {"elastic": [0, 1, 2, 3], "pre_peak": [4], "peak": [5, 6, 7], "post_peak": [8, 9, 10]}
    profile = regions(x, np.linspace(5, 0, 11))
    assert len(profile) == 4 and all(name.startswith("x ") for name, _ in profile)
    assert sum(len(idx) for _, idx in profile) == 11


def test_z_score_and_weighted_error_by_hand():
    e = Element("heap", "angle_of_repose_deg", measured=25.0, measured_std=1.0, unit="deg")
    row = element_row(e, np.array([21.0, 23.0, math.nan]))  # a failed replicate is left out
    assert row["simulated"] == 22.0 and row["replicates"] == 2
    assert row["simulated_std"] == pytest.approx(math.sqrt(2.0))
    assert row["z"] == pytest.approx(-3.0 / math.sqrt(1.0 + 2.0))
    assert row["relative_error"] == pytest.approx(0.12)
    totals = weighted_error([{"z": 3.0, "simulated": 1.0}, {"z": -4.0, "simulated": 1.0}])
    assert totals["chi2"] == 25.0 and totals["weighted_error"] == pytest.approx(math.sqrt(12.5))
    assert totals["max_abs_z"] == 4.0


def test_linear_fit_respects_bounds_a_candidate_cannot_go_below_off():
    r = np.array([3.0, -1.0])
    u = Unknown("mu_r", 0.0, 0.0, 1.0, 0.25)
    helps = linear_fit(r, np.array([[-3.0], [1.0]]), [u])  # switching it on cancels the residual
    assert helps.step[0] == pytest.approx(1.0) and helps.chi2 == pytest.approx(0.0, abs=1e-12)
    wrong_way = linear_fit(r, np.array([[3.0], [-1.0]]), [u])  # it would need a negative value
    assert wrong_way.step[0] == pytest.approx(0.0) and wrong_way.chi2 == pytest.approx(10.0)
    trusted = linear_fit(r, np.array([[-3.0], [1.0]]), [u], trust=0.25)
    assert trusted.step[0] == pytest.approx(0.25)


TWO_HEAPS = (DEMO.replace('name = "incline"', 'name = "heap_big"')
             .replace('geometry = "inclined_plane"', 'geometry = "angle_of_repose"')
             .replace("angle_step_deg = 0.5\nmax_angle_deg = 35.0", "particle_count = 800\ncylinder_radius_mm = 20.0")
             .replace("sliding_onset_angle_deg = { value = 22.65, std = 0.5, n = 5 }\n"
                      "rolling_onset_angle_deg = { value = 6.36, std = 0.5, n = 5 }",
                      "angle_of_repose_deg = { value = 20.0, std = 1.0, n = 5 }").split("[calibration]")[0])


def _case(tmp_path, *args, **kwargs):
    study, sens, cal, hyps, items = _hypotheses(tmp_path, *args, **kwargs)
    return analyse(study, sens, cal, hyps, items)


def _hypotheses(tmp_path, residual_deg, refits: dict[str, tuple[float, list[float]]],
                probes: dict[str, list[list[float]]], sim_std=0.5, baseline_refit=None, coded=0.0):
    """A two-heap study (heap: small cylinder, heap_big: large) with given residuals (deg, std 1), the
    refits' measured z per hypothesis (magnitude, z; at calibrated coordinate `coded`) and each candidate's probe shifts per magnitude (deg)."""
    study = load(write_study(tmp_path / "two-heaps", TWO_HEAPS))
    items = elements(study)
    assert [e.name for e in items] == ["heap.angle_of_repose_deg", "heap_big.angle_of_repose_deg"]
    sigma = np.sqrt(1.0 + sim_std**2) * np.ones(2)
    measured = np.array([e.measured for e in items])
    mean = measured + np.array(residual_deg)
    cal = [Unknown("friction_pp", 0.0, -1.0, 1.0, 0.2)]
    sens = Sensitivity(items, cal, {e.name: np.zeros(3) for e in items}, mean, np.full(2, sim_std), sigma,
                       np.array([[1.0], [1.0]]), np.full((2, 1), 0.05), [])
    base_z = np.array(residual_deg) / sigma if baseline_refit is None else np.array(baseline_refit)
    hyps = [Hypothesis("baseline", None, [Evaluation(np.zeros(1), np.zeros(0), base_z, mean, base_z,
                                                     float(np.sum(base_z**2)))])]
    for effect, shifts in probes.items():
        probe = Probe(effect, ["p"], np.array([0.0, *MAGNITUDES]), np.array([[[0.0, 0.0], *shifts]]),
                      np.full((1, 4, 2), 0.1), [])
        a, z = refits[effect]
        z = np.array(z)
        hyps.append(Hypothesis(effect, probe, [Evaluation(np.full(1, coded), np.array([a]), z, mean, z,
                                                          float(np.sum(z**2)))]))
    return study, sens, cal, hyps, items


def test_a_candidate_with_the_wrong_trend_is_not_the_answer(tmp_path):
    # small heap 8 deg too flat, large 4: cohesion steepens the small one more, rolling resistance the large one
    d = _case(tmp_path, [-8.0, -4.0], {"cohesion": (1.0, [0.3, -0.4]), "rolling_resistance": (1.0, [-1.0, 0.5])},
              {"cohesion": [[0.5, 0.2], [2.0, 1.0], [8.0, 4.0]],
               "rolling_resistance": [[1.0, 1.5], [2.5, 3.5], [4.0, 5.5]]})
    by = {c["effect"]: c for c in d["candidates"]}
    assert by["rolling_resistance"]["beyond_noise"] and not by["rolling_resistance"]["matches_trends"]
    assert by["cohesion"]["matches_trends"] and [c["effect"] for c in d["candidates"]][0] == "cohesion"
    assert d["verdict_kind"] == "missing" and "Most likely missing: cohesion" in d["verdict"]
    assert "explains only part" not in d["verdict"]
    (t,) = by["cohesion"]["trends"]
    assert t["seen"] == pytest.approx(4.0) and t["produced"] == pytest.approx(-4.0) and t["significant"]


def test_a_candidate_that_leaves_a_misfit_beyond_noise_is_said_to_explain_only_part(tmp_path):
    d = _case(tmp_path, [-8.0, -4.0], {"cohesion": (1.0, [-3.0, -2.5])}, {"cohesion": [[0.5, 0.2], [2.0, 1.0], [4, 2]]})
    assert d["verdict_kind"] == "missing" and "explains only part" in d["verdict"], d["verdict"]


def test_two_candidates_within_noise_of_each_other_cannot_be_told_apart(tmp_path):
    d = _case(tmp_path, [-6.0, -6.0], {"cohesion": (0.8, [0.4, -0.3]), "rolling_resistance": (0.8, [-0.2, 0.5])},
              {"cohesion": [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]],
               "rolling_resistance": [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]]})
    assert d["verdict_kind"] == "indistinguishable", d["verdict"]
    assert sorted(d["indistinguishable"][0]["effects"]) == ["cohesion", "rolling_resistance"]
    assert "Cannot be told apart" in d["verdict"]


def test_two_refits_closer_than_the_refits_resolve_are_a_tie(tmp_path):
    # little seed noise (simulation std 0.3 deg): the AIC gap between the two refits is far beyond 3 sd
    # of their noise, but a refit stops once the further gain it predicts is below chi2_99(1) = 6.63, so a
    # gap below that may be only where each refit stopped: a tie; a gap above it is an answer
    probes = {e: [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]] for e in ("cohesion", "rolling_resistance")}
    close = {"cohesion": (0.8, [0.3, -0.3]), "rolling_resistance": (0.8, [1.45, 1.2])}  # AIC gap 3.4 + 2
    d = _case(tmp_path / "close", [-6.0, -6.0], close, probes, sim_std=0.3)
    rows = {c["effect"]: c for c in d["candidates"]}
    gap = rows["rolling_resistance"]["aic"] - rows["cohesion"]["aic"]
    noise = 3 * math.hypot(rows["cohesion"]["chi2_own_noise_sd"], rows["rolling_resistance"]["chi2_own_noise_sd"])
    assert max(3.84, noise) < gap < 6.63, (gap, noise)
    assert d["verdict_kind"] == "indistinguishable", d["verdict"]
    assert d["indistinguishable"][0]["effects"] == ["cohesion", "rolling_resistance"]
    apart = {"cohesion": (0.8, [0.3, -0.3]), "rolling_resistance": (0.8, [2.0, 1.8])}  # AIC gap 7.1 + 2
    d = _case(tmp_path / "apart", [-6.0, -6.0], apart, probes, sim_std=0.3)
    assert d["verdict_kind"] == "missing" and "Most likely missing: cohesion" in d["verdict"], d["verdict"]


def test_of_two_refits_within_noise_the_one_that_leaves_the_trend_of_the_means_is_set_apart(tmp_path):
    # the specimens' scatter (sigma 1.1 deg) cannot tell the two refits apart by chi2, and the 2-seed probes
    # show no trend (the same shift on both heaps, se 2 deg); the means can: 5 replicates and 3 seeds give each end a
    # standard error of 0.53 deg, and rolling resistance's refit leaves the small heap 1.7 deg too flat and
    # the large one 1.7 deg too steep
    probes = {e: [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]] for e in ("cohesion", "rolling_resistance")}
    study, sens, cal, hyps, items = _hypotheses(
        tmp_path / "a", [-8.0, -4.0], {"cohesion": (0.8, [0.3, -0.3]), "rolling_resistance": (0.8, [-1.5, 1.5])},
        probes)
    for h in hyps[1:]:
        h.probe.se[:] = 2.0
    d = analyse(study, sens, cal, hyps, items)
    rows = {c["effect"]: c for c in d["candidates"]}
    gap = rows["rolling_resistance"]["aic"] - rows["cohesion"]["aic"]
    assert gap < 6.63 and rows["rolling_resistance"]["matches_trends"] and rows["rolling_resistance"]["plausible"]
    (left,) = rows["rolling_resistance"]["trends"]
    assert left["after_refit"] == pytest.approx(3.0 * math.sqrt(1.25)) and left["left_after_refit"]
    assert left["after_refit_sd"] == pytest.approx(math.sqrt(2 * (1 / 5 + 0.25 / 3)))
    assert rows["rolling_resistance"]["trend_chi2_after"] == pytest.approx(9 * 1.25 / (2 * (1 / 5 + 0.25 / 3)))
    assert rows["rolling_resistance"]["trend_bar"] == pytest.approx(3.841, abs=1e-3)
    assert rows["cohesion"]["reproduces_trends"] and not rows["rolling_resistance"]["reproduces_trends"]
    assert d["verdict_kind"] == "missing" and "Most likely missing: cohesion" in d["verdict"], d["verdict"]
    assert d["set_apart_by_trend"] == ["rolling_resistance"] and "leaves the trend" in d["verdict"]
    # the mirror: the same fit, the other effect reproducing the trend, is the answer even though it ranks second
    d = _case(tmp_path / "b", [-8.0, -4.0], {"cohesion": (0.8, [1.5, -1.5]), "rolling_resistance": (0.8, [0.6, 0.6])},
              probes)
    assert d["verdict_kind"] == "missing" and "Most likely missing: rolling_resistance" in d["verdict"], d["verdict"]
    assert [c["effect"] for c in d["candidates"]][0] == "rolling_resistance"
    # both leave the trend: it separates nothing, and they stay a tie
    d = _case(tmp_path / "c", [-8.0, -4.0], {"cohesion": (0.8, [1.2, -1.2]), "rolling_resistance": (0.8, [-1.5, 1.5])},
              probes)
    assert d["verdict_kind"] == "indistinguishable" and not d["set_apart_by_trend"], d["verdict"]


def test_a_refit_that_keeps_the_trend_sets_another_apart_only_when_it_lowers_chi2_beyond_noise_itself():
    # bond moments lower chi2 beyond noise (AIC 26.0) and leave a trend of the peak force across beam heights;
    # strength scatter keeps the trend and lies within the refits' seed noise of them (AIC 40.1), but its own
    # gain over the baseline is noise: it is no answer, so it sets nothing apart, and the two stay a tie
    from demcal.diagnosis.verdict import _leader

    def row(effect, beyond, aic, sd, trend):
        return {"effect": effect, "beyond_noise": beyond, "matches_trends": True, "plausible": True, "aic": aic,
                "chi2_own_noise_sd": sd, "reproduces_trends": abs(trend) < 1.0, "signature_z": None,
                "trends": [{"condition": "beam_height_mm", "observable": "peak_force_N", "after_refit": trend,
                            "after_refit_seed_sd": 0.39}]}
    moment, scatter = row("bond_moment", True, 26.0, 3.1, 2.23), row("bond_strength_scatter", False, 40.1, 3.6, 0.58)
    best, tied, apart = _leader([moment, scatter])
    assert best is moment and tied == [scatter] and apart == []
    # the same strength scatter with a gain beyond noise of its own is the answer, and bond moments set apart
    scatter["beyond_noise"] = True
    best, tied, apart = _leader([moment, scatter])
    assert best is scatter and tied == [] and apart == [moment]


def test_of_tied_refits_that_all_leave_the_trend_the_one_whose_probes_move_it_the_seen_way_is_the_answer(tmp_path):
    # the large heap 8 deg too flat, the small 4: a trend of -4 deg across the cylinder size. Both refits fit
    # the level within noise of each other and both leave the trend (-2.7 and +3.4 deg, se 0.75), so neither
    # the chi2 nor the trend after the refits tells them apart; the probes do: rolling resistance steepens
    # the large heap more (its trend per unit magnitude +3.2 deg, 6 sd of the slope), cohesion both alike
    # (0 sd). Cohesion ranks first by AIC; rolling resistance is the answer, cohesion set apart
    probes = {"cohesion": [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]], "rolling_resistance": [[1.0, 2.0], [2.5, 4.5], [4.0, 7.0]]}
    refits = {"cohesion": (0.8, [1.2, -1.2]), "rolling_resistance": (0.8, [-1.5, 1.5])}
    d = _case(tmp_path / "a", [-4.0, -8.0], refits, probes)
    rows = {c["effect"]: c for c in d["candidates"]}
    assert rows["cohesion"]["aic"] < rows["rolling_resistance"]["aic"]
    assert not rows["cohesion"]["reproduces_trends"] and not rows["rolling_resistance"]["reproduces_trends"]
    sd = math.hypot(math.hypot(0.5, 0.5) * math.sqrt(2 / 3), 0.1 * math.sqrt(2)) / math.sqrt(1 / 16 + 1 / 4 + 1)
    slope = (0.25 * 1.0 + 0.5 * 2.0 + 1.0 * 3.0) / (1 / 16 + 1 / 4 + 1)
    assert rows["rolling_resistance"]["signature_z"] == pytest.approx(slope / sd)
    assert rows["cohesion"]["signature_z"] == pytest.approx(0.0)
    assert d["verdict_kind"] == "missing" and "Most likely missing: rolling_resistance" in d["verdict"], d["verdict"]
    assert d["set_apart_by_trend"] == ["cohesion"] and "do not move the trend" in d["verdict"]
    assert [c["effect"] for c in d["candidates"]][0] == "rolling_resistance"
    # probes that move the trend alike: nothing sets them apart, and they stay a tie
    same = {e: probes["rolling_resistance"] for e in probes}
    d = _case(tmp_path / "b", [-4.0, -8.0], refits, same)
    assert d["verdict_kind"] == "indistinguishable" and not d["set_apart_by_trend"], d["verdict"]
    # cohesion's refit reproduces the trend (+0.6 deg after it, rolling resistance's +2.5, se 1.0): its probes'
    # direction (0 sd against 3.2) does not set it apart, the two kinds of evidence disagree; and the trends
    # after the refits do not differ beyond the seeds' scatter (sd 1.15): a tie
    d = _case(tmp_path / "c", [-4.0, -8.0], {"cohesion": (0.8, [-0.2, 0.2]), "rolling_resistance": (0.8, [-0.9, 0.9])},
              probes, sim_std=1.0)
    rows = {c["effect"]: c for c in d["candidates"]}
    assert rows["cohesion"]["reproduces_trends"] and not rows["rolling_resistance"]["reproduces_trends"]
    assert not rows["rolling_resistance"]["trend_difference"]["differ"]
    assert rows["rolling_resistance"]["signature_z"] > max(2.0, 2 * math.sqrt(2)) and rows["cohesion"]["signature_z"] == 0
    assert d["verdict_kind"] == "indistinguishable" and not d["set_apart_by_trend"], d["verdict"]


def test_a_refit_just_past_the_trend_bar_is_not_set_apart_when_its_trend_is_the_others_within_seed_noise(tmp_path):
    # both refits are measured against the same laboratory means, so their trends differ by the model's
    # seed scatter alone: rolling resistance's refit leaves the trend (+2.5 deg against a standard error of
    # the means of 1.0) and cohesion's does not (+0.7), but with a seed scatter of 1 deg the two trends are
    # the same within it (difference 1.8 deg, sd 1.15): a tie, not an answer. With a seed scatter of 0.3 deg
    # the same refits do differ, and cohesion is the answer
    probes = {e: [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]] for e in ("cohesion", "rolling_resistance")}
    refits = {"cohesion": (0.8, [-1.2, -0.7]), "rolling_resistance": (0.8, [-0.9, 0.9])}
    verdicts = {}
    for sim_std in (1.0, 0.3):
        study, sens, cal, hyps, items = _hypotheses(tmp_path / f"s{sim_std}", [-8.0, -4.0], refits, probes,
                                                    sim_std=sim_std)
        for h in hyps[1:]:
            h.probe.se[:] = 2.0
        d = analyse(study, sens, cal, hyps, items)
        rows = {c["effect"]: c for c in d["candidates"]}
        assert rows["cohesion"]["reproduces_trends"] and not rows["rolling_resistance"]["reproduces_trends"]
        (t,) = rows["rolling_resistance"]["trends"]
        (u,) = rows["cohesion"]["trends"]
        assert t["after_refit_seed_sd"] == pytest.approx(math.sqrt(2) * sim_std / math.sqrt(3))  # 3 seeds, both ends
        difference = rows["rolling_resistance"]["trend_difference"]
        assert difference["against"] == "cohesion"
        assert difference["chi2"] == pytest.approx((t["after_refit"] - u["after_refit"]) ** 2
                                                   / (t["after_refit_seed_sd"] ** 2 + u["after_refit_seed_sd"] ** 2))
        verdicts[sim_std] = d
    tie, apart = verdicts[1.0], verdicts[0.3]
    assert tie["verdict_kind"] == "indistinguishable" and not tie["set_apart_by_trend"], tie["verdict"]
    assert sorted(tie["indistinguishable"][0]["effects"]) == ["cohesion", "rolling_resistance"]
    assert apart["verdict_kind"] == "missing", apart["verdict"]
    assert apart["set_apart_by_trend"] == ["rolling_resistance"], apart["verdict"]
    assert "Most likely missing: cohesion" in apart["verdict"] and "beyond their seeds' scatter" in apart["verdict"]


def test_an_alternative_within_noise_of_the_leader_is_a_tie_even_below_the_noise_bar(tmp_path):
    # noisy heaps (simulation std 2 deg): cohesion clears the bar of "something is missing"; rolling
    # resistance does not by itself, but it improves the fit by AIC and chi2_95 and lies within noise of
    # cohesion: the data cannot say which; an alternative that explains nothing does not tie
    probes = {e: [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]] for e in ("cohesion", "rolling_resistance")}
    d = _case(tmp_path / "a", [-6.0, -6.0], {"cohesion": (0.8, [0.4, -0.3]), "rolling_resistance": (0.8, [1.5, 1.5])},
              probes, sim_std=2.0)
    rows = {c["effect"]: c for c in d["candidates"]}
    assert rows["cohesion"]["beyond_noise"] and not rows["rolling_resistance"]["beyond_noise"]
    assert rows["rolling_resistance"]["plausible"]
    assert d["verdict_kind"] == "indistinguishable", d["verdict"]
    assert d["indistinguishable"][0]["effects"] == ["cohesion", "rolling_resistance"]
    d = _case(tmp_path / "b", [-6.0, -6.0], {"cohesion": (0.8, [0.4, -0.3]), "rolling_resistance": (0.8, [3.0, 2.5])},
              probes, sim_std=2.0)
    assert d["verdict_kind"] == "missing" and not d["indistinguishable"], d["verdict"]


def test_within_noise_says_nothing_is_missing(tmp_path):
    d = _case(tmp_path, [0.9, -1.2], {"cohesion": (0.25, [0.5, -0.9])}, {"cohesion": [[0.3, 0.1], [1, 0.5], [3, 1.5]]})
    assert d["within_noise"] and not d["candidates"][0]["beyond_noise"]
    assert d["verdict_kind"] == "nothing" and "nothing is missing" in d["verdict"]


def test_a_candidate_past_the_95_percent_test_but_short_of_the_bar_is_named_as_a_hint_not_a_finding(tmp_path):
    # both heaps 1.8 deg too flat (z 1.6 each, chi2 5.2): cohesion's refit leaves z 0.1, a gain of 5.2, past
    # chi2_95(1) = 3.84 and short of chi2_99(1) = 6.63
    d = _case(tmp_path, [-1.8, -1.8], {"cohesion": (0.5, [0.1, -0.1])}, {"cohesion": [[0.5, 0.5], [1, 1], [3, 3]]})
    (c,) = d["candidates"]
    assert c["plausible"] and not c["beyond_noise"] and d["verdict_kind"] == "nothing", d["verdict"]
    assert "nothing is missing" in d["verdict"] and "Nearest to the bar: cohesion" in d["verdict"], d["verdict"]
    # a gain inside the 95 % test names no candidate
    d = _case(tmp_path / "b", [0.9, -1.2], {"cohesion": (0.25, [0.5, -0.9])},
              {"cohesion": [[0.3, 0.1], [1, 0.5], [3, 1.5]]})
    assert d["verdict_kind"] == "nothing" and "Nearest to the bar" not in d["verdict"], d["verdict"]


def test_a_misfit_spread_over_every_element_within_3_sd_is_nothing_missing_with_the_bar_named(tmp_path):
    # both heaps 3 deg too steep (z 2.7 each): chi2 14.4 on 1 dof is beyond the 99 % bar (6.6), no element
    # beyond 3 sd, and no candidate gains: a model-form misfit, not a missing effect
    d = _case(tmp_path, [3.0, 3.0], {"cohesion": (0.25, [2.6, 2.6])}, {"cohesion": [[0.3, 0.3], [1, 1], [3, 3]]})
    assert not d["within_noise"] and d["baseline"]["within_tolerance"]
    assert d["verdict_kind"] == "nothing" and "exceeds the 99 % bar" in d["verdict"], d["verdict"]
    d = _case(tmp_path, [3.0, 3.6], {"cohesion": (0.25, [2.6, 3.2])}, {"cohesion": [[0.3, 0.3], [1, 1], [3, 3]]})
    assert d["verdict_kind"] == "outside", d["verdict"]  # the large heap at z 3.2


def test_a_misfit_no_candidate_explains_is_outside_the_registry(tmp_path):
    d = _case(tmp_path, [-6.0, 6.0], {"cohesion": (1.0, [-5.2, 5.4])}, {"cohesion": [[0.3, 0.1], [1, 0.5], [3, 1.5]]})
    assert not d["within_noise"] and d["verdict_kind"] == "outside", d["verdict"]
    assert "refit's own seeds" not in d["verdict"]  # no refit fitted, on any seeds


def test_a_calibration_its_own_refit_improves_is_not_converged(tmp_path):
    d = _case(tmp_path, [-6.0, -6.0], {"cohesion": (0.0, [-0.5, -0.5])}, {"cohesion": [[0, 0], [0, 0], [0, 0]]},
              baseline_refit=[0.2, -0.3])
    assert not d["baseline"]["converged"] and "not at a local optimum" in d["verdict"]
    assert f"friction_pp start = {d['baseline']['recalibrated']['friction_pp']:.4g}" in d["verdict"], d["verdict"]
    assert d["verdict_kind"] == "nothing"


class _Runs:
    """Stands in for the evaluator in one logic test: every point gives the same heap angles."""
    pool_scope = None  # its seed scatter is pooled over the whole store, as the real evaluator's by default

    def __init__(self, angles):
        self.angles, self.points = angles, []

    def run(self, points, seeds, label=""):
        from types import SimpleNamespace
        self.points += points
        return [{t: [SimpleNamespace(ok=True, key=f"{t}{s}", responses={"angle_of_repose_deg": self.angles[t]})
                     for s in seeds] for t in tests} for _, _, tests in points]


def test_a_candidate_whose_gain_the_calibrated_parameters_reach_alone_is_not_missing(tmp_path):
    # the calibration stalled 6 deg off; cohesion's refit moved friction to coded 0.5 and fits. The baseline
    # run there (cohesion off) fits as well, so the gain was friction's, not cohesion's
    from demcal.diagnosis.diagnose import _controls
    args = ([-6.0, -6.0], {"cohesion": (0.8, [0.3, -0.2])}, {"cohesion": [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]]})
    stalled = analyse(*_hypotheses(tmp_path / "a", *args, baseline_refit=[-5.3, -5.3], coded=0.5))
    assert stalled["verdict_kind"] == "missing", stalled["verdict"]
    study, sens, cal, hyps, items = _hypotheses(tmp_path / "b", *args, baseline_refit=[-5.3, -5.3], coded=0.5)
    measured = {e.test: e.measured for e in items}
    runs = _Runs({"heap": measured["heap"] + 0.2, "heap_big": measured["heap_big"] - 0.3})
    _controls(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, [2001, 2002], items)
    (control,) = runs.points
    assert control[0] is study and control[1]["friction_pp"] == pytest.approx(0.5)  # the effect off, friction moved
    d = analyse(study, sens, cal, hyps, items)
    assert not d["candidates"][0]["beyond_noise"] and d["verdict_kind"] == "nothing", d["verdict"]
    assert not d["baseline"]["converged"] and d["baseline"]["rounds"][-1]["at_refit_of"] == "cohesion"


class _RunsBy(_Runs):
    """Stands in for the evaluator in one logic test: the heap angles a point gives depend on whether the
    point has the candidate effect on."""

    def __init__(self, with_effect, without):
        super().__init__(None)
        self.by = (without, with_effect)

    def run(self, points, seeds, label=""):
        from types import SimpleNamespace
        self.points += points
        self.seeds = seeds
        return [{t: [SimpleNamespace(ok=True, key=f"{t}{s}{len(self.points)}{k}",
                                     responses={"angle_of_repose_deg": self.by[bool(v.model.effects)][t]})
                     for s in seeds] for t in tests} for k, (v, _, tests) in enumerate(points)]


def test_a_candidate_is_judged_by_its_best_point_run_again_not_by_its_luckiest_refit(tmp_path):
    # cohesion's refit met both heaps on its seeds; run again on seeds of its own it is as far off as the
    # baseline: the luck was the seeds'. Without the confirmation it would be "missing"
    from demcal.diagnosis.diagnose import CONFIRM_SEED_BASE, _confirm
    args = ([-6.0, -6.0], {"cohesion": (0.8, [0.3, -0.2])}, {"cohesion": [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]]})
    lucky = analyse(*_hypotheses(tmp_path / "a", *args))
    assert lucky["verdict_kind"] == "missing", lucky["verdict"]
    study, sens, cal, hyps, items = _hypotheses(tmp_path / "b", *args)
    measured = {e.test: e.measured for e in items}
    off = {"heap": measured["heap"] - 6.0, "heap_big": measured["heap_big"] - 6.0}
    runs = _RunsBy(with_effect={"heap": measured["heap"] - 5.8, "heap_big": measured["heap_big"] - 6.1}, without=off)
    _confirm(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, [CONFIRM_SEED_BASE + i for i in range(1, 5)], items)
    assert len(runs.points) == 3 and runs.seeds == [3001, 3002, 3003, 3004]
    (calibrated_point, base_point, cohesion_point) = runs.points
    assert calibrated_point[0] is study and calibrated_point[1]["friction_pp"] == pytest.approx(0.0)
    assert base_point[0] is study and cohesion_point[0].model.effects == ("cohesion",)
    assert hyps[0].evaluations[-2].at_calibrated and hyps[0].evaluations[-2].seeds == 4
    assert cohesion_point[1]["cohesion_energy_density_J_m3"] > 0  # at the magnitude its refit found
    assert hyps[1].best.confirmed and hyps[1].best.seeds == 4 and hyps[0].best.confirmed
    d = analyse(study, sens, cal, hyps, items)
    assert not d["candidates"][0]["beyond_noise"] and d["verdict_kind"] == "outside", d["verdict"]
    assert d["candidates"][0]["rounds"][-1]["confirmation"] is True
    # the verdict says which candidate fitted on its refit's seeds only, and how to test it
    c = d["candidates"][0]
    assert (f"cohesion (chi2 {c['rounds'][0]['chi2']:.3g} on its refit's seeds, {c['chi2_after']:.3g} on fresh "
            "seeds)") in d["verdict"], d["verdict"]
    assert "`demcal add-effect STUDY cohesion`" in d["verdict"]
    # the confirmation's seed noise is that of a mean over its 4 seeds, not over the refit's 2
    from demcal.evaluation.scatter import chi2_noise_sd, seed_noise
    z = hyps[1].best.z
    assert d["candidates"][0]["chi2_own_noise_sd"] == pytest.approx(chi2_noise_sd(z, seed_noise(sens, 4)))
    assert chi2_noise_sd(z, seed_noise(sens, 4)) < chi2_noise_sd(z, seed_noise(sens))


def test_the_refit_surrogate_finds_an_effect_that_acts_above_a_threshold():
    # nothing until half the range, then the whole correction: a step of a quarter of the range sees nothing
    probe = Probe("cohesion", ["k"], np.array([0.0, *MAGNITUDES]), np.array([[[0.0], [0.0], [0.5], [8.0]]]),
                  np.zeros((1, 4, 1)), [])
    ev = propose(np.array([-6.0]), np.zeros((1, 0)), np.array([1.0]), np.zeros(0), np.zeros(0), np.zeros(0), probe,
                 lambda a: np.zeros(1), np.zeros(0), 0.5)
    assert ev.magnitude[0] == pytest.approx(0.5 + 0.5 * 5.5 / 7.5, abs=0.02) and ev.predicted_chi2 < 0.05
    broken = Probe("c", ["k"], probe.magnitudes, np.array([[[0.0], [1.0], [np.nan], [2.0]]]), probe.se, [])
    assert usable_magnitudes(broken).tolist() == [0.25]


def test_a_probes_standard_error_between_magnitudes_is_interpolated_never_the_off_points_zero():
    # a refit at 0.05 of the range lies between "off" (exact, se 0) and the first probe (0.25, se 0.4): the
    # change there is a fifth of the probe's and so is its error; the nearest probed magnitude would say 0
    probe = Probe("bond_moment", ["k", "m"], np.array([0.0, *MAGNITUDES]),
                  np.array([[[0.0], [1.0], [2.0], [4.0]], [[0.0], [0.0], [0.0], [0.0]]]),
                  np.array([[[0.0], [0.4], [0.6], [1.0]], [[0.0], [0.3], [0.3], [0.3]]]), [])
    assert probe.at([0.05, 0.0]) == pytest.approx([0.2])
    assert probe.se_at([0.05, 0.0]) == pytest.approx([0.08])
    assert probe.se_at([0.375, 0.0]) == pytest.approx([0.5])
    assert probe.se_at([0.05, 0.25]) == pytest.approx([math.hypot(0.08, 0.3)])


def test_a_refit_that_overshot_a_steep_response_is_not_finished():
    # the real run at full magnitude overshot (z +6 where the probe line said 0); the correction, exact there
    # and at the calibrated point, bends the curve between them: the next proposal lies between the probed
    # magnitudes, predicting a far lower chi2, so one more round is due
    probe = Probe("cohesion", ["k"], np.array([0.0, *MAGNITUDES]), np.array([[[0.0], [0.5], [2.0], [6.0]]]),
                  np.zeros((1, 4, 1)), [])
    r, jw, x0 = np.array([-6.0]), np.zeros((1, 0)), np.zeros(0)
    overshot = Evaluation(np.zeros(0), np.array([1.0]), np.zeros(1), mean=np.zeros(1), z=np.array([6.0]), chi2=36.0)
    h = Hypothesis("cohesion", probe, [overshot])
    delta = correction(h, r, jw, np.ones(1), x0)
    assert delta(np.array([1.0])) == pytest.approx([6.0]) and delta(np.array([0.0])) == pytest.approx([0.0])
    proposal = propose(r, jw, np.ones(1), x0, np.zeros(0), np.zeros(0), probe, delta, np.zeros(0), 0.3)
    assert 0.5 < proposal.magnitude[0] < 0.7 and proposal.predicted_chi2 < 1.0
    tau = np.array([0.3])
    assert unfinished(overshot, proposal, tau)
    # a refit whose next step would gain less than noise is finished, and so is one with no real point
    close = Evaluation(np.zeros(0), np.array([0.5]), np.zeros(1), mean=np.zeros(1), z=np.array([1.5]), chi2=2.25)
    assert not unfinished(close, proposal, tau)
    assert not unfinished(None, proposal, tau)
    noisy = np.array([3.0])  # 3 sd of this chi2's seed noise is larger than the gain
    assert not unfinished(overshot, proposal, noisy)


def test_the_refit_moves_two_parameters_of_one_effect_apart():
    # element 0 wants +4 (only parameter 1 gives it), element 1 wants 0 (parameter 2 would spoil it)
    shift = np.zeros((2, 4, 2))
    shift[0, 1:, 0] = [1.0, 2.0, 4.0]
    shift[1, 1:, :] = [[1.0, 3.0], [2.0, 6.0], [4.0, 12.0]]
    probe = Probe("rolling_resistance", ["pp", "pw"], np.array([0.0, *MAGNITUDES]), shift, np.zeros((2, 4, 2)), [])
    ev = propose(np.array([-4.0, 0.0]), np.zeros((2, 0)), np.ones(2), np.zeros(0), np.zeros(0), np.zeros(0), probe,
                 lambda a: np.zeros(2), np.zeros(0), 0.5)
    assert ev.magnitude.tolist() == pytest.approx([1.0, 0.0]) and ev.predicted_chi2 < 1e-9


def test_candidates_are_the_effects_every_test_can_run(tmp_path):
    study = load(write_study(tmp_path / "demo", DEMO))
    chosen, refused = candidate_effects(study)
    assert chosen == ["cohesion", "rolling_resistance", "size_distribution"]
    assert "particle_shape" in refused and "bonds" in refused
    tests = [name for name, _ in separating_geometries(study, "cohesion", "rolling_resistance")]
    assert "inclined_plane" in tests and "triaxial" not in tests  # triaxial is YADE only: not on the study's solver


def test_trend_across_conditions_is_judged_in_the_unit(tmp_path):
    study = load(write_study(tmp_path / "two-heaps", TWO_HEAPS))
    items = elements(study)
    # the small heap's measured scatter is 4x larger: z shrinks while the residual in degrees does the opposite
    rows = [{"test": "heap", "observable": "angle_of_repose_deg", "region": "", "z": -2.0, "residual": -8.0,
             "measured_std": 4.0, "simulated_std": 0.5, "replicates": 2, "unit": "deg"},
            {"test": "heap_big", "observable": "angle_of_repose_deg", "region": "", "z": -4.0, "residual": -4.0,
             "measured_std": 1.0, "simulated_std": 0.5, "replicates": 2, "unit": "deg"}]
    (trend,) = _trends(study, rows, items)
    assert trend["conditions"] == ["cylinder_radius_mm", "particle_count"]
    assert trend["residual_change"] == pytest.approx(4.0) and trend["z_change"] == pytest.approx(-2.0)
    # a difference of means: each end's standard error (5 laboratory replicates, 2 seeds), not one specimen's
    # scatter; with the latter (sqrt(17 + 0.5) = 4.2 deg) the 4 deg change would be hidden
    assert trend["residual_change_sd"] == pytest.approx(math.sqrt(16 / 5 + 0.125 + 1 / 5 + 0.125)) and trend["trend"]
    assert "15 -> 20" in trend["text"] and "deg" in trend["text"]


def test_add_effect_makes_a_new_version_and_keeps_the_old(tmp_path):
    folder = write_study(tmp_path / "demo", DEMO)
    (folder / "calibration").mkdir()
    (folder / "calibration" / "summary.json").write_text(
        '{"calibrated": {"friction_pp": 0.61}, "parameters": {}}')
    change = add_effect(folder, "rolling_resistance", ["rolling_friction_pw=0,0.2"])
    assert change["version"] == 2 and [p.name for p in archived(folder)] == ["v1"]
    assert not EffectChange.from_json(change).undeclared()  # the record declares every field written
    assert (folder / "versions" / "v1" / "study.toml").read_text() == DEMO
    assert (folder / "versions" / "v1" / "calibration" / "summary.json").is_file()
    assert not (folder / "calibration").exists()
    text = (folder / "study.toml").read_text()
    assert text.startswith("# Diagnosis example")  # comments kept
    study = load(folder)
    assert study.model.effects == ("rolling_resistance",)
    assert (study.parameters["rolling_friction_pw"].low, study.parameters["rolling_friction_pw"].high) == (0.0, 0.2)
    assert study.parameters["rolling_friction_pp"].high == 0.3  # the registry's default range
    assert study.parameters["friction_pp"].start == 0.61  # continues from the previous calibration
    # no diagnosis: the new parameters start inside their range, off the effect's "off" value (0)
    assert study.parameters["rolling_friction_pw"].start == pytest.approx(0.05)
    assert study.parameters["rolling_friction_pp"].start == pytest.approx(0.075)


@pytest.mark.parametrize("args, message", [
    (["rolling_resistence"], "did you mean 'rolling_resistance'"),
    (["particle_shape"], "cannot represent effect 'particle_shape'"),
    (["rolling_resistance", "--range", "0,0.3"], "give NAME=low,high"),
    (["rolling_resistance", "--range", "rolling_friction_pp=0.3,0.1"], "not a range within physical bounds"),
    (["cohesion", "--range=-5,10"], "not a range within physical bounds"),
])
def test_add_effect_refuses_bad_input_and_changes_nothing(tmp_path, args, message):
    folder = write_study(tmp_path / "demo", DEMO)
    result = demcal("add-effect", str(folder), *args)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert (folder / "study.toml").read_text() == DEMO and not (folder / "versions").exists()


def test_study_file_checks_for_the_new_fields(tmp_path):
    bad = DEMO.replace("friction_pp = { low = 0.2, high = 0.9 }", "friction_pp = { low = 0.2, high = 0.9, start = 1.5 }")
    bad = bad.replace('method = "least_squares"', 'method = "least_square"')
    result = demcal("validate", str(write_study(tmp_path / "bad", bad)))
    assert result.returncode == 2
    assert "parameters.friction_pp.start" in result.stderr and "calibration.method" in result.stderr
    assert "did you mean 'least_squares'" in result.stderr


def test_parameter_uncertainty_and_identifiability_from_sensitivities():
    from demcal.calibrate.uncertainty import analyse

    def sens(columns):
        items = [Element("t", f"o{i}", 0.0, 1.0, "1") for i in range(len(columns[0]))]
        unknowns = [Unknown(n, 0.0, -1.0, 1.0, 0.2, factor=Factor(n, 0.0, 2.0)) for n in ("a", "b")]
        jac = np.array(columns, float).T
        return Sensitivity(items, unknowns, {}, np.zeros(len(items)), np.zeros(len(items)), np.ones(len(items)),
                           jac, np.zeros(jac.shape), [])
    # a moves o0 by 4 z per coded unit: coded std 1/4, actual std 0.25 * (2 - 0) / 2; b moves nothing
    got = analyse(sens([[4.0, 0.0], [0.0, 0.0]]), {"a": 1.0, "b": 1.0})["parameters"]
    assert got["a"]["identified"] and got["a"]["std"] == pytest.approx(0.25)
    assert not got["b"]["identified"] and math.isinf(got["b"]["std"])
    # two parameters that move the only observable the same way: neither is identified
    got = analyse(sens([[2.0, 1.0], [2.0, 1.0]]), {"a": 1.0, "b": 1.0})["parameters"]
    assert not got["a"]["identified"] and not got["b"]["identified"]


def test_a_separating_test_that_gives_the_same_value_at_both_refits_is_said_not_to_separate_them():
    from demcal.diagnosis.diagnose import separates
    from demcal.diagnosis.verdict import tie_text
    assert not separates(np.array([0.5, 0.5]), np.array([0.5, 0.5]))  # deterministic and equal
    assert not separates(np.array([9.0, 11.0]), np.array([10.0, 10.5]))  # within seed scatter
    assert separates(np.array([0.5, 0.5]), np.array([9.0, 9.0]))
    assert separates(np.array([9.0, 9.2, 9.1]), np.array([12.0, 12.1, 11.9]))

    def verdict(same: bool, used: bool = False) -> str:
        values = {"rolling_onset_angle_deg": {"rolling_resistance": 0.5, "cohesion": 0.5 if same else 9.0,
                                              "unit": "deg", "separates": not same}}
        return tie_text({"verdict_template": "Cannot be told apart{separating}.", "indistinguishable": [
            {"effects": ["rolling_resistance", "cohesion"], "separating_tests": ["inclined_plane (...)"],
             "separating_used": [used], "predicted_difference": {"values": values, "runs": 4}}]})

    assert "would not separate them" in verdict(True)
    assert "would not separate them" not in verdict(False) and "0.5 vs 9 deg" in verdict(False)
    assert "add inclined_plane" in verdict(False)
    # a separating test the study already has is not one to add
    assert "add inclined_plane" not in verdict(True, used=True) and "the study already has inclined_plane" in \
        verdict(True, used=True)


def test_the_refit_trust_region_follows_the_real_runs():
    from demcal.diagnosis.refit import TRUST_MAX, TRUST_MIN, TRUST_START, adapt_trust

    def after(chi2: float, predicted: float, step: float, reference: float = 100.0, trust: float = TRUST_START):
        h = Hypothesis("baseline", None, trust=trust)
        ev = Evaluation(np.array([step]), np.zeros(0), np.array([math.sqrt(predicted)]))
        ev.chi2 = chi2
        adapt_trust(h, ev, reference, np.zeros(1))
        return h.trust

    assert after(335.0, 0.3, 0.3) == pytest.approx(TRUST_START / 2)  # a step that made it worse: halve
    assert after(90.0, 10.0, 0.3) == pytest.approx(TRUST_START / 2)  # kept a ninth of the promise: halve
    assert after(20.0, 10.0, 0.3) == pytest.approx(2 * TRUST_START)  # kept the promise at the edge: double
    assert after(20.0, 10.0, 0.1) == pytest.approx(TRUST_START)  # kept it well inside: stay
    assert after(50.0, 10.0, 0.3) == pytest.approx(TRUST_START)  # kept half of it: stay
    assert after(20.0, 10.0, 0.6, trust=TRUST_MAX) == pytest.approx(TRUST_MAX)
    assert after(math.inf, 10.0, 0.3, trust=TRUST_MIN) == pytest.approx(TRUST_MIN)  # a failed run


def test_no_correction_while_the_calibrated_point_is_the_best_real_point():
    r, jw, x0 = np.array([3.0]), np.array([[1.0]]), np.zeros(1)
    h = Hypothesis("baseline", None)
    worse = Evaluation(np.array([0.6]), np.zeros(0), np.array([3.6]))
    worse.z, worse.chi2 = np.array([18.0]), 324.0  # the linear model promised 3.6 and the run gave 18
    h.evaluations.append(worse)
    assert correction(h, r, jw, np.ones(1), x0, start_chi2=9.0)(np.zeros(0)) == pytest.approx([0.0])
    assert correction(h, r, jw, np.ones(1), x0)(np.zeros(0)) == pytest.approx([18.0 - 3.6])


def test_seed_scatter_is_pooled_over_points_of_a_similar_level():
    """Two seeds that agree by chance must not make the scatter small: the store's other points of the same
    test pool in; a point at a very different level (a force twice as large) does not."""
    from demcal.evaluation.scatter import pool
    rng = np.random.default_rng(3)
    lucky = np.array([20.50, 20.55])  # a 2-seed std of 0.035 where the test scatters by 2.5
    others = [rng.normal(20.0, 2.5, 2) for _ in range(40)]
    std, dof, k = pool([lucky] + others, 20.5)
    assert 1.8 < std < 3.2 and dof == 41 and k == 41
    far = [rng.normal(60.0, 10.0, 3) for _ in range(10)]
    assert pool([lucky] + others + far, 20.5)[2] == 41  # the far points are left out
    assert pool([lucky], 20.5)[0] == pytest.approx(np.std(lucky, ddof=1))
    assert pool([np.array([1.0, math.nan])], 1.0) == (0.0, 0, 0)  # one finite value: no scatter to pool


def test_a_finite_difference_under_the_seed_scatter_is_not_resolved_and_its_step_grows():
    from demcal.evaluation.sensitivity import MAX_STEP, _grown, resolved
    items = [Element("heap", "angle_of_repose_deg", 20.0, 1.0, "deg")]
    u = Unknown("friction_pw", 0.7, -1.0, 1.0, 0.2)

    def sens(change_deg, sim_std):
        return Sensitivity(items, [u], {items[0].name: np.array([15.0, 16.0])}, np.array([15.5]),
                           np.array([sim_std]), np.array([1.5]), np.array([[change_deg / u.step]]),
                           np.array([[0.1 / u.step]]), [])
    # 1 deg over a 10 % step, on heaps whose seeds scatter 1.3 deg: two seeds cannot say its sign
    assert not resolved(sens(1.0, 1.3), 0)
    assert resolved(sens(4.0, 1.3), 0) and resolved(sens(1.0, 0.2), 0)
    grown = _grown(u)  # 0.2 -> 0.4 does not fit above 0.7: it turns to the side with room
    assert grown.step == pytest.approx(-0.4)
    assert _grown(Unknown("friction_pw", 0.0, -1.0, 1.0, MAX_STEP)) is None


def test_candidates_are_ranked_by_aic_so_two_parameters_must_earn_their_place(tmp_path):
    # rolling resistance (two parameters) fits a little closer than cohesion (one): by chi2 it would
    # lead; by AIC cohesion does, and the two tie
    probes = {e: [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]] for e in ("cohesion", "rolling_resistance")}
    d = _case(tmp_path, [-6.0, -6.0], {"cohesion": (0.8, [0.5, -0.5]), "rolling_resistance": (0.8, [0.3, -0.3])},
              probes)
    rows = {c["effect"]: c for c in d["candidates"]}
    assert rows["rolling_resistance"]["chi2_after"] < rows["cohesion"]["chi2_after"]
    assert [c["effect"] for c in d["candidates"]][:2] == ["cohesion", "rolling_resistance"]
    assert d["verdict_kind"] == "indistinguishable" and d["indistinguishable"][0]["aic_gap"] > 0


def test_the_laboratorys_excess_scatter_over_the_models_seeds_by_hand():
    from demcal.evaluation.scatter import excess_spread
    lab = [Element("t", "a", 10.0, 2.0, "N", replicates=5), Element("t", "b", 10.0, 0.5, "N", replicates=5),
           Element("t", "c", 10.0, 2.0, "N", replicates=1), Element("t", "d", 10.0, 2.0, "N", replicates=5),
           Element("t", "e", 10.0, 2.0, "N", region="peak", replicates=5)]
    z = excess_spread(lab, np.array([1.0, 1.0, 1.0, 0.0, 1.0]), np.array([8, 8, 8, 8, 8]))
    assert z[0] == pytest.approx(math.log(2.0) / math.sqrt(1 / 8 + 1 / 16))
    assert z[1] == 0.0  # the model scatters more: not penalised
    assert np.isnan(z[2:]).all()  # one specimen; a deterministic test; a curve region


def test_a_laboratory_scattering_beyond_the_model_is_said_beside_the_verdict_not_judged(tmp_path):
    # the means within noise; the replicates scatter 4x the model's seeds: the verdict stays "nothing" and
    # says so; a laboratory scattering as the model does adds nothing to it
    study, sens, cal, hyps, items = _hypotheses(tmp_path, [0.9, -1.2], {"cohesion": (0.25, [0.5, -0.9])},
                                                {"cohesion": [[0.3, 0.1], [1, 0.5], [3, 1.5]]})
    names = [e.name for e in items]
    wide = {"excess": True, "chi2": 40.0, "bar": 9.21, "elements": 2, "z": {names[0]: 5.0, names[1]: 3.9},
            "ratio": {names[0]: 4.0, names[1]: 3.0}}
    d = analyse(study, sens, cal, hyps, items, wide)
    assert d["verdict_kind"] == "nothing" and d["scatter"] == wide
    assert "scatter more than the model's seeds (heap.angle_of_repose_deg 4x" in d["verdict"], d["verdict"]
    d = analyse(study, sens, cal, hyps, items, {**wide, "excess": False, "chi2": 3.0})
    assert d["verdict_kind"] == "nothing" and "scatter more" not in d["verdict"]


def test_the_replicate_scatter_is_compared_with_the_seed_scatter_pooled_over_the_store(tmp_path):
    from demcal.diagnosis.spread import replicate_scatter
    from demcal.evaluation.scatter import pooled
    study = load(write_study(tmp_path / "two-heaps", TWO_HEAPS))
    items = elements(study)  # 1 deg std over 5 heaps each
    scatter = pooled(study, items, {items[0].name: np.array([20.0, 20.5, 19.5]),
                                    items[1].name: np.array([20.0, 20.0, 20.0])})
    d = replicate_scatter(items, scatter.std, scatter.dof)
    # the store is empty: the small heap's own three seeds (sd 0.5, 2 dof); the large heap's agree exactly
    z = math.log(1.0 / 0.5) / math.sqrt(1 / 8 + 1 / 4)
    assert d["elements"] == 1 and d["z"] == {items[0].name: pytest.approx(z)} and d["ratio"][items[0].name] == 2.0
    assert d["chi2"] == pytest.approx(z**2) and not d["excess"]


def test_a_diagnosis_pools_the_seed_scatter_of_the_calibration_not_of_earlier_refits(tmp_path):
    # the store holds a calibration point on seeds 1-2 (angles 20, 21) and an earlier diagnosis's refit
    # point on 2001-2002 (angles 20, 24): pooled below seed 2000 the scatter is the first point's alone,
    # so a diagnosis run again judges by the sigma of its first run
    from demcal.core.result import RunResult
    from demcal.core.spec import run_key
    from demcal.evaluation.scatter import pooled
    study = load(write_study(tmp_path / "two-heaps", TWO_HEAPS))
    items = elements(study)
    for friction, seed, angle in [(0.5, 1, 20.0), (0.5, 2, 21.0), (0.6, 2001, 20.0), (0.6, 2002, 24.0)]:
        spec = study.spec("heap", {"friction_pp": friction}, seed)
        key = run_key({"deck": f"{friction} {seed}"}, "v")
        study.store.prepare(key, spec, "v", {"deck": f"{friction} {seed}"})
        study.store.save(RunResult(key=key, spec=spec, solver_version="v", responses={"angle_of_repose_deg": angle}))
    here = {items[0].name: np.array([20.0, 21.0])}
    assert pooled(study, items, here, below_seed=2000).std[0] == pytest.approx(math.sqrt(0.5))
    assert pooled(study, items, here).std[0] == pytest.approx(math.sqrt((0.5 + 8.0) / 2))
    # a comparison judges by the same sigma: compared again after a diagnosis, its z's stay
    assert comparison_scatter(study, items, here).std[0] == pytest.approx(math.sqrt(0.5))


def test_a_gain_only_the_seed_noise_hides_is_settled_by_more_seeds(tmp_path):
    # a wide seed scatter (3 deg on 1 deg of measurement std): cohesion's refit lowers chi2 from 9.8 to
    # 0.1, past chi2_99(1) but not past 3 sd of the noise of the baseline's mean over three seeds, so it is
    # undecided. On eight seeds the baseline still misses by 7 deg and cohesion still fits: "missing".
    # If the eight seeds show cohesion no better than the baseline, it is not
    from demcal.diagnosis.diagnose import CONFIRM_SEED_BASE, settle, to_settle
    args = ([-7.0, -7.0], {"cohesion": (0.8, [0.2, -0.2])}, {"cohesion": [[1.5, 1.5], [3.0, 3.0], [7.0, 7.0]]})
    seeds = [CONFIRM_SEED_BASE + i for i in range(1, 9)]
    study, sens, cal, hyps, items = _hypotheses(tmp_path / "a", *args, sim_std=3.0)
    before = analyse(study, sens, cal, hyps, items)
    (c,) = before["candidates"]
    assert c["undecided"] and not c["beyond_noise"] and before["verdict_kind"] != "missing", before["verdict"]
    assert to_settle(before) == ["cohesion"]
    # with a candidate beyond noise the question is which, not whether: the ties answer it, unsettled
    assert to_settle({"candidates": [{**c, "effect": "rolling_resistance", "beyond_noise": True, "undecided": False},
                                     c]}) == []
    measured = {e.test: e.measured for e in items}
    off = {t: measured[t] - 7.0 for t in measured}
    on = {"heap": measured["heap"] + 0.6, "heap_big": measured["heap_big"] - 0.6}
    runs = _RunsBy(with_effect=on, without=off)
    settle(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, ["cohesion"], seeds, items)
    assert runs.seeds == seeds and len(runs.points) == 3  # the baseline twice (calibrated, best), cohesion once
    assert [p[0].model.effects for p in runs.points] == [(), (), ("cohesion",)]
    after = analyse(study, sens, cal, hyps, items)
    (c,) = after["candidates"]
    assert c["beyond_noise"] and after["verdict_kind"] == "missing", after["verdict"]
    assert after["baseline"]["rounds"][-2]["at_calibrated_point"] and hyps[1].best.seeds == 8
    study, sens, cal, hyps, items = _hypotheses(tmp_path / "b", *args, sim_std=3.0)
    worse = {t: measured[t] - 6.5 for t in measured}
    settle(_RunsBy(with_effect=worse, without=off), study, {"friction_pp": 0.0}, cal, sens, hyps, ["cohesion"],
           seeds, items)
    after = analyse(study, sens, cal, hyps, items)
    assert not after["candidates"][0]["beyond_noise"] and after["verdict_kind"] != "missing", after["verdict"]


def test_a_parameter_the_baseline_holds_at_a_bound_is_named_with_the_refits_that_free_it(tmp_path):
    # friction ends at the top of its range (coded 1) in the baseline's fit; cohesion's refit fits with it
    # at coded 0.5, rolling resistance's keeps it at the top
    args = ([-6.0, -6.0], {"cohesion": (0.8, [0.3, -0.2])}, {"cohesion": [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]]})
    study, sens, cal, hyps, items = _hypotheses(tmp_path / "a", *args, coded=0.5)
    cal[0] = Unknown("friction_pp", 1.0, -1.0, 1.0, -0.2, factor=Factor("friction_pp", 0.1, 0.9, unit="1"))
    held = Hypothesis("rolling_resistance", hyps[1].probe, [replace(hyps[1].evaluations[0], coded=np.ones(1))])
    d = analyse(study, sens, cal, hyps + [held], items)
    assert d["held_at_bounds"] == {"friction_pp": "high"}
    by = {c["effect"]: c for c in d["candidates"]}
    assert by["cohesion"]["frees"] == ["friction_pp"] and by["rolling_resistance"]["frees"] == []
    assert "holds friction_pp at the high end" in d["verdict"] and "leave it inside: cohesion" in d["verdict"]
    assert "rolling_resistance (chi2" not in d["verdict"]
    # its refitted value (coded 0.5 of 0.1-0.9); a dimensionless one as a bare number, not "0.7 1"
    assert "friction_pp 0.7)" in d["verdict"], d["verdict"]
    # inside its range: nothing is said
    study, sens, cal, hyps, items = _hypotheses(tmp_path / "b", *args, coded=0.5)
    d = analyse(study, sens, cal, hyps, items)
    assert d["held_at_bounds"] == {} and "calibration range" not in d["verdict"]


class _RunsAt(_Runs):
    """Stands in for the evaluator in one logic test: every heap's angle is `angle(magnitude of cohesion)`
    (the same on every seed), whatever the calibrated parameters."""

    def __init__(self, angle):
        super().__init__(None)
        self.angle, self.labels = angle, []

    def run(self, points, seeds, label=""):
        from types import SimpleNamespace

        from demcal.params import PARAMETERS
        self.points += points
        self.labels.append((label, list(seeds)))
        high = PARAMETERS["cohesion_energy_density_J_m3"].default_range[1]
        out = []
        for k, (_, values, tests) in enumerate(points):
            a = values.get("cohesion_energy_density_J_m3", 0.0) / high
            out.append({t: [SimpleNamespace(ok=True, key=f"{t}{s}{len(self.points)}{k}",
                                            responses={"angle_of_repose_deg": self.at(t, a, values)}) for s in seeds]
                        for t in tests})
        return out

    def at(self, test, a, values):
        return self.angle[test](a)


def test_a_confirmation_worse_than_its_refit_beyond_noise_is_not_held():
    from demcal.diagnosis.refit import REFIT_RESOLUTION, held
    tau = np.full(2, 0.1)
    refit = Evaluation(np.zeros(1), np.zeros(1), np.zeros(2), z=np.array([0.3, -0.2]), chi2=0.13)
    assert not held(refit, Evaluation(np.zeros(1), np.zeros(1), np.zeros(2), z=np.array([3.0, 3.0]), chi2=18.0),
                    tau, tau)
    # within chi2_99(1) of the refit, or worse only by the two measurements' seed noise: held
    assert held(refit, Evaluation(np.zeros(1), np.zeros(1), np.zeros(2), z=np.array([2.0, 1.0]),
                                  chi2=0.13 + 0.9 * REFIT_RESOLUTION), tau, tau)
    noisy = np.full(2, 3.0)
    assert held(refit, Evaluation(np.zeros(1), np.zeros(1), np.zeros(2), z=np.array([3.0, 3.0]), chi2=18.0),
                noisy, noisy)
    # a failed confirmation is no luck of the seeds
    assert held(refit, Evaluation(np.zeros(1), np.zeros(1), np.zeros(2), z=np.array([np.nan, 1.0]), chi2=math.inf),
                tau, tau)


def test_a_refit_whose_best_point_did_not_hold_continues_on_the_confirmations_seeds(tmp_path):
    # cohesion's refit met both heaps at magnitude 0.8 on its two seeds; on its own four the heaps stand
    # 13 deg too steep (the effect is four times stronger than its probes said): confirmed, it is worse than
    # the baseline and nothing would be missing. Continued on the confirmation's seeds from the confirmed
    # point, the refit finds the magnitude that fits (0.25) and its new point fits on fresh seeds
    from demcal.diagnosis.diagnose import (CONFIRM_SEED_BASE, RECONFIRM_SEED_BASE, _confirm, continue_unheld)
    args = ([-6.0, -6.0], {"cohesion": (0.8, [0.3, -0.2])}, {"cohesion": [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]]})
    study, sens, cal, hyps, items = _hypotheses(tmp_path / "a", *args)
    measured = {e.test: e.measured for e in items}
    runs = _RunsAt({t: (lambda a, m=measured[t]: m - 6.0 + 24.0 * a) for t in measured})
    confirm = [CONFIRM_SEED_BASE + i for i in range(1, 5)]
    fresh = [RECONFIRM_SEED_BASE + i for i in range(1, 5)]
    _confirm(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, confirm, items)
    confirmed = analyse(study, sens, cal, hyps, items)
    assert confirmed["verdict_kind"] != "missing", confirmed["verdict"]
    assert confirmed["candidates"][0]["chi2_after"] > confirmed["baseline"]["chi2_after"]
    done = len(runs.points)
    assert continue_unheld(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, confirm, fresh, items) == \
        ["baseline", "cohesion"]
    rounds = runs.labels[1:]
    assert all(seeds == confirm for label, seeds in rounds if "round" in label)
    assert rounds[-1] == ("diagnose: the continued refits' best points on seeds of their own", fresh)
    # the baseline had rounds of its own (the same budget), from its confirmed point
    assert any(p[0] is study for p in runs.points[done:])
    best = hyps[1].best
    assert best.confirmed and best.magnitude[0] == pytest.approx(0.25, abs=0.03) and best.chi2 < 1.0
    d = analyse(study, sens, cal, hyps, items)
    assert d["verdict_kind"] == "missing" and d["candidates"][0]["effect"] == "cohesion", d["verdict"]
    assert any(r.get("continued") for r in d["candidates"][0]["rounds"])


class _RunsWith(_RunsAt):
    """Stands in for the evaluator in one logic test: every heap's angle is `angle(magnitude of cohesion,
    friction_pp)` (the same on every seed)."""

    def at(self, test, a, values):
        return self.angle[test](a, values["friction_pp"])


def test_a_continued_refit_follows_the_sensitivities_measured_at_its_confirmed_point(tmp_path):
    # with cohesion on, friction lowers the large heap (without it, friction raises both heaps): the
    # calibrated point's sensitivities send the continued refit the wrong way (chi2 18.7 after it, from
    # 18.7 at the confirmed point), those measured at the confirmed point, cohesion on, find the fit
    from demcal.diagnosis.diagnose import CONFIRM_SEED_BASE, RECONFIRM_SEED_BASE, _confirm, continue_unheld
    from demcal.params import PARAMETERS
    args = ([-6.0, -6.0], {"cohesion": (0.8, [0.3, -0.2])}, {"cohesion": [[2.5, 0.5], [5.0, 1.0], [10.0, 2.0]]})
    study, sens, cal, hyps, items = _hypotheses(tmp_path / "a", *args)
    m = {e.test: e.measured for e in items}
    runs = _RunsWith({"heap": lambda a, x: m["heap"] - 6.0 + 10.0 * a + x,
                      "heap_big": lambda a, x: m["heap_big"] - 6.0 + 2.0 * a + (1.0 - 12.0 * a) * x})
    confirm = [CONFIRM_SEED_BASE + i for i in range(1, 5)]
    _confirm(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, confirm, items)
    done, refit_runs = len(runs.points), hyps[1].runs
    assert continue_unheld(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, confirm,
                           [RECONFIRM_SEED_BASE + i for i in range(1, 5)], items) == ["baseline", "cohesion"]
    label, seeds = runs.labels[1]
    assert label.startswith("diagnose: sensitivities at the confirmed points") and seeds == confirm
    high = PARAMETERS["cohesion_energy_density_J_m3"].default_range[1]
    moved = [v for _, v, _ in runs.points[done:done + 4] if v["friction_pp"] != 0.0]
    assert [v.get("cohesion_energy_density_J_m3", 0.0) for v in moved] == [0.0, pytest.approx(0.8 * high)]
    assert hyps[1].runs - refit_runs >= 2 * len(confirm)  # its perturbed heaps count in its refit's runs
    best = hyps[1].best
    assert best.confirmed and best.coded[0] < -0.1 and best.chi2 < 6.7, best
    d = analyse(study, sens, cal, hyps, items)
    assert d["verdict_kind"] == "missing" and d["candidates"][0]["chi2_after"] < 6.7, d["verdict"]


def test_a_refit_whose_best_point_held_is_not_continued(tmp_path):
    from demcal.diagnosis.diagnose import CONFIRM_SEED_BASE, RECONFIRM_SEED_BASE, _confirm, continue_unheld
    args = ([-6.0, -6.0], {"cohesion": (0.8, [0.3, -0.2])}, {"cohesion": [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]]})
    study, sens, cal, hyps, items = _hypotheses(tmp_path / "a", *args)
    measured = {e.test: e.measured for e in items}
    # on its own seeds the point gives what the refit measured (z 0.3 and -0.2 of sigma sqrt(1.25))
    runs = _RunsAt({"heap": lambda a: measured["heap"] - 6.0 + 6.0 / 0.8 * a + 0.3 * math.sqrt(1.25) * (a > 0),
                    "heap_big": lambda a: measured["heap_big"] - 6.0 + 6.0 / 0.8 * a - 0.2 * math.sqrt(1.25) * (a > 0)})
    confirm = [CONFIRM_SEED_BASE + i for i in range(1, 5)]
    _confirm(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, confirm, items)
    done = len(runs.points)
    assert continue_unheld(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, confirm,
                           [RECONFIRM_SEED_BASE + i for i in range(1, 5)], items) == []
    assert len(runs.points) == done


def test_a_candidate_below_the_baselines_confirmation_is_confirmed_too(tmp_path):
    # the baseline's refit measured chi2 16 (z -2.83, both heaps) on its two seeds, cohesion's 20: cohesion
    # did not beat it and was not confirmed. On its own four seeds the baseline misses by 6 deg (chi2 58):
    # judged against that, cohesion's 20 of two seeds would look like a gain; confirmed, it is as far off
    from demcal.diagnosis.diagnose import CONFIRM_SEED_BASE, _confirm, confirm_rest
    study, sens, cal, hyps, items = _hypotheses(tmp_path / "a", [-6.0, -6.0], {"cohesion": (0.8, [-3.16, -3.16])},
                                                {"cohesion": [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]]},
                                                baseline_refit=[-2.83, -2.83])
    measured = {e.test: e.measured for e in items}
    off = {t: measured[t] - 6.0 for t in measured}
    runs = _RunsBy(with_effect=off, without=off)
    seeds = [CONFIRM_SEED_BASE + i for i in range(1, 5)]
    _confirm(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, seeds, items)
    assert len(runs.points) == 2 and not hyps[1].best.confirmed  # the calibrated point and the baseline's best
    unfair = analyse(study, sens, cal, hyps, items)
    assert unfair["candidates"][0]["chi2_after"] < unfair["baseline"]["chi2_after"]
    assert confirm_rest(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, seeds, items) == ["cohesion"]
    assert runs.seeds == seeds and runs.points[-1][0].model.effects == ("cohesion",)
    assert hyps[1].best.confirmed and hyps[1].best.seeds == 4
    d = analyse(study, sens, cal, hyps, items)
    assert d["candidates"][0]["chi2_after"] == pytest.approx(d["baseline"]["chi2_after"])
    assert not d["candidates"][0]["beyond_noise"] and d["verdict_kind"] != "missing", d["verdict"]
    # nothing left to confirm: no second batch
    assert confirm_rest(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, seeds, items) == []


def test_the_calibrated_points_own_seeds_are_not_the_reference_once_its_confirmation_misses(tmp_path):
    # the calibration chose its point on its seeds: there the heaps miss by 1.5 deg (chi2 3.6); on the
    # confirmation's four they miss by 6 (chi2 58), as the baseline's refit point does, while cohesion's
    # point fits. Judged against the lucky 3.6, cohesion's gain would be within chi2_99(1); against the
    # calibrated point's confirmation it is beyond noise
    from demcal.diagnosis.diagnose import CONFIRM_SEED_BASE, _confirm
    args = ([-1.5, -1.5], {"cohesion": (0.8, [0.3, -0.2])}, {"cohesion": [[1.5, 1.5], [3.0, 3.0], [6.0, 6.0]]})
    study, sens, cal, hyps, items = _hypotheses(tmp_path / "a", *args, baseline_refit=[-1.0, -1.0])
    before = analyse(study, sens, cal, hyps, items)
    assert not before["candidates"][0]["beyond_noise"], before["verdict"]
    measured = {e.test: e.measured for e in items}
    runs = _RunsBy(with_effect={t: measured[t] + 0.2 for t in measured}, without={t: measured[t] - 6.0 for t in measured})
    _confirm(runs, study, {"friction_pp": 0.0}, cal, sens, hyps, [CONFIRM_SEED_BASE + i for i in range(1, 5)], items)
    d = analyse(study, sens, cal, hyps, items)
    assert d["baseline"]["chi2_best"] == pytest.approx(2 * (6.0 / math.sqrt(1.25)) ** 2)
    assert d["candidates"][0]["beyond_noise"] and d["verdict_kind"] == "missing", d["verdict"]
