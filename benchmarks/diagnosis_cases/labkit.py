"""What the laboratory's LIGGGHTS tests share (none of it is demcal's): the material of its powders and
how a deck is written and run."""
from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

DENSITY = 2500.0
YOUNG_PA = 5.0e6
POISSON = 0.3
WALL_YOUNG_PA = 2.0e11
RESTITUTION = 0.5


# the first lines of every deck of the laboratory: granular atoms, a closed box, SI units
PREAMBLE = """atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si"""


def grain_and_wall(friction_pp: float, friction_pw: float) -> str:
    """The contact properties of a deck of two atom types, the grains (1) and a wall (2): moduli, the
    restitution, the friction between grains and against the wall."""
    return f"""fix p1 all property/global youngsModulus peratomtype {YOUNG_PA} {WALL_YOUNG_PA}
fix p2 all property/global poissonsRatio peratomtype {POISSON} {POISSON}
fix p3 all property/global coefficientRestitution peratomtypepair 2 {' '.join([str(RESTITUTION)] * 4)}
fix p4 all property/global coefficientFriction peratomtypepair 2 {friction_pp} {friction_pw} {friction_pw} {friction_pw}"""


def material_arguments(p: argparse.ArgumentParser, radius_mm: float, ignored: tuple[str, ...] = ()) -> None:
    """The arguments every test of the laboratory takes: the powder's friction and grain radius, the
    specimen's seed and the work folder; `ignored` are the material's other properties, which the case
    hands to every test and this one has no use for (accepted, not used)."""
    p.add_argument("--friction-pp", type=float, default=0.5)
    p.add_argument("--friction-pw", type=float, default=0.5)
    p.add_argument("--radius-mm", type=float, default=radius_mm)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--work", type=Path, required=True)
    for name in ignored:
        p.add_argument(name, type=float, default=0.0)


def flat_plate(name: str, half_x: float, half_y: float) -> str:
    """An ASCII STL of a horizontal rectangle at z = 0 (two facets, normal up), centred on the origin."""
    c = [(-half_x, -half_y, 0.0), (half_x, -half_y, 0.0), (half_x, half_y, 0.0), (-half_x, half_y, 0.0)]
    lines = [f"solid {name}"]
    for a, b, d in ((c[0], c[1], c[2]), (c[0], c[2], c[3])):
        lines += ["facet normal 0 0 1", "outer loop"] + [f"vertex {p[0]:.6e} {p[1]:.6e} {p[2]:.6e}" for p in (a, b, d)]
        lines += ["endloop", "endfacet"]
    return "\n".join(lines + [f"endsolid {name}"]) + "\n"


def run_liggghts(work: Path, deck_name: str, text: str, files: dict[str, str]) -> None:
    """Write the deck and its files into `work` and run LIGGGHTS there (its screen output in log.txt)."""
    work.mkdir(parents=True, exist_ok=True)
    (work / deck_name).write_text(text)
    for name, content in files.items():
        (work / name).write_text(content)
    with open(work / "log.txt", "w") as log:
        subprocess.run(["liggghts", "-in", deck_name, "-screen", "/dev/null", "-log", "liggghts.log"], cwd=work,
                       stdout=log, stderr=subprocess.STDOUT, check=True)
