"""Write the README's sample outputs again by running their commands, so that they cannot go stale.

    python3 scripts/readme_outputs.py              # every marked block (the diagnosis walk: about 20 minutes)
    python3 scripts/readme_outputs.py --list       # the marked blocks and their commands, nothing run

A block is marked by a line `<!-- output: NAME -->` right before its fence; each of its lines that starts
with `$ demcal ` is a command, and what follows it up to the next command is replaced by what the command
prints now. The blocks run in README order in one scratch copy of `studies/` (so a later block sees what
an earlier one made, as a reader following the README would), never in the repository's own folders.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
MARK = re.compile(r"^<!-- output: (?P<name>[\w-]+) -->\n```[^\n]*\n(?P<body>.*?)^```$", re.M | re.S)
COMMAND = "$ demcal "


def blocks(text: str) -> list[tuple[str, list[str], re.Match]]:
    """(name, commands, match) of every marked block."""
    return [(m["name"], [line[2:] for line in m["body"].splitlines() if line.startswith(COMMAND)], m)
            for m in MARK.finditer(text)]


def body(commands: list[str], run) -> str:
    """The block's text: each command and what `run(command)` prints for it."""
    return "".join(f"$ {command}\n{run(command).rstrip()}\n" for command in commands)


def rewrite(text: str, run) -> str:
    """The README with every marked block's outputs made again by `run` (a command -> its output)."""
    out, at = [], 0
    for name, commands, m in blocks(text):
        out.append(text[at:m.start("body")])
        out.append(body(commands, run))
        at = m.end("body")
    return "".join(out) + text[at:]


def runner(scratch: Path, demcal: str):
    def run(command: str) -> str:
        args = command.split()[1:]
        done = subprocess.run([demcal, *args], cwd=scratch, capture_output=True, text=True,
                              env={**os.environ, "COLUMNS": "120"})
        printed = done.stdout + done.stderr
        return printed.replace(str(scratch) + "/", "")  # no path of the machine that ran it
    return run


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--list", action="store_true", help="list the marked blocks and their commands; run nothing")
    a = p.parse_args()
    text = README.read_text()
    if a.list:
        for name, commands, _ in blocks(text):
            print(f"{name}: " + "; ".join(commands))
        return 0
    demcal = shutil.which("demcal") or str(Path(sys.executable).with_name("demcal"))
    with tempfile.TemporaryDirectory() as scratch:
        tracked = subprocess.run(["git", "ls-files", "studies"], cwd=REPO, capture_output=True, text=True,
                                 check=True).stdout.split()
        for name in tracked:  # what a fresh clone has: no runs, no outputs made here
            (Path(scratch) / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, Path(scratch) / name)
        README.write_text(rewrite(text, runner(Path(scratch), demcal)))
    print(f"wrote {README.relative_to(REPO)}: {len(blocks(text))} block(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
