"""The DoE chain's response-surface rounds: which box follows a round (the decision alone; the rounds
on real solver runs are in the peer benchmark and test_calibrate_real)."""
from __future__ import annotations

from types import SimpleNamespace as NS

import pytest

from demcal.calibrate import designs
from demcal.calibrate.workflow import Calibration

BOX = [designs.Factor("a", 0.2, 0.4), designs.Factor("b", 1e3, 1e5, log=True)]
HULL = {"a": (0.0, 1.0), "b": (1e2, 1e6)}


def chain(std: float = 0.1) -> Calibration:
    # the decision reads only the measurements' std: no study, no solver
    c = object.__new__(Calibration)
    c.measured = [NS(std=std)]
    return c


def fit(lack_ms: float | None, pure_ms: float | None = None, p: float | None = None, residual_ms: float = 0.0):
    lack = None if lack_ms is None else {"ms": lack_ms, "p": p}
    pure = None if pure_ms is None else {"ms": pure_ms}
    return NS(lack_of_fit=lack, pure_error=pure, residual={"ms": residual_ms})


def decide(coded, met=True, fits=None, std=0.1, hull=HULL):
    surface = {"met": met, "fits": {"t.y": fits or fit(0.0, 0.0, p=0.9)}}
    return chain(std)._next_box(BOX, coded, surface, hull, alpha=0.05)


def ends(box):
    return {f.name: (round(f.low, 6), round(f.high, 6)) for f in box}


def test_an_answer_inside_a_precise_box_stands():
    why, box = decide({"a": 0.3, "b": -0.2})
    assert box is None and why.startswith("stopped")


def test_an_answer_on_the_edge_moves_the_box_ahead_and_widens_it_there():
    why, box = decide({"a": 1.0, "b": 0.0}, met=False)
    assert why.startswith("moved") and "a" in why
    got = ends(box)
    assert got["a"] == pytest.approx((0.3, 0.7))  # from the answer back one half-width, ahead three
    assert got["b"] == pytest.approx((1e3, 1e5))  # not on an edge: same decades, same centre
    why, box = decide({"a": -1.0, "b": 0.4}, met=False)
    assert ends(box)["a"] == pytest.approx((0.0, 0.4))  # ahead is down, to -0.1: slid back inside, as wide
    assert ends(box)["b"] == pytest.approx((1e3 * 10**0.4, 1e5 * 10**0.4))


def test_the_box_slides_back_inside_the_study_range_and_an_answer_on_that_limit_stops():
    why, box = decide({"a": 0.0, "b": 1.0}, hull={"a": (0.0, 1.0), "b": (1e2, 3e5)})
    assert why.startswith("moved")
    assert ends(box)["b"] == pytest.approx((1e2, 3e5))  # four decades ahead, more than the range holds
    why, box = decide({"a": 1.0, "b": 0.0}, met=False, hull={"a": (0.2, 0.4), "b": (1e2, 1e6)})
    assert box is None and "range limit in a" in why


def test_an_unmet_target_from_inside_the_box_grows_it():
    why, box = decide({"a": 0.0, "b": 0.0}, met=False)
    assert why.startswith("grown")
    assert ends(box)["a"] == pytest.approx((0.1, 0.5))
    assert ends(box)["b"] == pytest.approx((1e2, 1e6))


def test_a_surface_less_precise_than_the_measurement_shrinks_the_box():
    # significant lack of fit with a model error (sqrt(0.05 - 0.01) = 0.2) above the measured std 0.1
    why, box = decide({"a": 0.0, "b": 0.0}, fits=fit(0.05, 0.01, p=0.001))
    assert why.startswith("shrunk")
    assert ends(box)["a"] == pytest.approx((0.25, 0.35))
    # the same lack of fit, not significant: the scatter of the runs explains it, the answer stands
    assert decide({"a": 0.0, "b": 0.0}, fits=fit(0.05, 0.01, p=0.5))[1] is None
    # significant, but the model error is below the measured std
    assert decide({"a": 0.0, "b": 0.0}, fits=fit(0.005, 0.001, p=0.001))[1] is None
    # deterministic runs (no pure error): the residual itself is the model error
    assert decide({"a": 0.0, "b": 0.0}, fits=fit(None, residual_ms=0.04))[0].startswith("shrunk")


def test_a_sliver_of_a_box_moves_on_as_a_quarter_of_the_range_but_shrinks_as_itself():
    sliver = [designs.Factor("a", 0.49, 0.5), designs.Factor("b", 1e3, 1e5, log=True)]
    surface = {"met": False, "fits": {"t.y": fit(0.0, 0.0, p=0.9)}}
    why, box = chain()._next_box(sliver, {"a": 1.0, "b": 0.0}, surface, HULL, alpha=0.05)
    assert why.startswith("moved")
    assert ends(box)["a"] == pytest.approx((0.38, 0.63))  # around (0.495 + 0.515) / 2, a quarter of 0..1
    surface = {"met": True, "fits": {"t.y": fit(0.05, 0.01, p=0.001)}}
    why, box = chain()._next_box(sliver, {"a": 0.0, "b": 0.0}, surface, HULL, alpha=0.05)
    assert why.startswith("shrunk") and ends(box)["a"] == pytest.approx((0.4925, 0.4975))
