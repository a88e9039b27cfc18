"""The laboratory's replicate scatter against the model's seed scatter, reported beside the verdict.

Effects that make a material heterogeneous (bond strengths that scatter, a spread of sizes) change how
much one specimen differs from the next, and a calibration that fits the means can leave a laboratory
whose replicates scatter several times more than the model's seeds: every mean then lies "within noise".
The comparison is one-sided (evaluation/scatter.py `excess_spread`: a model that scatters more is not
penalised, a laboratory may discard odd specimens), and the excess is beyond noise when the sum of the
squared z exceeds the 99 % point of chi-square with as many degrees of freedom as elements compared.

It is shown, not used to judge. The model's scatter here is its seed scatter pooled over the store's
points of a similar level (as every z of the diagnosis uses it), an estimate across the parameters, not
at the calibrated point, and at one point it depends on the calibrated parameters as much as on an
effect. Judging the candidates by the scatter of their probes (six seeds each at the calibrated point)
named bond moments, with confidence, on the cemented material whose hidden effect was a strength scatter.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2 as chi2_dist

from ..evaluation.elements import Element
from ..evaluation.scatter import excess_spread

SPREAD_QUANTILE = 0.99


def replicate_scatter(items: list[Element], model_std: np.ndarray, model_dof: np.ndarray) -> dict:
    """Per element, the laboratory's std over the model's (the seed scatter pooled over the store, with its
    degrees of freedom) and the one-sided z; their sum against the 99 % bar, as plain data."""
    z = excess_spread(items, model_std, model_dof)
    compared = np.isfinite(z)
    n = int(compared.sum())
    chi2 = float(np.sum(z[compared] ** 2))
    bar = float(chi2_dist.ppf(SPREAD_QUANTILE, n)) if n else None
    return {"excess": bool(bar is not None and chi2 > bar), "chi2": chi2, "bar": bar, "elements": n,
            "z": {e.name: float(v) for e, v in zip(items, z) if math.isfinite(v)},
            "ratio": {e.name: e.measured_std / float(s) for e, s, v in zip(items, model_std, z) if math.isfinite(v)}}
