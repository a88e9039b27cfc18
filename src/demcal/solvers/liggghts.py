"""LIGGGHTS adapter: renders a deck, runs `liggghts -in in.liggghts` headless, reads its log.

Decks report values by `print "DEMCAL name value"` lines, which reach the log file. The executable
runs under `stdbuf -oL` with stdout captured to a file: otherwise "ERROR on proc 0" messages can be
lost (SOLVERS.md).
"""
from __future__ import annotations

import functools
import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

from ..core.failures import Failure, Reason
from .base import SolverAdapter, register, tail
from .profile import LiggghtsProfile, solver_threads

LOG = "log.liggghts"
STDOUT = "stdout.txt"
_VALUE = re.compile(r"^DEMCAL\s+(\w+)\s+(\S+)\s*$")
_ERROR = re.compile(r"^(ERROR|ERROR on proc \d+)\b.*$", re.MULTILINE)


@functools.lru_cache(maxsize=None)
def _version(executable: str) -> str:
    try:  # -log none: the probe leaves no log.liggghts in the user's working folder
        out = subprocess.run([executable, "-log", "none", "-h"], capture_output=True, text=True, timeout=60,
                             stdin=subprocess.DEVNULL).stdout
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"unavailable ({exc.__class__.__name__})"
    match = re.search(r"Version\s+([^,\)]+)", out)
    return match.group(1).strip() if match else "unknown"


MPI_QUIET = {"OMPI_MCA_ess_singleton_isolated": "1", "OMPI_MCA_btl": "self,vader", "OMPI_MCA_pml": "ob1",
             "OMPI_MCA_oob_tcp_if_include": "lo"}


class LiggghtsAdapter(SolverAdapter):
    name = "liggghts"
    input_file = "in.liggghts"
    geometries = ("angle_of_repose", "drop_test", "inclined_plane")
    contact_laws = ("hertz_mindlin",)
    effects = ("cohesion", "rolling_resistance", "size_distribution", "particle_shape")
    slow_effects = ("particle_shape",)  # multisphere: many times a sphere run
    override_risk = "a LIGGGHTS deck can run any shell command (`shell`)"
    description = "LIGGGHTS-PUBLIC (granular LAMMPS): Hertz-Mindlin, rolling friction, sjkr cohesion, meshes"

    @property
    def profile(self) -> LiggghtsProfile:
        return LiggghtsProfile.from_environment()

    def unavailable(self) -> str | None:
        if shutil.which(self.profile.executable) is None:
            return (f"LIGGGHTS executable '{self.profile.executable}' not found; install it with "
                    "'sudo apt-get install -y liggghts' or set DEMCAL_LIGGGHTS")
        return None

    def version(self) -> str:
        return _version(self.profile.executable)

    def command(self, run_dir: Path) -> list[str]:
        stdbuf = ["stdbuf", "-oL"] if shutil.which("stdbuf") else []
        return [*self.profile.prefix, *stdbuf, self.profile.executable, "-in", self.input_file,
                "-log", LOG, "-echo", "log"]

    def environment(self) -> dict[str, str]:
        # LIGGGHTS is an MPI program: as an Open MPI singleton it would start an `orted` daemon and listen
        # on TCP ports of every interface (0.0.0.0). One process needs neither: no daemon, shared memory
        # only. Checked from the socket table in tests/test_execution_real.py.
        return {"OMP_NUM_THREADS": str(solver_threads()), **{k: os.environ.get(k, v) for k, v in MPI_QUIET.items()}}

    def failure(self, run_dir: Path, returncode: int) -> Failure | None:
        texts = [(run_dir / name).read_text(errors="replace") if (run_dir / name).exists() else ""
                 for name in (STDOUT, LOG)]
        for text in texts:
            match = _ERROR.search(text)
            if match:
                return Failure(Reason.SOLVER_ERROR, match.group(0).strip(), tail(run_dir / STDOUT))
        if returncode != 0:
            return Failure(Reason.NONZERO_EXIT, f"liggghts exited with code {returncode}",
                           tail(run_dir / STDOUT))
        return None

    def parse(self, run_dir: Path) -> dict[str, Any]:
        values: dict[str, float] = {}
        log = run_dir / LOG
        if not log.exists():
            raise FileNotFoundError(f"{log} missing")
        for line in log.read_text(errors="replace").splitlines():
            match = _VALUE.match(line.strip())
            if match:
                values[match.group(1)] = float(match.group(2))
        return {"values": values, "run_dir": str(run_dir)}


register(LiggghtsAdapter())
