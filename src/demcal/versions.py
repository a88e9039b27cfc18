"""Model versions of a study, and the error ladder.

study.toml is always the current version. `demcal add-effect` archives it first, with its outputs:

    STUDY/versions/v1/study.toml         the file as it was
    STUDY/versions/v1/calibration/       its calibration tables and summary
    STUDY/versions/v1/diagnosis/         its comparison and diagnosis

then edits study.toml in place (comments and layout kept, by tomlkit): the effect goes into
model.effects and its parameters into [parameters] with a calibration range (the registry's default
unless --range is given) and a start value (the diagnosis's refitted magnitude when there is one, kept inside the range and
off the effect's "off" value, from which a local method might never move). The
previously calibrated parameters start where the diagnosis's refit of that effect put them (else from
their calibrated values). The run store is shared: runs
are keyed by their full specification, so nothing is ever run twice across versions.
"""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import tomlkit

from .core.fileio import atomic_write, output_folder
from .errors import Problem, StudyInvalid, did_you_mean
from .model import EFFECTS
from .params import PARAMETERS
from .study import STUDY_FILE, Study, load

VERSIONS = "versions"
OUTPUT_DIRS = ("calibration", "diagnosis")


def archived(folder: Path) -> list[Path]:
    root = folder / VERSIONS
    if not root.is_dir():
        return []
    found = [p for p in root.iterdir() if p.is_dir() and p.name[1:].isdigit() and (p / STUDY_FILE).is_file()]
    return sorted(found, key=lambda p: int(p.name[1:]))


def current_version(folder: Path) -> int:
    return len(archived(folder)) + 1


def load_version(folder: Path, version: int) -> Study:
    """Version N of the study: archived ones read their study.toml with the study folder's data and store."""
    versions = archived(folder)
    if version == len(versions) + 1:
        return load(folder)
    if not 1 <= version <= len(versions):
        raise StudyInvalid([Problem(str(folder), "--version", f"no version {version}",
                                    f"1..{len(versions) + 1}")])
    path = versions[version - 1]
    return load(path / STUDY_FILE, folder=folder, output_dir=path)


def _parse_ranges(study: Study, effect: str, ranges: list[str]) -> dict[str, tuple[float, float]]:
    names = list(EFFECTS[effect].off_values)
    out, problems = {}, []
    for text in ranges:
        name, sep, rest = text.rpartition("=")
        if not sep:
            if len(names) != 1:
                problems.append(Problem("--range", text, f"effect '{effect}' has {len(names)} parameters: "
                                        "give NAME=low,high", ", ".join(names)))
                continue
            name, rest = names[0], text
        if name not in names:
            problems.append(Problem("--range", name, f"not a parameter of effect '{effect}'" +
                                    did_you_mean(name, names), ", ".join(names)))
            continue
        try:
            low, high = (float(v) for v in rest.split(","))
        except ValueError:
            problems.append(Problem("--range", text, "expected low,high", "two numbers, e.g. 0,0.3"))
            continue
        p = PARAMETERS[name]
        if not (math.isfinite(low) and math.isfinite(high) and low < high and p.admits(low) and p.admits(high)):
            problems.append(Problem("--range", name, f"{low:g},{high:g} is not a range within physical bounds",
                                    f"low < high within {p.bounds_text()}"))
            continue
        out[name] = (low, high)
    if problems:
        raise StudyInvalid(problems)
    return out


def _predicted_start(study: Study, effect: str) -> dict[str, float]:
    path = study.outputs / "diagnosis" / "diagnosis.json"
    if not path.is_file():
        return {}
    data = json.loads(path.read_text())
    for c in data.get("candidates", []):
        if c["effect"] == effect:
            return {**c["parameters"], **c.get("recalibrated", {})}
    return {}


START_MARGIN = 0.1  # fraction of the range: a local method started on a bound (the effect's "off") may never leave it


def _inside(value: float | None, low: float, high: float, off: float) -> float:
    """The start of a new effect parameter: the diagnosis's refitted value (else a quarter of the way up
    the range), kept at least START_MARGIN of the range away from a bound and from the effect's off value."""
    margin = START_MARGIN * (high - low)
    start = value if value is not None and math.isfinite(value) else low + 0.25 * (high - low)
    start = min(max(start, low + margin), high - margin)
    if abs(start - off) < margin:
        start = off + margin if off + margin <= high - margin else off - margin
    return start


