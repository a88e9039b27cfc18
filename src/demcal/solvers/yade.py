"""YADE adapter: renders a Python script and runs it with the system Python importing YADE as a module.

Never the `yade` launcher: it opens a Python prompt on 0.0.0.0:9000 and an XMLRPC server on
0.0.0.0:21000 with no flag to turn them off. Importing the module opens nothing (SOLVERS.md).
Scripts write their raw output to output.json; OMP_NUM_THREADS=1 keeps runs bit-reproducible.
"""
from __future__ import annotations

import functools
import json
import math
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

from ..bonds import disk_area_m2, weibull_for_cov, yade_bond_from_params
from ..cohesion import typical_overlap_m
import numpy as np

from ..core.failures import Failure, Reason
from ..core.raw import RawOutput
from .base import SolverAdapter, register, tail
from .profile import YadeProfile

OUTPUT = "output.json"
STDERR = "stderr.txt"


# YADE makes a folder /tmp/yade-XXXXXX (a fixed /tmp, not TMPDIR) when its module loads and never removes
# it: one empty folder per run, thousands after a calibration. Every process that imports it here first
# imports it and registers that folder's removal at exit.
_REMOVE_TMP = ("import atexit, os, shutil, sys; import yade; "
               "atexit.register(shutil.rmtree, os.path.dirname(yade.O.tmpFilename()), True)")
# a run killed at its timeout runs no exit handler: the launcher names the folder in the run directory,
# and cleanup() removes it after every launch
TMP_NOTE = "yade-tmpdir.txt"
_NOTE_TMP = f"open({TMP_NOTE!r}, 'w').write(os.path.dirname(yade.O.tmpFilename()))"


@functools.lru_cache(maxsize=None)
def _version(python: str, pypath: str) -> str:
    code = f"{_REMOVE_TMP}; import yade.config as c; print('YADEVERSION', c.version)"
    try:
        out = subprocess.run([python, "-c", code], capture_output=True, text=True, timeout=120,
                             env={**os.environ, "PYTHONPATH": pypath, "OMP_NUM_THREADS": "1"},
                             stdin=subprocess.DEVNULL).stdout
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"unavailable ({exc.__class__.__name__})"
    for line in out.splitlines():
        if line.startswith("YADEVERSION"):
            return line.split(None, 1)[1].strip()
    return "unknown"


class YadeAdapter(SolverAdapter):
    name = "yade"
    input_file = "run.py"
    geometries = ("drop_test", "three_point_bending", "shear", "uniaxial_compression", "direct_tension", "triaxial")
    contact_laws = ("hertz_mindlin", "cohesive_frictional")
    effects = ("cohesion", "rolling_resistance", "bonds", "bond_moment", "bond_strength_scatter", "size_distribution",
               "particle_shape")
    override_risk = "a YADE script is Python, run with your permissions"
    memory_per_particle_B = 1.2e4  # bodies, interactions and their Python-visible state
    description = "YADE (module import, no launcher): CohFrictMat bonded particles, clumps, triaxial cells"

    @property
    def profile(self) -> YadeProfile:
        return YadeProfile.from_environment()

    def unavailable(self) -> str | None:
        profile = self.profile
        if not os.path.exists(profile.python):
            return f"Python '{profile.python}' for YADE not found; set DEMCAL_YADE_PYTHON"
        if not profile.pypath or not os.path.exists(os.path.join(profile.pypath, "yade", "__init__.py")):
            return ("YADE's Python modules not found; install them with 'sudo apt-get install -y yade' "
                    "or set DEMCAL_YADE_PYPATH to the folder holding yade/__init__.py")
        return None

    def version(self) -> str:
        return _version(self.profile.python, self.profile.pypath)

    def base_context(self, spec) -> dict[str, Any]:
        ctx = super().base_context(spec)
        if "bonds" in spec.effects:
            bond = yade_bond_from_params(spec.params)
            ctx["bond"] = {"kn_N_m": bond.kn_N_m, "ks_N_m": bond.ks_N_m, "normal_adhesion_N": bond.normal_adhesion_N,
                           "shear_adhesion_N": bond.shear_adhesion_N,
                           "area_m2": disk_area_m2(spec.params["bond_radius_m"])}
        if "cohesion" in spec.effects:
            mat = spec.mat
            overlap = typical_overlap_m(mat["particle_radius_m"], mat["density_kg_m3"], mat["youngs_modulus_Pa"],
                                        mat["poisson_ratio"])
            ctx["adhesion_Pa"] = (spec.params["cohesion_energy_density_J_m3"] * math.pi * overlap
                                  / (2 * mat["particle_radius_m"]))
        if "bond_strength_scatter" in spec.effects:
            ctx["weibull"] = weibull_for_cov(spec.params["bond_strength_cov"])
        return ctx

    def command(self, run_dir: Path) -> list[str]:
        # the launcher line removes YADE's temporary folder at exit (_REMOVE_TMP) and runs the script in
        # __main__, as Python runs a script (runpy would give it a module whose __builtins__ is a dict,
        # which YADE's labels assume not)
        script = repr(self.input_file)
        launch = (f"{_REMOVE_TMP}; {_NOTE_TMP}; sys.argv = [{script}]; __file__ = {script}; "
                  f"exec(compile(open({script}).read(), {script}, 'exec'))")
        return [self.profile.python, "-u", "-c", launch]

    def cleanup(self, run_dir: Path) -> None:
        note = run_dir / TMP_NOTE
        try:
            folder = Path(note.read_text().strip())
        except OSError:  # killed before YADE loaded: it made no folder
            return
        if folder.name.startswith("yade-"):  # only ever YADE's own folder
            shutil.rmtree(folder, ignore_errors=True)
        note.unlink(missing_ok=True)

    def environment(self, run_dir: Path) -> dict[str, str]:
        profile = self.profile
        return {"PYTHONPATH": profile.pypath, "OMP_NUM_THREADS": str(profile.threads),
                "MPLBACKEND": "Agg", "DISPLAY": ""}

    def failure(self, run_dir: Path, returncode: int) -> Failure | None:
        if returncode != 0:
            err = tail(run_dir / STDERR)
            reason = Reason.SOLVER_ERROR if "Traceback" in err or "Error" in err else Reason.NONZERO_EXIT
            last = err.strip().splitlines()[-1] if err.strip() else f"exit code {returncode}"
            return Failure(reason, f"yade script failed: {last}", err)
        return None

    def parse(self, run_dir: Path) -> RawOutput:
        """output.json: its numbers are the values, its lists the series."""
        data = json.loads((run_dir / OUTPUT).read_text())
        values = {k: float(v) for k, v in data.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
        series = {k: np.asarray(v, dtype=float) for k, v in data.items() if isinstance(v, list)}
        return RawOutput(run_dir, values, series)


register(YadeAdapter())
