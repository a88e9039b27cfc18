"""Run one specification: cache lookup, render, launch in its own process group, parse, store.

Every outcome is a RunResult; solver crashes, timeouts, lost particles and NaNs become failures
with a reason code, never exceptions that end a study. Only Ctrl-C propagates (after the solver's
whole process tree has been killed and its directory marked incomplete).
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import jinja2

from .. import templating
from ..core.curve import Curve
from ..core.failures import Failure, Reason
from ..core.result import RunResult
from ..core.spec import RunSpec, run_key
from ..geometries import GEOMETRIES, ResponseError
from ..numbers import NotANumber
from ..solvers import SOLVERS
from ..solvers.base import tail
from .snapshots import write_series
from .store import CorruptRun, Store

STDOUT, STDERR = "stdout.txt", "stderr.txt"
INCOMPLETE = "INCOMPLETE"


_RUNNING: set[subprocess.Popen] = set()  # solver processes started by this demcal process
_RUNNING_LOCK = threading.Lock()


_STOPPING = threading.Event()  # set when demcal itself is being stopped


def kill_all_running() -> int:
    """Kill every solver process group still running (Ctrl-C or SIGTERM of demcal); returns how many.
    Their run directories stay without result.json, so the next call runs them again."""
    _STOPPING.set()
    with _RUNNING_LOCK:
        running = list(_RUNNING)
    for process in running:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return len(running)


def processes_working_in(folder: Path) -> list[int]:
    """PIDs of the processes whose working directory is inside `folder` (Linux /proc): the solvers started
    in a store, which must not outlive demcal (the tests and the execution benchmark look for them)."""
    found, inside = [], str(Path(folder).resolve())
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if inside in os.readlink(entry / "cwd"):
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def _kill_group(process: subprocess.Popen) -> None:
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    process.wait()


def _non_finite(responses: dict) -> list[str]:
    bad = []
    for name, value in responses.items():
        values = value.y + value.x if isinstance(value, Curve) else (value,)
        if any(not math.isfinite(v) for v in values):
            bad.append(name)
    return bad


MAX_OUTPUT_BYTES = int(float(os.environ.get("DEMCAL_MAX_OUTPUT_MB", "500")) * 1e6)  # per stdout/stderr file
OUTPUT_CHECK_S = 1.0
OUTPUT_FLOOD = -1000  # launch's code for "killed: the solver flooded its output"
SETPRIV = shutil.which("setpriv")  # util-linux: the solver dies with demcal, even on a SIGKILL of demcal
# The parent-death signal is set in the child after the fork; a demcal killed before that leaves an orphan
# nobody signals. prctl(2) says to check the parent afterwards: the shell execs the solver only if its parent
# is still the demcal process that started it.
PARENT_GUARD = 'if [ "$PPID" != "$1" ]; then exit 137; fi; shift; exec "$@"'


def guarded(argv: list[str], parent_pid: int) -> list[str]:
    """argv wrapped so that it dies with process `parent_pid`, even on a SIGKILL of it at any moment."""
    if not SETPRIV:
        return argv
    return [SETPRIV, "--pdeathsig", "KILL", "--", "/bin/sh", "-c", PARENT_GUARD, "sh", str(parent_pid), *argv]


def launch(argv: list[str], run_dir: Path, env_extra: dict[str, str], timeout_s: float) -> tuple[int | None, float]:
    """Start argv in run_dir in a new session; return (exit code or None on timeout, wall seconds).
    Its own session lets a timeout kill the whole tree; the parent-death signal (setpriv, Linux) kills it
    if demcal itself is killed with SIGKILL, which no handler can catch."""
    env = {**os.environ, **env_extra}
    argv = guarded(argv, os.getpid())
    if _STOPPING.is_set():  # demcal is being stopped: start nothing new
        raise KeyboardInterrupt
    start = time.monotonic()
    with open(run_dir / STDOUT, "wb") as out, open(run_dir / STDERR, "wb") as err:
        process = subprocess.Popen(argv, cwd=run_dir, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                   env=env, start_new_session=True)
        with _RUNNING_LOCK:
            _RUNNING.add(process)
        try:
            code = None
            while code is None:  # wait, watching the time and the size of the output files
                left = timeout_s - (time.monotonic() - start)
                if left <= 0:
                    _kill_group(process)
                    return None, time.monotonic() - start
                try:
                    code = process.wait(timeout=min(left, OUTPUT_CHECK_S))
                except subprocess.TimeoutExpired:
                    if max((run_dir / STDOUT).stat().st_size, (run_dir / STDERR).stat().st_size) > MAX_OUTPUT_BYTES:
                        _kill_group(process)
                        for name in (STDOUT, STDERR):  # keep the head, drop the flood
                            path = run_dir / name
                            with open(path, "rb") as handle:
                                head = handle.read(20000)
                            path.write_bytes(head + b"\n[demcal: output truncated]\n")
                        return OUTPUT_FLOOD, time.monotonic() - start
        except BaseException:  # Ctrl-C or a kill of demcal: take the solver tree down with us
            _kill_group(process)
            (run_dir / INCOMPLETE).write_text("interrupted before the solver finished\n")
            raise
        finally:
            with _RUNNING_LOCK:
                _RUNNING.discard(process)
    if code < 0 and not (run_dir / INCOMPLETE).exists() and _STOPPING.is_set():
        (run_dir / INCOMPLETE).write_text("stopped with demcal before the solver finished\n")
    return code, time.monotonic() - start


def _refresh(stored: RunResult, spec: RunSpec, adapter, geometry) -> RunResult:
    """Responses are re-extracted from the stored raw output on every cache hit, for the spec asked for
    (two specs that render the same files share one run): an improved extractor must not be hidden by
    old values."""
    stored.cached = True
    stored.spec = spec
    try:
        responses = geometry.responses(adapter.parse(stored.run_dir), spec)
    except Exception:  # raw output gone or no longer readable: keep what was recorded
        return stored
    if not _non_finite(responses):
        stored.responses = responses
    return stored


def render_files(spec: RunSpec, study_dir: Path | None) -> dict[str, str]:
    adapter, geometry = SOLVERS[spec.solver], GEOMETRIES[spec.geometry]
    return adapter.render(spec, templating.environment(spec.solver, study_dir), geometry)


def solver_version(spec: RunSpec) -> str:
    return f"{spec.solver} {SOLVERS[spec.solver].version()}"


def spec_key(spec: RunSpec, study_dir: Path | None) -> str:
    """The run key a spec would get: rendered (cheap, deterministic), then hashed."""
    return run_key(render_files(spec, study_dir), solver_version(spec))


def execute(spec: RunSpec, store: Store, study_dir: Path | None, timeout_s: float = 3600.0) -> RunResult:
    """Render, look the files' key up in the store, and run only when no finished run has that key."""
    adapter, geometry = SOLVERS[spec.solver], GEOMETRIES[spec.geometry]
    version = solver_version(spec)
    warnings: list[str] = []
    previous: list[dict] = []
    key = "unrendered-" + spec.digest()  # until the files exist there is no run key

    def finish(failure: Failure | None, responses: dict | None = None, wall: float = 0.0,
               save: bool = True) -> RunResult:
        result = RunResult(key=key, spec=spec, solver_version=version, responses=responses or {},
                           failure=failure, wall_time_s=wall, run_dir=store.run_dir(key) if save else None,
                           warnings=warnings, previous_failures=previous)
        if failure is None:
            result.warnings.extend(geometry.warnings(result.responses))
        if save:
            store.save(result)
        return result

    try:
        files = render_files(spec, study_dir)
    except (NotANumber, TypeError, ResponseError, jinja2.TemplateError) as exc:
        return finish(Failure(Reason.RENDER_ERROR, f"could not render the input: {exc}"), save=False)
    key = run_key(files, version)
    try:
        stored = store.load(key)
    except CorruptRun as exc:
        moved = store.quarantine(key)
        warnings.append(f"damaged run directory moved to {moved}: {exc}")
        stored = None
    if stored is not None and stored.ok:
        return _refresh(stored, spec, adapter, geometry)
    if stored is not None and stored.corrected_by:  # a failure handler fixed it before: use the fix
        try:
            fixed = store.load(stored.corrected_by)
        except CorruptRun:
            fixed = None
        if fixed is not None and fixed.ok:
            return _refresh(fixed, fixed.spec, adapter, geometry)
    if stored is not None:  # a failed earlier attempt: run again, keep its reason
        previous = stored.previous_failures + [stored.failure.to_json()]

    missing = adapter.unavailable()
    if missing:
        return finish(Failure(Reason.SOLVER_NOT_FOUND, missing), save=False)
    try:
        with store.claim(key, timeout_s) as claim:
            if claim.result is not None:  # another process ran it while we waited for its claim
                return _refresh(claim.result, spec, adapter, geometry)
            return _run(spec, store, timeout_s, key, version, adapter, geometry, files, finish)
    except TimeoutError as exc:  # another live process holds the claim for longer than the run may take
        return finish(Failure(Reason.TIMEOUT, str(exc)), save=False)


