"""Execution with real solvers: a SIGKILL of `demcal batch` and its resume, a Dask LocalCluster batch
equal to the local one, the failure handlers on runs made to fail their way, the failure limit of a
calibration, and no listening socket during a solver run."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, demcal, write_study

from demcal.runs.runner import processes_working_in

pytestmark = pytest.mark.solver

INCLINE_STUDY = """
[study]
name = "incline"

[material]
density_kg_m3 = 2500.0
poisson_ratio = 0.3
youngs_modulus_Pa = 5.0e6
particle_radius_m = 0.0015

[model]
contact_law = "hertz_mindlin"
effects = ["rolling_resistance"]

[parameters]
friction_pp = 0.5
friction_pw = { low = 0.2, high = 0.6 }
restitution_pp = 0.5
restitution_pw = 0.5
rolling_friction_pp = 0.0
rolling_friction_pw = { low = 0.0, high = 0.2 }

[[tests]]
name = "incline"
geometry = "inclined_plane"
solver = "liggghts"
timeout_s = 120

[tests.conditions]
angle_step_deg = 0.5
max_angle_deg = 35.0
HOLD
"""


def incline_study(tmp_path, name="incline", hold_time_s=0.02):
    return write_study(tmp_path / name, INCLINE_STUDY.replace("HOLD", f"hold_time_s = {hold_time_s}"))


def points_table(folder: Path, rows: list[tuple[float, float]]) -> Path:
    path = folder / "points.csv"
    path.write_text("friction_pw,rolling_friction_pw\n" + "".join(f"{a},{b}\n" for a, b in rows))
    return path


def read_results(path: Path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def sigkill_mid_run(args: list[str], store: Path, finished: int) -> None:
    """Start `demcal ARGS`, SIGKILL it once `finished` runs have completed and another is under way (its
    claim exists), and wait for it to end."""
    process = subprocess.Popen([sys.executable, "-m", "demcal.cli", *args], stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE)
    deadline = time.monotonic() + 600  # a wait for a state, not a time limit: a slow machine only waits longer

    def ready() -> bool:
        return len(list(store.glob("*/result.json"))) >= finished and bool(list(store.glob("*.claim")))
    while time.monotonic() < deadline and process.poll() is None and not ready():
        time.sleep(0.02)
    assert process.poll() is None, process.stderr.read().decode()
    process.send_signal(signal.SIGKILL)
    process.wait()


def test_sigkill_of_a_batch_loses_no_run_and_the_resume_repeats_none(tmp_path):
    study = incline_study(tmp_path, hold_time_s=0.06)  # about 2 s per run
    table = points_table(study, [(0.2 + 0.05 * i, 0.02 * i) for i in range(8)])
    store = study / "runs"
    sigkill_mid_run(["batch", str(study), "--table", str(table), "--workers", "1", "--quiet"], store, finished=2)
    time.sleep(1.0)
    assert processes_working_in(store) == [], "the solver outlived a SIGKILL of demcal"
    done = {p.parent.name: p.stat().st_mtime_ns for p in store.glob("*/result.json")}
    assert 2 <= len(done) < 8

    demcal("batch", str(study), "--table", str(table), "--workers", "2", "--quiet", check=True)
    rows = read_results(study / "batch" / "points-results.csv")
    assert len(rows) == 8 and all(r["ok"] == "True" for r in rows)
    cached = {r["key"] for r in rows if r["cached"] == "True"}
    assert cached == set(done), "every run completed before the kill is reused, and only those"
    assert {p.parent.name: p.stat().st_mtime_ns for p in store.glob("*/result.json") if p.parent.name in done} == done
    assert not list(store.glob("*.claim"))


def test_dask_local_cluster_batch_equals_the_local_batch(tmp_path):
    rows = [(0.3, 0.0), (0.4, 0.1), (0.5, 0.05)]
    local, dask = incline_study(tmp_path, "local"), incline_study(tmp_path, "dask")
    for folder, extra in ((local, []), (dask, ["--executor", "dask"])):
        demcal("batch", str(folder), "--table", str(points_table(folder, rows)), "--replicates", "2", "--workers",
               "2", "--quiet", *extra, check=True)
    a, b = (read_results(f / "batch" / "points-results.csv") for f in (local, dask))
    assert [r["key"] for r in a] == [r["key"] for r in b]
    for name in ("sliding_onset_angle_deg", "rolling_onset_angle_deg"):
        assert [r[name] for r in a] == [r[name] for r in b]
    assert all(r["ok"] == "True" and r["cached"] == "False" for r in b)


def _result_json(study: Path, key: str) -> dict:
    return json.loads((study / "runs" / key / "result.json").read_text())


def test_timeout_handler_retries_once_with_twice_the_time_then_gives_up(tmp_path):
    study = incline_study(tmp_path)
    text = (study / "study.toml").read_text().replace("timeout_s = 120", "timeout_s = 0.05")
    (study / "study.toml").write_text(text)
    result = demcal("run", str(study), "--test", "incline", "--json")
    out = json.loads(result.stdout)
    assert result.returncode == 1 and out["reason"] == "timeout"
    stored = _result_json(study, out["key"])
    assert [c["handler"] for c in stored["corrections"]] == ["longer_timeout"]
    assert "0.05 s -> 0.1 s" in stored["corrections"][0]["change"]


def test_halve_time_step_handler_fixes_a_run_that_loses_its_particle(tmp_path):
    """A study template that throws the drop test's sphere out of the domain whenever the time step is
    above 0.2 of the Rayleigh time: the real run loses its particle, the handler halves the step once."""
    from conftest import DROP_STUDY
    study = write_study(tmp_path / "drop", DROP_STUDY + "\n[tests.conditions]\ntimestep_rayleigh_fraction = 0.4\n"
                        "steps_per_contact = 20\n")
    template = (REPO / "src" / "demcal" / "templates" / "liggghts" / "drop_test.j2").read_text()
    template = template.replace("fix integrate ball nve/sphere", "fix integrate ball nve/sphere\n"
                                "{% if conditions.timestep_rayleigh_fraction > 0.2 %}velocity ball set 0 0 1000 "
                                "units box{% endif %}")
    (study / "templates" / "liggghts").mkdir(parents=True)
    (study / "templates" / "liggghts" / "drop_test.j2").write_text(template)
    result = demcal("run", str(study), "--test", "drop", "--json")
    out = json.loads(result.stdout)
    assert result.returncode == 0, result.stderr
    fixed = _result_json(study, out["key"])
    (correction,) = fixed["corrections"]
    assert correction["handler"] == "halve_time_step" and correction["reason"] in ("lost_particles", "solver_error")
    assert "timestep_rayleigh_fraction 0.4 -> 0.2" in correction["change"]
    assert _result_json(study, correction["failed_key"])["corrected_by"] == out["key"]
    again = json.loads(demcal("run", str(study), "--test", "drop", "--json").stdout)
    assert again["cached"] and again["key"] == out["key"]  # the failed spec now resolves to its fix


def test_a_calibration_whose_runs_keep_failing_stops_with_a_summary(tmp_path):
    study = incline_study(tmp_path)
    text = (study / "study.toml").read_text().replace("max_angle_deg = 35.0", "max_angle_deg = 2.0")
    text += ('\n[tests.measurements]\nsliding_onset_angle_deg = { value = 20.0, std = 0.5, n = 5 }\n\n'
             '[calibration]\nmethod = "least_squares"\ntargets = ["incline.sliding_onset_angle_deg"]\n')
    (study / "study.toml").write_text(text)
    result = demcal("calibrate", str(study), "--quiet")
    assert result.returncode == 1
    assert "stopped:" in result.stderr and "no_response" in result.stderr and "Traceback" not in result.stderr


def test_a_solver_flooding_its_output_is_stopped_and_the_head_kept(tmp_path):
    study = incline_study(tmp_path, hold_time_s=0.1)  # several seconds of thermo and tilt lines
    result = demcal("run", str(study), "--test", "incline", "--json", env={"DEMCAL_MAX_OUTPUT_MB": "0.002"})
    out = json.loads(result.stdout)
    assert result.returncode == 1 and out["reason"] == "output_flood", out
    stdout = Path(out["run_dir"]) / "stdout.txt"
    assert stdout.stat().st_size < 30000 and stdout.read_text().endswith("[demcal: output truncated]\n")


def _listening_inodes() -> set[str]:
    inodes = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if fields[3] == "0A":  # TCP_LISTEN
                inodes.add(fields[9])
    return inodes


def _socket_inodes(pid: int) -> set[str]:
    out = set()
    try:
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            target = os.readlink(fd)
            if target.startswith("socket:["):
                out.add(target[8:-1])
    except OSError:
        pass
    return out


@pytest.mark.parametrize("solver", ["yade", "liggghts"])
def test_no_listening_socket_during_a_solver_run(tmp_path, solver):
    from conftest import BENDING_STUDY
    if solver == "yade":
        study = write_study(tmp_path / "bending", BENDING_STUDY)
        test = "bending"
    else:
        study, test = incline_study(tmp_path, hold_time_s=0.06), "incline"
    process = subprocess.Popen([sys.executable, "-m", "demcal.cli", "run", str(study), "--test", test],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    samples = 0
    while process.poll() is None:
        for pid in processes_working_in(study / "runs"):
            sockets = _socket_inodes(pid)
            assert not sockets & _listening_inodes(), f"solver process {pid} listens on a socket"
            samples += 1
        time.sleep(0.05)
    assert process.returncode == 0
    assert samples > 0, "the solver process was never seen running"


@pytest.mark.slow
def test_a_calibration_killed_mid_stage_resumes_to_the_uninterrupted_summary(tmp_path):
    from test_calibrate_real import DROP_STUDY as CALIBRATION_STUDY
    study_text = CALIBRATION_STUDY.replace("MEASURED", "0.6")
    whole = write_study(tmp_path / "whole", study_text)
    expected = json.loads(demcal("calibrate", str(whole), "--json", "--workers", "1", check=True).stdout)

    killed = write_study(tmp_path / "killed", study_text)
    store = killed / "runs"
    sigkill_mid_run(["calibrate", str(killed), "--workers", "1", "--quiet"], store, finished=3)  # mid-screen
    done = {p.parent.name: p.stat().st_mtime_ns for p in store.glob("*/result.json")}

    resumed = json.loads(demcal("calibrate", str(killed), "--json", "--workers", "1", check=True).stdout)
    for part in ("screen", "ascent", "rsm", "calibrated", "verification"):
        assert resumed[part] == expected[part], part
    assert {k: p.stat().st_mtime_ns for k, p in ((d, store / d / "result.json") for d in done)} == done


def test_concurrent_liggghts_starts_do_not_break_each_other(tmp_path):
    """Open MPI's isolated singletons share one session directory unless each run has its own: with it
    shared, about 2 % of starts at 8 at once fail in orte_init. 240 starts at 8 at once, launched as a
    run is, must all print their line."""
    from concurrent.futures import ThreadPoolExecutor

    from demcal.runs.runner import launch
    from demcal.solvers import SOLVERS

    adapter = SOLVERS["liggghts"]
    folders = []
    for i in range(240):
        folder = tmp_path / f"r{i:03d}"
        folder.mkdir()
        (folder / adapter.input_file).write_text(f'print "DEMCAL started {i}"\n')
        folders.append(folder)
    with ThreadPoolExecutor(8) as pool:
        codes = list(pool.map(lambda f: launch(adapter.command(f), f, adapter.environment(f), 60)[0], folders))
    failed = [f.name for f, code in zip(folders, codes) if code != 0 or adapter.failure(f, code)]
    assert not failed, f"{len(failed)} of 240 starts failed: {(tmp_path / failed[0] / 'stderr.txt').read_text()[-400:]}"
    assert all(adapter.parse(f).values["started"] == i for i, f in enumerate(folders))
    assert not any(any(f.glob("ompi.*")) for f in folders)  # Open MPI removed its session directories


def test_a_yade_run_leaves_no_temporary_folder_behind(tmp_path):
    # YADE makes /tmp/yade-XXXXXX when its module loads and never removes it; the adapter's launcher does,
    # also when the script fails
    from demcal.solvers import SOLVERS
    adapter = SOLVERS["yade"]
    for body, code in (("", 0), ("raise RuntimeError('the script fails')\n", 1)):
        (tmp_path / adapter.input_file).write_text("import sys\nfrom yade import *\n"
                                                   "print('TMP', O.tmpFilename(), sys.argv)\n" + body)
        out = subprocess.run(adapter.command(tmp_path), cwd=tmp_path, capture_output=True, text=True, timeout=120,
                             env={**os.environ, **adapter.environment(tmp_path)})
        assert out.returncode == code, out.stderr
        line = next(v for v in out.stdout.splitlines() if v.startswith("TMP "))
        folder = Path(line.split()[1]).parent
        assert folder.name.startswith("yade-") and not folder.exists(), line
        assert f"['{adapter.input_file}']" in line
        assert ("the script fails" in out.stderr) == bool(code)


def test_a_yade_run_killed_at_its_timeout_leaves_no_temporary_folder_behind(tmp_path):
    # a kill runs no exit handler: the runner's cleanup after the launch removes the folder YADE named
    from demcal.runs.runner import launch
    from demcal.solvers import SOLVERS
    from demcal.solvers.yade import TMP_NOTE
    adapter = SOLVERS["yade"]
    (tmp_path / adapter.input_file).write_text("import time\nfrom yade import *\nprint('TMP', O.tmpFilename())\n"
                                               "time.sleep(600)\n")
    code, wall = launch(adapter.command(tmp_path), tmp_path, adapter.environment(tmp_path), 20)
    assert code is None and wall < 60  # killed at the timeout
    folder = Path((tmp_path / TMP_NOTE).read_text())
    assert folder.name.startswith("yade-") and folder.is_dir()  # the kill left it, as before
    adapter.cleanup(tmp_path)
    assert not folder.exists() and not (tmp_path / TMP_NOTE).exists()
    adapter.cleanup(tmp_path)  # nothing to remove: still no error
