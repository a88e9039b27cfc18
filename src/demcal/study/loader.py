"""Loading a study file: every section checked, every problem reported at once."""
from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import Problem, StudyInvalid
from .calibration import parse_calibration
from .checker import Checker
from .guards import check_resources, check_template_overrides, dry_render
from .definitions import STEEL, STUDY_FILE, TOP_LEVEL, Study
from .sections import parse_material, parse_model, parse_parameters, parse_tests


def load(path: str | Path, folder: Path | None = None, output_dir: Path | None = None) -> Study:
    """Load and validate a study folder (or its study.toml). Raises StudyInvalid listing every problem.
    `folder` overrides the study folder (data files, store) for an archived version's study.toml.
    A study file with another name (STUDY/surrogate.toml) shares the folder's data and run store and keeps
    its outputs in STUDY/<its name>/ (a second calibration method on the same runs)."""
    path = Path(path)
    file = path if path.suffix == ".toml" else path / STUDY_FILE
    folder = folder or (path.parent if path.suffix == ".toml" else path)
    source = None
    if file.name != STUDY_FILE and output_dir is None:
        source, output_dir = file, folder / file.stem
    ck = Checker(file, folder)
    if file.exists() and not file.is_file():
        raise StudyInvalid([Problem(str(file), "(file)", "not a regular file (a folder, a pipe or a device)",
                                    "a folder holding study.toml, or the study.toml file")])
    try:
        data = tomllib.loads(file.read_text())
    except FileNotFoundError:
        raise StudyInvalid([Problem(str(file), "(file)", "no study file here", "a folder holding study.toml")])
    except RecursionError:
        raise StudyInvalid([Problem(str(file), "(syntax)", "tables or arrays nested too deeply to read",
                                    "a study file nested a few levels, as the examples")])
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyInvalid([Problem(str(file), "(file)", f"cannot read: {exc}")])
    except tomllib.TOMLDecodeError as exc:
        raise StudyInvalid([Problem(str(file), "(syntax)", f"not valid TOML: {exc}")])
    ck.keys(data, "", TOP_LEVEL, required=("material", "model", "tests"))
    meta = ck.table(data.get("study", {}), "study") or {}
    ck.keys(meta, "study", ("name", "description"))
    name = ck.string(meta.get("name", folder.resolve().name), "study.name") or folder.resolve().name
    description = ck.string(meta.get("description", ""), "study.description") or ""
    material = parse_material(ck, data.get("material", {}), "material", particle=True) if "material" in data else None
    wall = parse_material(ck, data["wall"], "wall", particle=False) if "wall" in data else dict(STEEL)
    model = parse_model(ck, data.get("model", {})) if "model" in data else None
    parameters = parse_parameters(ck, data.get("parameters", {}), model)
    tests = parse_tests(ck, data.get("tests"), model)
    if material and "sieve" in material and model and "size_distribution" not in model.effects:
        ck.add("material.sieve", "a sieve table needs the size_distribution effect in model.effects")
    calibration = parse_calibration(ck, data["calibration"], parameters, tests) if "calibration" in data else None
    check_template_overrides(ck, folder)
    if ck.problems:
        raise StudyInvalid(ck.problems)
    study = Study(folder, name, description, material, wall, model, parameters, tests, calibration,
                  output_dir=output_dir, source=source)
    check_resources(study, ck)
    if ck.problems:  # before the dry render: a huge specimen would take minutes to build even in memory
        raise StudyInvalid(ck.problems)
    dry_render(study, ck)
    if ck.problems:
        raise StudyInvalid(ck.problems)
    return study
