"""Settling by the kinetic-energy criterion versus a fixed simulated duration (angle of repose).

For three materials (no rolling resistance, rolling resistance, cohesion) the lifting-cylinder test
runs once with settle_mode = kinetic_energy; then every case runs again with settle_mode =
fixed_time, the fixed time being --fixed-factor (default 4) x the longest settling stage any case
needed, so that it is long enough for every case, as a user without the criterion must choose it;
the fixed-time heap is the settled reference for the angle. Prints solver steps,
wall time and repose angle side by side, and the steps ratio (goal: at most 0.5) and the angle
difference (goal: within 0.5 deg).

    .venv/bin/python benchmarks/settling.py [--particles 1000] [--seeds 1] [--settle-speed 0.005]
                                            [--fixed-factor 4]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import textwrap
from pathlib import Path

from demcal.runs.runner import execute
from demcal.study import load
from studies import GLASS_BEADS, hertz_mindlin

MATERIALS = {
    "no rolling resistance": ("[]", ""),
    "rolling resistance 0.2": ('["rolling_resistance"]', "rolling_friction_pp = 0.2\nrolling_friction_pw = 0.2\n"),
    "cohesion 3e4 J/m3": ('["cohesion"]', "cohesion_energy_density_J_m3 = 3.0e4\n"),
}


def study_text(effects: str, extra: str, particles: int, mode: str, settle_time: float, speed: float) -> str:
    return GLASS_BEADS + hertz_mindlin(effects) + textwrap.dedent("""
    [parameters]
    friction_pp = 0.5
    friction_pw = 0.5
    restitution_pp = 0.5
    restitution_pw = 0.5
    """) + extra + textwrap.dedent(f"""
    [[tests]]
    name = "repose"
    geometry = "angle_of_repose"
    solver = "liggghts"
    [tests.conditions]
    particle_count = {particles}
    cylinder_radius_mm = 15.0
    lift_speed_m_s = 0.05
    settle_mode = "{mode}"
    settle_max_time_s = {settle_time!r}
    settle_speed_m_s = {speed!r}
    """)


def run(folder: Path, text: str, seed: int):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "study.toml").write_text(text)
    study = load(folder)
    spec = study.spec("repose", seed=seed)
    result = execute(spec, study.store, folder, 3600)
    if not result.ok:
        sys.exit(f"{folder.name}: {result.failure}")
    raw = {k: float(v) for k, v in (line.split()[1:3] for line in
           (result.run_dir / "log.liggghts").read_text().splitlines() if line.startswith("DEMCAL "))}
    dt = float(next(line.split()[1] for line in (result.run_dir / "in.liggghts").read_text().splitlines()
                    if line.startswith("timestep ")))
    stages = (raw["fill_steps"] * dt, (raw["steps"] - raw["lift_end_steps"]) * dt)
    return result, stages


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--particles", type=int, default=1000)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--settle-speed", type=float, default=0.005, help="settle_speed_m_s of the KE criterion")
    parser.add_argument("--fixed-factor", type=float, default=4.0)
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="demcal-settling-"))
    rows = []
    criterion = {}
    for name, (effects, extra) in MATERIALS.items():
        for seed in range(1, args.seeds + 1):
            folder = root / f"ke-{len(criterion)}"
            criterion[(name, seed)] = run(folder, study_text(effects, extra, args.particles, "kinetic_energy", 10.0,
                                                                 args.settle_speed), seed)
    longest = max(max(stages) for _, stages in criterion.values())
    fixed_time = round(args.fixed_factor * longest, 3)
    print(f"KE criterion: rms speed < {args.settle_speed} m/s; longest settling stage {longest:.3f} s; "
          f"fixed time per stage: {fixed_time} s")
    for i, ((name, seed), (ke, _)) in enumerate(criterion.items()):
        effects, extra = MATERIALS[name]
        fixed, _ = run(root / f"fixed-{i}", study_text(effects, extra, args.particles, "fixed_time", fixed_time,
                                                                  args.settle_speed), seed)
        rows.append((name, seed, ke, fixed))
    print(f"\n{'material':26s} {'seed':>4s} {'KE steps':>10s} {'fixed steps':>12s} {'ratio':>6s} "
          f"{'KE wall s':>9s} {'fixed wall s':>12s} {'KE angle':>9s} {'fixed angle':>11s} {'diff':>6s}")
    ratios, diffs = [], []
    for name, seed, ke, fixed in rows:
        ks, fs = ke.responses["solver_steps"], fixed.responses["solver_steps"]
        ka, fa = ke.responses["angle_of_repose_deg"], fixed.responses["angle_of_repose_deg"]
        ratios.append(ks / fs)
        diffs.append(abs(ka - fa))
        print(f"{name:26s} {seed:4d} {ks:10.0f} {fs:12.0f} {ks / fs:6.2f} {ke.wall_time_s:9.1f} "
              f"{fixed.wall_time_s:12.1f} {ka:9.2f} {fa:11.2f} {ka - fa:6.2f}")
    print(f"\nmedian steps ratio (KE / fixed): {statistics.median(ratios):.2f} (goal <= 0.5); "
          f"largest angle difference {max(diffs):.2f} deg (goal <= 0.5)")
    print("\nper material (means over seeds; a single seed's difference is dominated by seed scatter, because\n"
          "stopping earlier changes the state every later stage starts from):")
    for name in MATERIALS:
        ke = [r[2].responses["angle_of_repose_deg"] for r in rows if r[0] == name]
        fx = [r[3].responses["angle_of_repose_deg"] for r in rows if r[0] == name]
        spread = statistics.stdev(ke + fx) if len(ke) > 1 else float("nan")
        print(f"  {name:26s} KE {statistics.mean(ke):6.2f}  fixed {statistics.mean(fx):6.2f}  "
              f"difference {statistics.mean(ke) - statistics.mean(fx):+5.2f} deg  (seed std {spread:.2f})")


if __name__ == "__main__":
    main()
