"""docs/tutorial.md's commands, run as written (scripts/tutorial.py holds them and writes the page), and
what the page says they show."""
from __future__ import annotations

import importlib.util
import re
import shutil
import sys
from pathlib import Path

import pytest

from conftest import REPO

pytestmark = [pytest.mark.solver, pytest.mark.slow]


def _tutorial():
    spec = importlib.util.spec_from_file_location("tutorial", REPO / "scripts" / "tutorial.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_tutorials_commands_run_as_written_and_show_what_it_says(tmp_path):
    tutorial = _tutorial()
    demcal = shutil.which("demcal") or str(Path(sys.executable).with_name("demcal"))
    done = {shown: output for kind, shown, _, output, _ in tutorial.run_steps(tmp_path, demcal) if kind == "sh"}
    page = (REPO / "docs" / "tutorial.md").read_text()
    for _, payload, _ in tutorial.STEPS:  # the page shows the steps the test ran (it was written from them)
        shown = payload if isinstance(payload, str) else payload[1]
        assert shown in page, shown
    assert "OUTSIDE the uncertainty" in done["demcal compare beads"] or "<-- fails" in done["demcal compare beads"]
    assert "Most likely missing: rolling_resistance" in done["demcal diagnose beads"]
    rows = re.findall(r"^\s+(\d)\s+(\S+)\s+\d+\s+([\d.]+)\s", done["demcal ladder beads"], re.M)
    assert [r[1] for r in rows] == ["(none)", "rolling_resistance"], done["demcal ladder beads"]
    assert float(rows[1][2]) < float(rows[0][2]) / 3, rows
    assert (tmp_path / "beads" / "report" / "report.html").is_file()
