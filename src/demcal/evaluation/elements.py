"""What the model is compared on: elements.

An *element* is one number the model must reproduce: a scalar measurement, or the mean of a measured
curve over one of its regions (elastic, pre-peak, peak, post-peak; or x bins for a curve without a
peak). Curves enter the diagnosis region by region so that a 200-point curve does not outweigh a
single measured peak force, and so that the report can say *where* along the curve the model departs.

Uncertainties: a scalar's `std` is the scatter of the laboratory replicates; a curve's `std` (its y
unit) when given, else 5 % of its peak (stated in the output). The simulation's scatter is the
standard deviation of the replicate seeds. Both enter z = residual / sqrt(std_meas^2 + std_sim^2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.curve import Curve
from ..geometries import GEOMETRIES
from ..responses.curves import regions
from ..study import CurveMeasurement, ScalarMeasurement, Study


@dataclass(frozen=True)
class Element:
    test: str
    observable: str
    measured: float
    measured_std: float
    unit: str
    region: str = ""  # "" for a scalar
    x: tuple[float, ...] = ()  # the measured abscissae of the region (curves)
    std_assumed: bool = False  # a curve without a stated std
    replicates: int = 0  # the laboratory's specimens behind a scalar's value and std (0: not stated, a curve)

    @property
    def name(self) -> str:
        return f"{self.test}.{self.observable}" + (f"[{self.region}]" if self.region else "")

    def simulated(self, responses: dict) -> float:
        """This element's value in one run's responses (NaN when the run does not give it)."""
        value = responses.get(self.observable)
        if value is None:
            return math.nan
        if not self.region:
            return float(value) if not isinstance(value, Curve) else math.nan
        sx, sy = value.arrays()
        order = np.argsort(sx)
        sx, sy = sx[order], sy[order]
        inside = [v for v in self.x if sx[0] <= v <= sx[-1]]
        if not inside:  # the simulated curve stopped before this region
            return math.nan
        return float(np.mean(np.interp(inside, sx, sy)))


def elements(study: Study, names: list[tuple[str, str]] | None = None) -> list[Element]:
    """Every measurement of the study (or the listed (test, observable) pairs) as elements."""
    out = []
    for test in study.tests.values():
        units = {o.name: o.unit for o in GEOMETRIES[test.geometry].observables}
        for observable, m in test.measurements.items():
            if names is not None and (test.name, observable) not in names:
                continue
            if isinstance(m, ScalarMeasurement):
                out.append(Element(test.name, observable, m.value, m.std, units[observable], replicates=m.n))
            elif isinstance(m, CurveMeasurement):
                x, y = np.asarray(m.x_values), np.asarray(m.y_values)
                for region, idx in regions(x, y):
                    out.append(Element(test.name, observable, float(np.mean(y[idx])), m.y_std(), units[observable],
                                       region=region, x=tuple(float(v) for v in x[idx]),
                                       std_assumed=m.std is None))
    return out
