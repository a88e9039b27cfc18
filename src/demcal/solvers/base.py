"""The solver adapter contract (after ASE's calculator templates: render / command / parse, with the
executable and its launch prefix in a separate profile read from the environment).

An adapter knows its solver's syntax and output, nothing about designs or calibration. Contract:
- `version()`: the solver's version string; part of every run key.
- `render(spec, env, geometry)`: {file name: text} for a run directory (deck or script + meshes).
- `command(run_dir)`: argv to launch, from the profile; `environment(run_dir)`: extra variables.
- `failure(run_dir, returncode)`: a Failure recognised in the output, or None.
- `parse(run_dir)`: the run's RawOutput (core/raw.py: named values, series and marked lines, whatever the
  solver's own formats), for the geometry to turn into responses.

What a solver can run is declared here, once, by its adapter: the geometries, contact laws and effects
it has templates for (templates/<solver>/<geometry>.j2, effects/<effect>.j2; tests/test_render.py checks
that each declared one has its template), and the effects that are slow on it. Adding a solver is one
adapter module (registered in solvers/__init__.py) plus its templates.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import jinja2

from ..core.failures import Failure
from ..core.raw import RawOutput
from ..core.spec import RunSpec
from ..geometries.base import Geometry
from ..model import Model


def tail(path: Path, lines: int = 20) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


class SolverAdapter(ABC):
    name: str = ""
    input_file: str = ""  # the deck or script written by render()
    override_risk: str = ""  # what a study's own template for this solver can do (said before it runs)
    memory_per_particle_B: float = 8e3  # resident memory per particle, neighbour lists and contacts included
    description: str = ""
    geometries: tuple[str, ...] = ()  # geometries it has templates for
    contact_laws: tuple[str, ...] = ()
    effects: tuple[str, ...] = ()  # effects it has template blocks for
    slow_effects: tuple[str, ...] = ()  # effects that multiply its run times: diagnose tries them only when asked

    @abstractmethod
    def version(self) -> str: ...

    @abstractmethod
    def unavailable(self) -> str | None:
        """Why the solver cannot be launched here (with the command that installs it), or None."""

    def base_context(self, spec: RunSpec) -> dict[str, Any]:
        return {
            "spec": spec, "params": spec.params, "conditions": spec.conds, "material": spec.mat,
            "wall": spec.wall_mat, "seed": spec.seed,
            # effect blocks in the solver's required keyword order
            # (an effect this solver lacks can only be one that is moot for the geometry: validated)
            "effects": [e.name for e in Model(spec.contact_law, spec.effects).ordered_effects()
                        if e.name in self.effects],
        }

    def render(self, spec: RunSpec, env: jinja2.Environment, geometry: Geometry) -> dict[str, str]:
        ctx = self.base_context(spec)
        ctx.update(geometry.context(spec))
        files = {self.input_file: env.get_template(geometry.template_name(self.name)).render(ctx)}
        files.update(geometry.extra_files(spec, ctx))
        return files

    @abstractmethod
    def command(self, run_dir: Path) -> list[str]: ...

    def environment(self, run_dir: Path) -> dict[str, str]:
        return {}

    @abstractmethod
    def failure(self, run_dir: Path, returncode: int) -> Failure | None: ...

    def cleanup(self, run_dir: Path) -> None:
        """After every launch, whatever its outcome (a kill at the timeout included): remove what the solver
        left outside run_dir. Must not raise."""

    @abstractmethod
    def parse(self, run_dir: Path) -> RawOutput: ...


SOLVERS: dict[str, SolverAdapter] = {}


def solvers_running(kind: str, name: str) -> tuple[str, ...]:
    """The registered solvers that declare `name` among their `kind` ("geometries", "contact_laws",
    "effects" or "slow_effects"), in registration order."""
    return tuple(s.name for s in SOLVERS.values() if name in getattr(s, kind))


def register(adapter: SolverAdapter) -> SolverAdapter:
    SOLVERS[adapter.name] = adapter
    return adapter
