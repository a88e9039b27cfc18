"""Experimental designs in coded (-1..+1) and actual units.

Two-level full and fractional factorials, Plackett-Burman with dummy columns and centre points,
Box-Behnken, central composite (face-centred, inscribed, circumscribed; alpha stated), Latin
hypercube and Sobol. pyDOE3 and scipy.stats.qmc build the matrices; their asserts become
DesignError with a message saying what is allowed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..evaluation.factors import DesignError, Factor


@dataclass
class Design:
    kind: str
    factors: list[Factor]
    coded: pd.DataFrame  # one column per factor (and dummy columns d1.. for Plackett-Burman)
    dummies: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def actual(self) -> pd.DataFrame:
        return pd.DataFrame({f.name: f.to_actual(self.coded[f.name]) for f in self.factors}, index=self.coded.index)

    def table(self) -> pd.DataFrame:
        """Run order, coded and actual columns side by side."""
        coded = self.coded.add_suffix("_coded")
        out = pd.concat([self.coded.index.to_frame(name="std_order").reset_index(drop=True),
                         coded.reset_index(drop=True), self.actual.reset_index(drop=True)], axis=1)
        out.insert(0, "run", np.arange(1, len(out) + 1))
        return out

    def randomised(self, seed: int) -> "Design":
        order = np.random.default_rng(seed).permutation(len(self.coded))
        return Design(self.kind, self.factors, self.coded.iloc[order], self.dummies,
                      self.notes + [f"run order randomised with seed {seed}"])


def _frame(matrix: np.ndarray, names: list[str]) -> pd.DataFrame:
    frame = pd.DataFrame(np.asarray(matrix, dtype=float), columns=names)
    frame.index = pd.RangeIndex(1, len(frame) + 1, name="std_order")
    return frame + 0.0  # no negative zeros


def _centre_rows(k: int, centre: int) -> np.ndarray:
    return np.zeros((centre, k))


def full_factorial(factors: list[Factor], centre: int = 0) -> Design:
    from pyDOE3 import ff2n
    k = len(factors)
    if not 1 <= k <= 12:
        raise DesignError(f"full factorial: 1 to 12 factors (2^k runs), got {k}")
    matrix = np.vstack([ff2n(k), _centre_rows(k, centre)])
    return Design("full_factorial", factors, _frame(matrix, [f.name for f in factors]),
                  notes=[f"2^{k} = {2**k} runs + {centre} centre"])


def fractional_factorial(factors: list[Factor], generators: str, centre: int = 0) -> Design:
    """generators: pyDOE3 notation, one word per factor, e.g. 'a b c ab' for 2^(4-1) with D = AB."""
    from pyDOE3 import fracfact
    words = generators.split()
    if len(words) != len(factors):
        raise DesignError(f"fractional factorial: {len(factors)} factors need {len(factors)} generator words, "
                          f"got '{generators}'")
    try:
        matrix = fracfact(generators)
    except (AssertionError, ValueError, IndexError) as exc:
        raise DesignError(f"fractional factorial: bad generators '{generators}' ({exc})") from None
    matrix = np.vstack([matrix, _centre_rows(len(factors), centre)])
    return Design("fractional_factorial", factors, _frame(matrix, [f.name for f in factors]),
                  notes=[f"generators {generators}"])


def plackett_burman(factors: list[Factor], runs: int | None = None, centre: int = 0) -> Design:
    """N runs (a multiple of 4, default the smallest that fits); unused columns are dummy factors."""
    from pyDOE3 import pbdesign
    k = len(factors)
    n = runs or 4 * (k // 4 + 1)
    if n % 4 or n <= k:
        raise DesignError(f"Plackett-Burman: runs must be a multiple of 4 greater than the {k} factors, got {n}")
    matrix = pbdesign(n - 1)
    if matrix.shape[0] != n:
        raise DesignError(f"Plackett-Burman: no {n}-run design available (pyDOE3 gives {matrix.shape[0]})")
    matrix = matrix[:, _spread_columns(matrix, k)]
    dummies = [f"dummy{i}" for i in range(1, n - k)]
    coded = _frame(np.vstack([matrix, _centre_rows(n - 1, centre)]), [f.name for f in factors] + dummies)
    return Design("plackett_burman", factors, coded, dummies,
                  notes=[f"{n} runs, {k} factors + {len(dummies)} dummy columns, {centre} centre point(s)"])


def _spread_columns(matrix: np.ndarray, k: int) -> list[int]:
    """Column order that gives the k real factors as many distinct settings as possible.

    In Hadamard-based designs (N = 8, 16, ...) one column can be the product of two others; taking
    such a triple for real factors would repeat runs (PB-8's first three columns are a half fraction
    run twice). The rest become dummy columns, as the papers use them.
    """
    chosen: list[int] = []
    rest = list(range(matrix.shape[1]))
    for _ in range(k):
        best = max(rest, key=lambda c: (len({tuple(r) for r in matrix[:, chosen + [c]]}), -c))
        chosen.append(best)
        rest.remove(best)
    return chosen + rest


def box_behnken(factors: list[Factor], centre: int = 3) -> Design:
    from pyDOE3 import bbdesign
    k = len(factors)
    if not 3 <= k <= 7:
        raise DesignError(f"Box-Behnken: 3 to 7 factors, got {k}")
    matrix = bbdesign(k, center=centre)
    return Design("box_behnken", factors, _frame(matrix, [f.name for f in factors]),
                  notes=[f"{len(matrix)} runs including {centre} centre points"])


CCD_FACES = {"face_centred": "ccf", "inscribed": "cci", "circumscribed": "ccc"}


def central_composite(factors: list[Factor], face: str = "face_centred", centre: int = 3,
                      alpha: str = "rotatable") -> Design:
    """face: face_centred (alpha = 1), inscribed or circumscribed (alpha: rotatable or orthogonal)."""
    from pyDOE3 import ccdesign
    k = len(factors)
    if face not in CCD_FACES:
        raise DesignError(f"central composite: face must be one of {', '.join(CCD_FACES)}, got '{face}'")
    if not 2 <= k <= 8:
        raise DesignError(f"central composite: 2 to 8 factors, got {k}")
    if alpha not in ("rotatable", "orthogonal"):
        raise DesignError(f"central composite: alpha must be rotatable or orthogonal, got '{alpha}'")
    matrix = ccdesign(k, center=(0, centre), alpha=alpha, face=CCD_FACES[face])
    a = float(np.abs(matrix).max())
    if face == "inscribed":
        note = f"inscribed: axial points at ±1, factorial points at ±{np.abs(matrix[0]).max():.4g}"
    elif face == "face_centred":
        note = "face-centred: alpha = 1"
    else:
        note = f"circumscribed ({alpha}): alpha = {a:.4g} (axial points outside the ±1 box)"
    return Design(f"central_composite_{face}", factors, _frame(matrix, [f.name for f in factors]),
                  notes=[f"{len(matrix)} runs including {centre} centre points", note])


def latin_hypercube(factors: list[Factor], runs: int, seed: int = 1) -> Design:
    from scipy.stats import qmc
    if runs < 2:
        raise DesignError(f"Latin hypercube: at least 2 runs, got {runs}")
    sample = qmc.LatinHypercube(d=len(factors), seed=seed).random(runs)
    return Design("latin_hypercube", factors, _frame(2 * sample - 1, [f.name for f in factors]),
                  notes=[f"{runs} runs, seed {seed}"])


def sobol(factors: list[Factor], runs: int, seed: int = 1) -> Design:
    from scipy.stats import qmc
    if runs < 2 or runs & (runs - 1):
        raise DesignError(f"Sobol: runs must be a power of 2 (balance), got {runs}")
    sample = qmc.Sobol(d=len(factors), scramble=True, seed=seed).random(runs)
    return Design("sobol", factors, _frame(2 * sample - 1, [f.name for f in factors]),
                  notes=[f"{runs} runs, scrambled, seed {seed}"])


def build(kind: str, factors: list[Factor], *, runs: int | None = None, centre: int | None = None,
          generators: str = "", face: str = "face_centred", alpha: str = "rotatable", seed: int = 1) -> Design:
    """One entry point for every kind, with each kind's usual defaults (centre: 0 for two-level
    designs, 3 for response-surface designs; space-filling designs need runs)."""
    if kind not in KINDS:
        raise DesignError(f"unknown design '{kind}' (allowed: {', '.join(KINDS)})")
    if kind in ("latin_hypercube", "sobol"):
        if not runs:
            raise DesignError(f"{kind} needs a number of runs")
        return KINDS[kind](factors, runs, seed)
    two_level = centre or 0
    response_surface = 3 if centre is None else centre
    if kind == "plackett_burman":
        return plackett_burman(factors, runs, two_level)
    if kind == "full_factorial":
        return full_factorial(factors, two_level)
    if kind == "fractional_factorial":
        return fractional_factorial(factors, generators, two_level)
    if kind == "box_behnken":
        return box_behnken(factors, response_surface)
    return central_composite(factors, face, response_surface, alpha)


KINDS = {
    "full_factorial": full_factorial, "fractional_factorial": fractional_factorial,
    "plackett_burman": plackett_burman, "box_behnken": box_behnken,
    "central_composite": central_composite, "latin_hypercube": latin_hypercube, "sobol": sobol,
}
