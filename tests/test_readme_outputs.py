"""scripts/readme_outputs.py: the README's marked sample outputs are what their commands print."""
from __future__ import annotations

import importlib.util
import shutil
import sys
from pathlib import Path

from conftest import REPO


def _script():
    spec = importlib.util.spec_from_file_location("readme_outputs", REPO / "scripts" / "readme_outputs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_marked_block_gets_each_commands_output_and_the_rest_of_the_page_stays():
    script = _script()
    text = ("intro\n<!-- output: two -->\n```\n$ demcal a\nold a\n$ demcal b x\nold b\nold b2\n```\n"
            "between\n```\n$ demcal c\nunmarked stays\n```\n")
    got = script.rewrite(text, lambda command: f"new {command}\n")
    assert got == ("intro\n<!-- output: two -->\n```\n$ demcal a\nnew demcal a\n$ demcal b x\nnew demcal b x\n```\n"
                   "between\n```\n$ demcal c\nunmarked stays\n```\n")


def test_the_readmes_refusal_of_a_bad_value_is_what_the_command_prints_now(tmp_path):
    # no solver runs: the value is refused before anything starts
    script = _script()
    marked = {name: (commands, m) for name, commands, m in script.blocks((REPO / "README.md").read_text())}
    assert {"quickstart-run", "bad-value"} <= set(marked)
    commands, m = marked["bad-value"]
    shutil.copytree(REPO / "studies" / "quickstart", tmp_path / "studies" / "quickstart",
                    ignore=shutil.ignore_patterns("runs"))
    demcal = shutil.which("demcal") or str(Path(sys.executable).with_name("demcal"))
    assert m["body"] == script.body(commands, script.runner(tmp_path, demcal))
    assert not (tmp_path / "studies" / "quickstart" / "runs").exists()
