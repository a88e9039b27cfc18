"""Checks that need the whole study: template overrides, the memory guard, the dry render of every test."""
from __future__ import annotations

import os
from pathlib import Path

from ..geometries import ResponseError
from ..numbers import NotANumber
from .checker import Checker
from .definitions import Study


def check_template_overrides(ck: Checker, folder: Path) -> None:
    """Template overrides are the study's own files: a link that leads out of the study folder is refused."""
    templates = folder / "templates"
    if not templates.is_dir():
        return
    root = folder.resolve()
    for path in sorted(templates.rglob("*")):
        if root not in path.resolve().parents:
            ck.add(f"templates/{path.relative_to(templates)}", "points outside the study folder",
                   "template files inside the study folder")



ALLOW_LARGE = "DEMCAL_ALLOW_LARGE"  # set by `demcal --allow-large`: a big run is the user's explicit choice



MEMORY_SHARE = 0.5  # a run may take at most this share of the machine's memory without --allow-large



def machine_memory_B() -> float:
    return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))



def check_resources(study: Study, ck: Checker) -> None:
    """Estimate each test's particles and memory from its conditions (at the largest radius spread nothing
    changes much: the mean radius decides) and refuse what this machine cannot hold."""
    if os.environ.get(ALLOW_LARGE):
        return
    from ..geometries import GEOMETRIES
    from ..solvers import SOLVERS
    limit = MEMORY_SHARE * machine_memory_B()
    for name, test in study.tests.items():
        spec = study.spec(name)
        particles = GEOMETRIES[test.geometry].particle_estimate(spec)
        if particles is None:
            continue
        memory = particles * SOLVERS[test.solver].memory_per_particle_B
        if memory > limit:
            ck.add(f"tests ({name}).conditions",
                   f"about {particles:.3g} particles, about {memory / 1e9:.3g} GB of memory: more than "
                   f"{MEMORY_SHARE:.0%} of this machine's {machine_memory_B() / 1e9:.3g} GB",
                   "a smaller or coarser specimen (fewer particles, a larger particle_radius_m); or "
                   "`demcal --allow-large ...` to run it anyway")



def dry_render(study: Study, ck: Checker) -> None:
    """Render every test once in memory at the range centres: catches impossible geometries early."""
    from ..runs.runner import render_files
    for name in study.tests:
        try:
            render_files(study.spec(name), study.folder)
        except (ResponseError, NotANumber, TypeError) as exc:
            ck.add(f"tests ({name}).conditions", f"cannot build the test: {exc}")
        except Exception as exc:  # a broken template override is still the study's problem
            ck.add(f"tests ({name})", f"cannot render the input: {exc.__class__.__name__}: {exc}")
