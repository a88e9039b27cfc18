"""The solver dies with demcal: the parent-death guard around every solver command, checked with `sleep`
standing in for a solver (what is checked is the process tree, not a solver's output)."""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time

from demcal.runs.runner import SETPRIV, guarded, launch, processes_working_in

PARENT = """
import sys
from pathlib import Path
from demcal.runs.runner import launch
print("launching", flush=True)
launch(["sleep", "5"], Path(sys.argv[1]), {}, 60)
"""


def test_setpriv_is_installed():
    # util-linux, on every Debian machine: without it a SIGKILL of demcal leaves its solvers running
    assert SETPRIV, "setpriv (util-linux) is not on PATH"


def test_the_guarded_command_runs_under_its_parent_and_keeps_its_exit_code(tmp_path):
    marker = tmp_path / "ran"
    done = subprocess.run(guarded(["sh", "-c", f"touch {marker}; exit 3"], os.getpid()))
    assert done.returncode == 3 and marker.exists()
    code, _ = launch(["sh", "-c", "exit 4"], tmp_path, {}, 10)
    assert code == 4


def test_the_guarded_command_does_not_start_once_its_parent_is_gone(tmp_path):
    """What a child sees when demcal was killed before the parent-death signal was set: another parent."""
    marker = tmp_path / "ran"
    done = subprocess.run(guarded(["touch", str(marker)], os.getpid() + 1_000_000))
    assert done.returncode == 137 and not marker.exists()


def test_a_sigkill_at_any_moment_of_a_launch_leaves_no_orphan(tmp_path):
    """Kill the launching process at random moments around the fork; without the guard about one kill in five
    landed before the child had set its parent-death signal and left the command running."""
    orphans = []
    for i in range(30):
        folder = tmp_path / f"run{i}"
        folder.mkdir()
        parent = subprocess.Popen([sys.executable, "-c", PARENT, str(folder)], stdout=subprocess.PIPE)
        parent.stdout.readline()
        time.sleep(random.uniform(0.0, 0.01))
        parent.kill()
        parent.wait()
        time.sleep(0.2)
        for pid in processes_working_in(folder):
            orphans.append(pid)
            os.kill(pid, signal.SIGKILL)
    assert orphans == []
