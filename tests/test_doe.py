"""Designs and ANOVA: design properties, and the published tables reproduced through `doe analyze`."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from demcal.calibrate import ascent, designs
from demcal.calibrate.anova import reduce
from demcal.calibrate.solve import solve

from conftest import demcal

REFERENCE = Path(__file__).parent / "golden"  # the two published tables, as the example studies hold them


def factors(k, log=False):
    return [designs.Factor(f"x{i}", 1.0, 3.0, log) for i in range(1, k + 1)]


@pytest.mark.parametrize("runs", [8, 12, 16, 20, 24])
def test_plackett_burman_orthogonal_balanced_with_dummies(runs):
    d = designs.plackett_burman(factors(5), runs, centre=1)
    m = d.coded.to_numpy()[:-1]  # without the centre point
    assert m.shape == (runs, runs - 1)
    assert np.allclose(m.T @ m, runs * np.eye(runs - 1))  # orthogonal
    assert np.allclose(m.sum(axis=0), 0)  # balanced
    assert len(d.dummies) == runs - 1 - 5 and np.all(d.coded.to_numpy()[-1] == 0)
    # the real factors get all distinct settings the design allows (no repeated half fraction)
    assert len(d.coded.iloc[:-1, :5].drop_duplicates()) >= runs - 2


def test_wine_lees_pb_shape():
    d = designs.plackett_burman(factors(7), 12)  # 7 real + 4 dummy in 12 runs, as the paper
    assert d.coded.shape == (12, 11) and len(d.dummies) == 4


def test_plackett_burman_refuses_bad_run_counts():
    with pytest.raises(designs.DesignError, match="multiple of 4"):
        designs.plackett_burman(factors(5), 10)
    with pytest.raises(designs.DesignError, match="greater than"):
        designs.plackett_burman(factors(8), 8)


@pytest.mark.parametrize("k,edge_runs", [(3, 12), (4, 24), (5, 40), (6, 60), (7, 84)])
def test_box_behnken_run_counts(k, edge_runs):
    # Box & Behnken (1960): 12, 24, 40 edge-midpoint runs for 3, 4, 5 factors (+ centre points).
    # For 6 and 7 factors the literature tabulates 48 and 56 runs from incomplete blocks; pyDOE3
    # builds the all-pairs variant (60, 84), which is what demcal runs (README says so).
    d = designs.box_behnken(factors(k), centre=3)
    assert len(d.coded) == edge_runs + 3
    assert set(np.unique(d.coded.to_numpy())) == {-1.0, 0.0, 1.0}


@pytest.mark.parametrize("face,alpha_max", [("face_centred", 1.0), ("circumscribed", 2 ** (4 / 4)),
                                             ("inscribed", 1.0)])
def test_central_composite(face, alpha_max):
    d = designs.central_composite(factors(4), face, centre=3)
    assert len(d.coded) == 16 + 8 + 3  # the Caragana paper's 27-run CCD for 4 factors
    assert np.abs(d.coded.to_numpy()).max() == pytest.approx(alpha_max)


def test_coded_actual_round_trip_linear_and_log():
    lin, log = designs.Factor("a", 0.2, 0.8), designs.Factor("k", 1e9, 1e11, log=True)
    x = np.array([-1, -0.5, 0, 0.3, 1])
    assert np.allclose(lin.to_coded(lin.to_actual(x)), x)
    assert np.allclose(log.to_coded(log.to_actual(x)), x)
    assert log.to_actual(0) == pytest.approx(1e10)  # the centre of a log range is geometric
    d = designs.full_factorial([lin, log], centre=1)
    assert set(d.actual["k"].round(-6)) == {1e9, 1e10, 1e11}


def test_space_filling():
    lhs = designs.latin_hypercube(factors(3), 10, seed=2)
    for col in lhs.coded:
        bins = np.floor((lhs.coded[col] + 1) / 2 * 10).astype(int)
        assert sorted(bins) == list(range(10))  # one point per stratum
    assert len(designs.sobol(factors(3), 16).coded) == 16
    with pytest.raises(designs.DesignError):
        designs.sobol(factors(3), 10)


def test_randomised_order_is_seeded():
    d = designs.box_behnken(factors(3))
    a, b = d.randomised(5).coded.index.tolist(), d.randomised(5).coded.index.tolist()
    assert a == b and a != d.coded.index.tolist()


def _analyze_cli(*args):
    result = demcal("doe", "analyze", *args, "--json", check=True)
    return json.loads(result.stdout)


def test_shell_pb_anova_exact():
    out = _analyze_cli(str(REFERENCE / "shell_bending_pb.csv"), "--response", "F_max",
                       "--factors", "X1,X2,X3,X4,X5", "--model", "linear")
    terms = {t["term"]: t for t in out["terms"]}
    assert round(out["model"]["ss"], 2) == 1014.33 and out["model"]["df"] == 5
    assert round(out["model"]["f"], 2) == 41.50 and round(out["model"]["p"], 4) == 0.0001
    for name, ss, f, p in [("X1", 616.33, 126.07, None), ("X2", 363.00, 74.25, 0.0001), ("X3", 21.33, 4.36, 0.0817),
                           ("X4", 5.33, 1.09, 0.3365), ("X5", 8.33, 1.70, 0.2395)]:
        assert round(terms[name]["ss"], 2) == ss and terms[name]["df"] == 1
        assert round(terms[name]["f"], 2) == f
        if p is not None:
            assert round(terms[name]["p"], 4) == p
    assert terms["X1"]["p"] < 1e-4
    assert round(out["residual"]["ss"], 2) == 29.33 and out["residual"]["df"] == 6
    assert round(out["total"]["ss"], 2) == 1043.67
    assert out["ranking"][:2] == ["X1", "X2"] and out["effects"]["X1"] > 0 and out["effects"]["X2"] > 0
    assert out["lack_of_fit"] is None and any("no replicated" in n for n in out["notes"])
    assert out["coefficients_actual"] is not None


def test_wine_lees_bbd_anova_exact():
    out = _analyze_cli(str(REFERENCE / "wine_lees_bbd.csv"), "--response", "repose_angle",
                       "--factors", "X0,X1,X4", "--coded", "--model", "quadratic")
    assert round(out["r2"], 4) == 0.9599 and round(out["r2_adj"], 4) == 0.8878
    assert round(out["cv_percent"], 2) == 1.41 and round(out["residual"]["ss"], 4) == 0.6716
    assert out["residual"]["df"] == 5
    terms = {t["term"]: t for t in out["terms"]}
    for name, printed in [("X1", "13.442"), ("X4", "0.7688"), ("X0", "0.6105"), ("X0^2", "0.6207"),
                          ("X0*X4", "0.2550"), ("X1^2", "0.2039"), ("X0*X1", "0.0784"), ("X1*X4", "0.0380"),
                          ("X4^2", "0.0102")]:
        digits = len(printed.split(".")[1])  # to the printed digits
        assert f"{terms[name]['ss']:.{digits}f}" == printed, name
    assert round(terms["X1"]["f"], 1) == 100.1 and round(terms["X1"]["p"], 4) == 0.0002
    assert round(terms["X4"]["f"], 2) == 5.72 and round(terms["X4"]["p"], 3) == 0.062
    assert round(terms["X0"]["f"], 2) == 4.55 and round(terms["X0"]["p"], 3) == 0.086
    coefs = out["coefficients_coded"]
    expected = {"intercept": 25.84, "X0": 0.27625, "X1": -1.29625, "X4": -0.31, "X0*X1": -0.14, "X0*X4": -0.2525,
                "X1*X4": 0.0975, "X0^2": 0.41, "X1^2": -0.235, "X4^2": 0.0525}
    for name, value in expected.items():
        assert coefs[name] == pytest.approx(value, abs=1e-9), name
    # identical centre runs: pure error zero, lack-of-fit F undefined and said so (not inf/NaN)
    assert out["pure_error"]["ss"] == 0 and out["pure_error"]["df"] == 2
    assert out["lack_of_fit"]["f"] is None and "pure error is zero" in out["lack_of_fit"]["note"]
    assert "Infinity" not in json.dumps(out) and "NaN" not in json.dumps(out)


def test_backward_elimination_keeps_hierarchy_and_shows_steps():
    data = pd.read_csv(REFERENCE / "wine_lees_bbd.csv", comment="#")
    result = reduce(data, "repose_angle", ["X0", "X1", "X4"], "quadratic", alpha=0.1)
    removed = [s["removed"] for s in result.steps]
    assert removed[0] == "X4^2" and len(removed) >= 2
    kept = [t["term"] for t in result.table]
    assert "X0^2" in kept and "X0" in kept  # X0 stays while X0^2 does
    for s in result.steps:
        assert s["p"] > 0.1


def test_doe_design_cli_writes_coded_and_actual(tmp_path):
    out = tmp_path / "d.csv"
    result = demcal("doe", "design", "plackett_burman", "--factors", "mu:0.2:0.8,kn:1e9:1e11:log", "--runs", "12",
                    "--centre", "1", "--out", str(out), check=True)
    assert "log-scaled: kn" in result.stdout
    table = pd.read_csv(out)
    assert len(table) == 13 and {"mu_coded", "kn_coded", "mu", "kn"} <= set(table.columns)
    assert sorted(table["kn"].round(-6).unique()) == [1e9, 1e10, 1e11]
    bad = demcal("doe", "design", "plackett_burman", "--factors", "mu:0.8:0.2")
    assert bad.returncode == 2 and "must be below high" in bad.stderr


def test_solve_reports_the_solution_set_and_nearest_centre():
    # y = x0 + x1 meets 0.5 on a whole line: many solutions; the chosen one is nearest the centre
    solution = solve([lambda x: 1.0 + x[0] + x[1]], [1.5], dim=2)
    assert solution.met and len(solution.solutions) > 5
    assert solution.chosen == pytest.approx([0.25, 0.25], abs=1e-4)
    unreachable = solve([lambda x: 1.0 + 0.1 * x[0]], [5.0], dim=1)
    assert not unreachable.met and unreachable.notes


def test_the_bracket_past_the_paths_end_halves_its_step_until_the_point_is_admissible():
    step = np.array([-1.0, 0.5])  # coded: restitution down by 0.2 per step (centre 0.6), the other up
    path = [k * step for k in range(3)]  # steps 0, 1, 2: restitution 0.6, 0.4, 0.2
    restitution = lambda x: 0.6 + 0.2 * x[0]  # noqa: E731
    admissible = lambda x: restitution(x) > 0.0  # noqa: E731  restitution's bounds are (0, 1]
    lo, hi, before, after = ascent.bracket(path, 2, step, admissible)
    assert (before, after) == (1.0, 0.5)  # a whole step past step 2 is restitution 0: half a step is 0.1
    assert restitution(lo) == pytest.approx(0.1) and restitution(hi) == pytest.approx(0.4)
    lo, hi, before, after = ascent.bracket(path, 1, step, admissible)  # inside the path: its neighbours
    assert (before, after) == (1.0, 1.0) and restitution(lo) == pytest.approx(0.2)
    lo, hi, *_ = ascent.bracket(path, 2, step)  # with no bounds the step is whole, as before
    assert restitution(lo) == pytest.approx(0.0)
