"""The calibration engines, one per method entry of study/methods.py (`[calibration] method = ...`), and the
one way to run them."""
from __future__ import annotations

import time

from ..core.fileio import remove_older
from ..study import Study
from .least_squares import LeastSquaresCalibration
from .method import CalibrationMethod
from .optuna_search import OptunaCalibration
from .surrogate import SurrogateCalibration
from .workflow import Calibration

ENGINES: dict[str, type[CalibrationMethod]] = {
    cls.settings.name: cls for cls in (Calibration, LeastSquaresCalibration, OptunaCalibration, SurrogateCalibration)}
# what the methods write to calibration/ (core/tables.py's tables, summaries, the chain's rounds), and what
# any of them keeps from one calibration to the next (an Optuna storage, a snapshot); anything else there
# (a user's file, an Optuna journal placed there) is never touched
OUTPUT_PATTERNS = ("*.csv", "*.md", "*.json", "rsm_round*")
STATE_FILES = tuple(sorted({f for cls in ENGINES.values() for f in cls.state_files}))
MTIME_SLACK_S = 2.0  # a file system that stores whole seconds must not make this calibration's files look older


def calibrate(study: Study, until: str = "verify", workers: int | None = None, quiet: bool = True) -> dict:
    """The study's method to `until`; then what an earlier calibration left in calibration/ and this one did
    not write (another method's tables, stages past `until`, an uncertainty of the old point) is removed, so
    that the folder, and the report read from it, hold this calibration only. STATE_FILES stay, and so does
    anything that is not one of OUTPUT_PATTERNS."""
    engine = ENGINES[study.calibration.method](study, workers=workers, quiet=quiet)
    started = time.time()
    summary = engine.run(until=until)
    remove_older(engine.out, started - MTIME_SLACK_S, OUTPUT_PATTERNS, STATE_FILES)
    return summary