def add_effect(folder: Path, effect: str, ranges: list[str] | None = None) -> dict:
    """Switch `effect` on as a new version of the study; returns what changed."""
    study = load(folder)
    if effect not in EFFECTS:
        raise StudyInvalid([Problem("add-effect", effect, "no such effect" + did_you_mean(effect, EFFECTS),
                                    ", ".join(EFFECTS))])
    if effect in study.model.effects:
        raise StudyInvalid([Problem(str(study.file), "model.effects", f"effect '{effect}' is already switched on")])
    limits = _parse_ranges(study, effect, ranges or [])
    doc = tomlkit.parse(study.file.read_text())
    effects = doc["model"].setdefault("effects", tomlkit.array())
    effects.append(effect)
    params = doc.setdefault("parameters", tomlkit.table())
    predicted = _predicted_start(study, effect)
    calibration = json.loads((study.outputs / "calibration" / "summary.json").read_text()) \
        if (study.outputs / "calibration" / "summary.json").is_file() else {}
    previous = calibration.get("calibrated", {})
    added = {}
    for name in EFFECTS[effect].off_values:
        low, high = limits.get(name, PARAMETERS[name].default_range)
        entry = tomlkit.inline_table()
        entry.update({"low": low, "high": high})
        if PARAMETERS[name].log_scale and low > 0:
            entry["log"] = True
        entry["start"] = float(f"{_inside(predicted.get(name), low, high, EFFECTS[effect].off_values[name]):.6g}")
        params[name] = entry
        added[name] = dict(entry)
    starts = {}
    for name, setting in study.parameters.items():  # the calibrated ones continue from where they were
        # the diagnosis's refit moved them together with the effect: start there, else where they were
        start, source = (predicted[name], "the diagnosis's refit") if name in predicted else \
            (previous.get(name), "previous calibration")
        if setting.calibrated and start is not None and setting.low <= start <= setting.high and name in params:
            value = params[name]
            if isinstance(value, dict):
                value["start"] = float(f"{start:.6g}")
                starts[name] = {"start": float(start), "from": source}
    if "calibration" in doc and "factors" in doc["calibration"]:
        for name in EFFECTS[effect].off_values:
            doc["calibration"]["factors"].append(name)
    text = tomlkit.dumps(doc)
    trial = folder / ".study.new.toml"
    atomic_write(trial, text)
    try:
        load(trial, folder=folder)  # the new version must be valid before anything moves
    finally:
        trial.unlink()
    version = current_version(folder)
    target = output_folder(folder, VERSIONS) / f"v{version}"
    target.mkdir()  # never into an existing version (nor through a link planted in its place)
    shutil.copy2(study.file, target / STUDY_FILE)
    for name in OUTPUT_DIRS:
        if (folder / name).is_dir():
            shutil.move(str(folder / name), str(target / name))
    atomic_write(study.file, text)
    return {"archived": str(target.relative_to(folder)), "version": version + 1, "effect": effect,
            "parameters": added, "starts": starts}


def ladder_row(version: int, study: Study, comparison: dict) -> dict:
    """One rung: a version's effects, calibrated parameters, errors from its comparison, AIC/BIC, solver runs."""
    calibration = study.outputs / "calibration" / "summary.json"
    summary = json.loads(calibration.read_text()) if calibration.is_file() else {}
    p = len(comparison["calibrated"])
    t = comparison["totals"]
    runs = sum(stage.get("runs", 0) for stage in summary.get("runs", {}).values())
    diag = study.outputs / "diagnosis" / "diagnosis.json"
    diagnosis = json.loads(diag.read_text()) if diag.is_file() else {}
    return {"version": version, "effects": comparison["effects"], "calibrated_parameters": p,
            "calibrated": bool(summary), "elements": t["elements"], "chi2": t["chi2"],
            "weighted_error": t["weighted_error"], "max_abs_z": t["max_abs_z"],
            "aic": t["chi2"] + 2 * p, "bic": t["chi2"] + p * math.log(max(t["elements"], 1)),
            "z": {e["element"]: e["z"] for e in comparison["elements"]},
            "calibration_runs": runs, "compare_runs": comparison["runs"]["runs"],
            "diagnosis_runs": diagnosis.get("runs", {}).get("runs", 0)}


def ladder(folder: Path, replicates: int = 3, workers: int | None = None, quiet: bool = False) -> dict:
    """Each version with its effects, calibrated parameters, errors, AIC/BIC and solver runs. A version
    without a comparison, or whose comparison's runs changed, is compared now (from the store where
    its runs exist)."""
    from .diagnosis.compare import current_comparison
    from .evaluation.evaluator import Evaluator
    evaluator = Evaluator(workers, quiet)
    rows = []
    for version in range(1, current_version(folder) + 1):
        study = load_version(folder, version)
        result, _, _ = current_comparison(study, evaluator, replicates, label=f"ladder v{version}")
        rows.append(ladder_row(version, study, result))
    return {"study": folder.name, "versions": rows}
