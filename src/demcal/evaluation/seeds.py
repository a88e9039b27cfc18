"""The seeds of verification, comparison and diagnosis (calibration uses 1, 2, ...: fresh seeds test it)."""
from __future__ import annotations

COMPARE_SEED_BASE = 1000  # the seeds of verification, comparison and diagnosis: 1001, 1002, ...
# a diagnosis's refits and confirmations: seeds 2001 and up. Comparisons and diagnoses pool the seed scatter
# over the runs below it only (the calibration's and the comparisons'), so a σ does not shift with every
# diagnosis the store has seen
REFIT_SEED_BASE = 2000


def comparison_seeds(replicates: int) -> list[int]:
    return [COMPARE_SEED_BASE + i for i in range(1, replicates + 1)]
