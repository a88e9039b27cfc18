"""Write the stand-in deviator curve (measured_deviator_curve.csv) the cemented-sand study fits.

The thesis publishes only the failure stress at 1 MPa confining (2975.2 kPa, so q_peak = 1975.2 kPa);
the measured curve is a figure, not a table. The study's curve is therefore a STAND-IN with that
published peak and an ASSUMED shape: q = q_peak (2x - x^2), x = strain / strain_at_peak, up to the
peak at an assumed 2 % axial strain, then a straight fall to 80 % of the peak at 5 % strain (a
cemented sand softening after its bonds break). Only the peak is evidence; the shape is not.

    python make_curve.py        (writes quick/ and full/ measured_deviator_curve.csv)
"""
from pathlib import Path

import numpy as np

Q_PEAK_KPA = 2975.2 - 1000.0  # failure stress minus the confining pressure
STRAIN_AT_PEAK = 0.02  # assumed
SOFT_END_STRAIN, SOFT_END_FRACTION = 0.05, 0.8  # assumed


def deviator(strain: np.ndarray) -> np.ndarray:
    x = strain / STRAIN_AT_PEAK
    rising = Q_PEAK_KPA * (2 * x - x**2)
    falling = Q_PEAK_KPA * (1 - (1 - SOFT_END_FRACTION) * (strain - STRAIN_AT_PEAK) / (SOFT_END_STRAIN - STRAIN_AT_PEAK))
    return np.where(strain <= STRAIN_AT_PEAK, rising, falling)


if __name__ == "__main__":
    strain = np.round(np.linspace(0.0, SOFT_END_STRAIN, 26), 4)
    here = Path(__file__).parent
    for mode in ("quick", "full"):
        lines = ["axial_strain,deviator_kPa"] + [f"{e:.4f},{q:.1f}" for e, q in zip(strain, deviator(strain))]
        (here / mode / "measured_deviator_curve.csv").write_text("\n".join(lines) + "\n")
