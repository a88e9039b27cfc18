"""Synthetic measurements with a known answer: the real solver at a hidden parameter point (and a
hidden set of effects), averaged over replicate seeds unlike any the calibration uses, plus Gaussian
measurement noise. Used by the hidden-effect tests and the diagnosis example study."""
from __future__ import annotations

import numpy as np

from ..evaluation.evaluator import Evaluator
from ..study import Study

SYNTHETIC_SEED_BASE = 500  # seeds 501, 502, ...: never the calibration's (1..) or comparison's (1001..)


def specimens(study: Study, values: dict[str, float], observables: list[tuple[str, str]], replicates: int = 3,
              workers: int | None = None, quiet: bool = True) -> dict[tuple[str, str], np.ndarray]:
    """(test, observable) -> its value on each successful seed of `replicates` (501, 502, ...): the
    specimens a laboratory would measure. At least one per observable, else RuntimeError."""
    seeds = [SYNTHETIC_SEED_BASE + i for i in range(1, replicates + 1)]
    tests = sorted({t for t, _ in observables})
    (runs,) = Evaluator(workers, quiet).run([(study, values, tests)], seeds, label="measurements")
    out = {}
    for test, observable in observables:
        got = [r.responses[observable] for r in runs[test] if r.ok]
        if not got:
            raise RuntimeError(f"no successful run of {test} to measure {observable}: {runs[test][0].failure}")
        out[(test, observable)] = np.array(got, dtype=float)
    return out


def synthetic_measurements(study: Study, values: dict[str, float], stds: dict[tuple[str, str], float],
                           replicates: int = 3, noise_seed: int = 0, workers: int | None = None,
                           quiet: bool = True) -> dict[tuple[str, str], float]:
    """(test, observable) -> mean over `replicates` seeds + N(0, std) noise (numpy generator `noise_seed`)."""
    measured = specimens(study, values, list(stds), replicates, workers, quiet)
    rng = np.random.default_rng(noise_seed)
    return {key: float(np.mean(measured[key]) + rng.normal(0.0, std)) for key, std in stds.items()}
