"""Wall time and heap of the lifting-cylinder test with square wall elements against elongated ones.

The cylinder's side wall is the same surface however many coplanar rows it is cut into; only the
number of triangles changes, and LIGGGHTS updates every triangle of a moving mesh at every step.
This runs the same heaps (two cylinder sizes, K seeds) with the wall cut into square elements
(aspect 1) and with the shipped elongated ones (geometries.common.MAX_ASPECT), alternating the two so
that the machine's load falls on both alike, and prints the median wall time of each, their ratio, and
the heaps' angle and height with each mesh (mean, seed std, and the difference with its standard error),
which should agree within the seed scatter.

    .venv/bin/python benchmarks/heap_mesh.py [--seeds 4]

Writes benchmarks/results/heap_mesh.json (each run's record as it finishes).
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import textwrap
from pathlib import Path

from demcal.geometries import common
from demcal.runs.runner import execute
from demcal.study import load

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "heap_mesh.json"
HEAPS = {"small": (200, 13.0), "large": (700, 24.0)}  # particles, cylinder radius in mm (the CI diagnosis case's)
STUDY = textwrap.dedent("""
    [material]
    density_kg_m3 = 2500.0
    poisson_ratio = 0.3
    youngs_modulus_Pa = 5.0e6
    particle_radius_m = 0.002
    [wall]
    density_kg_m3 = 7850.0
    poisson_ratio = 0.3
    youngs_modulus_Pa = 2.0e11
    [model]
    contact_law = "hertz_mindlin"
    effects = []
    [parameters]
    friction_pp = 0.6
    friction_pw = 0.6
    restitution_pp = 0.5
    restitution_pw = 0.5
    """)
HEAP = textwrap.dedent("""
    [[tests]]
    name = "{name}"
    geometry = "angle_of_repose"
    solver = "liggghts"
    timeout_s = 900
    [tests.conditions]
    particle_count = {particles}
    cylinder_radius_mm = {radius}
    lift_speed_m_s = 0.1
    timestep_rayleigh_fraction = 0.2
    """)


def _summary(values: list[float]) -> tuple[float, float]:
    return statistics.mean(values), (statistics.stdev(values) if len(values) > 1 else float("nan"))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=4)
    a = p.parse_args()
    shipped = common.MAX_ASPECT
    meshes = {"square": 1.0, "shipped": shipped}
    folder = Path(tempfile.mkdtemp(prefix="demcal-heap-mesh-"))
    (folder / "study.toml").write_text(STUDY + "".join(
        HEAP.format(name=name, particles=n, radius=r) for name, (n, r) in HEAPS.items()))
    study = load(folder)
    records = []
    for seed in range(1, a.seeds + 1):
        for heap in HEAPS:
            for mesh, aspect in meshes.items():
                common.MAX_ASPECT = aspect  # read when the wall is written, so it sets this run's mesh
                result = execute(study.spec(heap, seed=seed), study.store, folder, 900)
                if not result.ok:
                    print(f"{heap} seed {seed} {mesh}: {result.failure}", file=sys.stderr)
                    return 1
                stl = (result.run_dir / "cylinder.stl").read_text()
                records.append({"heap": heap, "seed": seed, "mesh": mesh, "max_aspect": aspect,
                                "triangles": stl.count("endfacet"), "wall_time_s": result.wall_time_s,
                                "angle_of_repose_deg": result.responses["angle_of_repose_deg"],
                                "heap_height_mm": result.responses["heap_height_mm"]})
                OUT.write_text(json.dumps(records, indent=1) + "\n")
                r = records[-1]
                print(f"{heap:5s} seed {seed} {mesh:7s} {r['triangles']:5d} triangles {r['wall_time_s']:6.1f} s "
                      f"angle {r['angle_of_repose_deg']:5.1f} deg height {r['heap_height_mm']:5.1f} mm", flush=True)
    common.MAX_ASPECT = shipped
    print(f"\n{'heap':5s} {'mesh':7s} {'triangles':>9s} {'median s':>8s} {'angle deg':>15s} {'height mm':>15s}")
    for heap in HEAPS:
        rows = {m: [r for r in records if r["heap"] == heap and r["mesh"] == m] for m in meshes}
        for mesh, rs in rows.items():
            angle, height = (_summary([r[k] for r in rs]) for k in ("angle_of_repose_deg", "heap_height_mm"))
            print(f"{heap:5s} {mesh:7s} {rs[0]['triangles']:9d} {statistics.median(r['wall_time_s'] for r in rs):8.1f} "
                  f"{angle[0]:7.2f} ± {angle[1]:5.2f} {height[0]:7.2f} ± {height[1]:5.2f}")
        ratio = statistics.median(r["wall_time_s"] for r in rows["square"]) / statistics.median(
            r["wall_time_s"] for r in rows["shipped"])
        for k in ("angle_of_repose_deg", "heap_height_mm"):
            (m1, s1), (m2, s2) = (_summary([r[k] for r in rows[m]]) for m in meshes)
            se = math.hypot(s1, s2) / math.sqrt(a.seeds)
            print(f"  {heap} {k}: shipped - square {m2 - m1:+.2f} ± {se:.2f} (standard error)")
        print(f"  {heap} wall time, median square / median shipped: {ratio:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
