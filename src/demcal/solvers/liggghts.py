"""LIGGGHTS adapter: renders a deck, runs `liggghts -in in.liggghts` headless, reads its log.

Decks report values by `print "DEMCAL name value"` lines, which reach the log file; other lines a deck
prints as `DEMCAL name fields…` or `DEMCAL_NAME fields…` are kept by name, and a `fix print` file whose
title names its columns (`title "# t z vz"`) becomes named series: the run's RawOutput. The executable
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

import numpy as np

from ..core.failures import Failure, Reason
from ..core.raw import RawOutput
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

    def environment(self, run_dir: Path) -> dict[str, str]:
        # LIGGGHTS is an MPI program: as an Open MPI singleton it would start an `orted` daemon and listen
        # on TCP ports of every interface (0.0.0.0). One process needs neither: no daemon, shared memory
        # only. Checked from the socket table in tests/test_execution_real.py.
        # Every isolated singleton uses the same session directory (<tmp>/ompi.<host>.<uid>/jf.0/1/0) and
        # removes it at exit, so concurrent runs break each other's start ("orte_init failed", about 2 %
        # of starts at 8 at once): each run gets its own, inside its run folder (Open MPI empties it).
        quiet = {**MPI_QUIET, "OMPI_MCA_orte_tmpdir_base": str(run_dir)}
        return {"OMP_NUM_THREADS": str(solver_threads()), **{k: os.environ.get(k, v) for k, v in quiet.items()}}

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

    def parse(self, run_dir: Path) -> RawOutput:
        values: dict[str, float] = {}
        lines: dict[str, list[list[str]]] = {}
        log = run_dir / LOG
        if not log.exists():
            raise FileNotFoundError(f"{log} missing")
        for line in log.read_text(errors="replace").splitlines():
            line = line.strip()
            match = _VALUE.match(line)
            if match and _number(match.group(2)):
                values[match.group(1)] = float(match.group(2))
            elif line.startswith(("DEMCAL_", "DEMCAL ")) and (parts := line[len("DEMCAL_"):].split()):
                lines.setdefault(parts[0], []).append(parts[1:])
        series: dict[str, np.ndarray] = {}
        for path in sorted(run_dir.glob("*.txt")):
            if path.name not in (STDOUT, "stderr.txt"):
                series.update(_titled_columns(path))
        return RawOutput(run_dir, values, series, lines)


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _titled_columns(path: Path) -> dict[str, np.ndarray]:
    """A fix print file whose first line names its columns ("# t z vz"), as named columns; any other
    file, nothing."""
    with open(path, errors="replace") as handle:
        names = handle.readline().lstrip("#").split()
    if not names or not all(n.isidentifier() for n in names):
        return {}
    try:
        data = np.loadtxt(path, comments="#", ndmin=2)
    except ValueError:
        return {}
    if data.size and data.shape[1] != len(names):
        return {}
    return {n: (data[:, i] if data.size else np.zeros(0)) for i, n in enumerate(names)}


register(LiggghtsAdapter())