def _run(spec, store, timeout_s, key, version, adapter, geometry, files, finish) -> RunResult:
    """Launch the rendered input (under the run's claim) and turn every outcome into a RunResult."""
    run_dir = store.prepare(key, spec, version, files)
    try:
        code, wall = launch(adapter.command(run_dir), run_dir, adapter.environment(run_dir), timeout_s)
    finally:
        adapter.cleanup(run_dir)
    if code is None:
        return finish(Failure(Reason.TIMEOUT, f"no result after {timeout_s:g} s; process group killed",
                              tail(run_dir / STDOUT)), wall=wall)
    if code == OUTPUT_FLOOD:
        return finish(Failure(Reason.OUTPUT_FLOOD, f"killed: the solver wrote more than {MAX_OUTPUT_BYTES / 1e6:g} MB "
                              "of output (DEMCAL_MAX_OUTPUT_MB); the first lines are kept",
                              tail(run_dir / STDERR)), wall=wall)
    failure = adapter.failure(run_dir, code)
    if failure:
        return finish(failure, wall=wall)
    try:
        raw = adapter.parse(run_dir)
    except (OSError, ValueError) as exc:
        reason = Reason.MISSING_OUTPUT if isinstance(exc, OSError) else Reason.PARSE_ERROR
        return finish(Failure(reason, f"solver output unusable: {exc}", tail(run_dir / STDOUT)), wall=wall)
    try:
        responses = geometry.responses(raw, spec)
    except ResponseError as exc:
        return finish(Failure(Reason[exc.reason.upper()], str(exc), tail(run_dir / STDOUT)), wall=wall)
    except (ValueError, KeyError, IndexError, OSError) as exc:  # unreadable output is the run's failure
        return finish(Failure(Reason.PARSE_ERROR, f"cannot extract responses: {exc.__class__.__name__}: {exc}",
                              tail(run_dir / STDOUT)), wall=wall)
    bad = _non_finite(responses)
    if bad:
        return finish(Failure(Reason.NON_FINITE_RESPONSE, f"non-finite values in {', '.join(bad)}"),
                      responses, wall)
    write_series(run_dir)  # snapshots = N: one time series for ParaView
    return finish(None, responses, wall)
