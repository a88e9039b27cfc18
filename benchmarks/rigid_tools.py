"""Rigid loading tools against beam theory and against the particle tools (YADE three-point bending).

One elastic bonded beam (bonds too strong to break) is bent at two spans, with the supports and the
punch as the beam's own particles (tools = "particles") and as rigid bars (tools = "rigid"). For each
tool type the modulus is measured at the long span from Euler-Bernoulli, k = 48 E I / S^3, and used to
predict the stiffness at the short span; the printed ratio measured / predicted is the beam-theory
check (goal: within 10 %). Both spans are slender (S / h >= 10), so shear deformation stays a few %.
The two tool types are compared span by span. Results are written to benchmarks/results/rigid_tools.json.

    .venv/bin/python benchmarks/rigid_tools.py [--spans 60,40] [--workers 2]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from demcal.runs.runner import execute
from demcal.study import load

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "rigid_tools.json"
HEIGHT_MM, WIDTH_MM = 3.0, 3.0


def study_text(spans: list[float], length_mm: float) -> str:
    text = textwrap.dedent("""
    [study]
    name = "rigid-tools-beam"
    [material]
    density_kg_m3 = 2200.0
    poisson_ratio = 0.26
    youngs_modulus_Pa = 1.0e9
    particle_radius_m = 0.0005
    [model]
    contact_law = "cohesive_frictional"
    effects = ["bonds"]
    [parameters]
    friction_pp = 0.5
    friction_pw = 0.3
    bond_normal_strength_Pa = 1.0e10
    bond_shear_strength_Pa = 1.0e10
    """)
    for tools in ("particles", "rigid"):
        for span in spans:
            # deflection and speed scale with span^2 so that every test reaches a similar strain, and the
            # loading lasts several periods of the beam's first mode (quasi-static; checked below)
            deflection = 0.6 * (span / 60.0) ** 2
            text += textwrap.dedent(f"""
            [[tests]]
            name = "{tools}_{span:g}"
            geometry = "three_point_bending"
            solver = "yade"
            timeout_s = 3000
            [tests.conditions]
            tools = "{tools}"
            beam_length_mm = {length_mm!r}
            beam_width_mm = {WIDTH_MM!r}
            beam_height_mm = {HEIGHT_MM!r}
            span_mm = {span!r}
            punch_speed_m_s = {0.005 * (span / 60.0) ** 2!r}
            density_scaling = 10.0
            numerical_damping = 0.5
            max_deflection_mm = {deflection!r}
            stop_force_fraction = 0.0
            """)
    return text


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--spans", default="60,40", help="spans in mm, the longest first (default 60,40)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--work", type=Path, default=None, help="study folder (default: a temporary one)")
    args = p.parse_args()
    spans = [float(s) for s in args.spans.split(",")]
    folder = args.work or Path(tempfile.mkdtemp(prefix="rigid-tools-"))
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "study.toml").write_text(study_text(spans, max(spans) + 4.0))
    study = load(folder)
    names = list(study.tests)
    with ThreadPoolExecutor(args.workers) as pool:
        results = dict(zip(names, pool.map(lambda n: execute(study.spec(n, None, 1), study.store, study.folder,
                                                             3000.0), names)))
    inertia_mm4 = WIDTH_MM * HEIGHT_MM**3 / 12.0
    record = {"spans_mm": spans, "beam_mm": [max(spans) + 4.0, WIDTH_MM, HEIGHT_MM], "tools": {}}
    print(f"{'tools':10s} {'span mm':>8s} {'k N/mm':>9s} {'E_eff MPa':>10s} {'predicted k':>12s} "
          f"{'measured/predicted':>19s} {'quasi-static':>13s}")
    for tools in ("particles", "rigid"):
        rows = {}
        for span in spans:
            r = results[f"{tools}_{span:g}"]
            if not r.ok:
                print(f"{tools} {span:g}: failed: {r.failure}")
                return 1
            rows[span] = {"k_N_mm": r.responses["elastic_slope_N_mm"],
                          "quasi_static_ratio": r.responses["quasi_static_ratio"], "run": r.key}
        long = spans[0]
        e_mpa = rows[long]["k_N_mm"] * long**3 / (48.0 * inertia_mm4)  # N/mm^2 = MPa
        for span in spans:
            predicted = 48.0 * e_mpa * inertia_mm4 / span**3
            rows[span].update({"E_eff_MPa_from_long_span": e_mpa, "k_predicted_N_mm": predicted,
                               "measured_over_predicted": rows[span]["k_N_mm"] / predicted})
            print(f"{tools:10s} {span:8g} {rows[span]['k_N_mm']:9.4g} {e_mpa:10.4g} {predicted:12.4g} "
                  f"{rows[span]['measured_over_predicted']:19.3f} {rows[span]['quasi_static_ratio']:13.3f}")
        record["tools"][tools] = {f"{s:g}": v for s, v in rows.items()}
    print()
    for span in spans:
        ratio = record["tools"]["rigid"][f"{span:g}"]["k_N_mm"] / record["tools"]["particles"][f"{span:g}"]["k_N_mm"]
        record.setdefault("rigid_over_particles", {})[f"{span:g}"] = ratio
        print(f"span {span:g} mm: stiffness rigid / particle tools = {ratio:.3f}")
    record["demcal_commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                             cwd=HERE).stdout.strip()
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(record, indent=1) + "\n")
    print(f"written: {RESULTS.relative_to(HERE.parent)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
