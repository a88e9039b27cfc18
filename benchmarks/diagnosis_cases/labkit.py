"""What the laboratory's LIGGGHTS tests share (none of it is demcal's): the material of its powders and
how a deck is written and run."""
from __future__ import annotations

import subprocess
from pathlib import Path

DENSITY = 2500.0
YOUNG_PA = 5.0e6
POISSON = 0.3
WALL_YOUNG_PA = 2.0e11
RESTITUTION = 0.5


def run_liggghts(work: Path, deck_name: str, text: str, files: dict[str, str]) -> None:
    """Write the deck and its files into `work` and run LIGGGHTS there (its screen output in log.txt)."""
    work.mkdir(parents=True, exist_ok=True)
    (work / deck_name).write_text(text)
    for name, content in files.items():
        (work / name).write_text(content)
    with open(work / "log.txt", "w") as log:
        subprocess.run(["liggghts", "-in", deck_name, "-screen", "/dev/null", "-log", "liggghts.log"], cwd=work,
                       stdout=log, stderr=subprocess.STDOUT, check=True)
