"""The calibration engines, one per method entry of study/methods.py (`[calibration] method = ...`)."""
from __future__ import annotations

from .least_squares import LeastSquaresCalibration
from .method import CalibrationMethod
from .optuna_search import OptunaCalibration
from .surrogate import SurrogateCalibration
from .workflow import Calibration

ENGINES: dict[str, type[CalibrationMethod]] = {
    cls.settings.name: cls for cls in (Calibration, LeastSquaresCalibration, OptunaCalibration, SurrogateCalibration)}
