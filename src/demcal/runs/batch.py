"""Run many specifications at once through the chosen executor (this machine's cores by default, or
Dask). Identical specifications run once. A progress bar on terminals shows done / cached / running /
failed and an ETA; `verbose` prints one line per completed run instead."""
from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

from ..core.result import RunResult
from ..core.spec import RunSpec
from ..errors import DemcalError
from .executors import CHOICE, Job
from .store import Store

VERBOSE = {"on": False}  # `demcal --verbose`


class TooManyFailures(DemcalError):
    """A calibration (or comparison) whose runs keep failing stops with a summary, not a wall of errors."""


def check_failure_limit(results: list[RunResult], label: str, max_failed_fraction: float) -> None:
    distinct = {r.key: r for r in results}
    failed = [r for r in distinct.values() if not r.ok]
    if len(failed) >= 2 and len(failed) > max_failed_fraction * len(distinct):
        reasons = Counter(r.failure.reason.name.lower() for r in failed)
        example = failed[0]
        raise TooManyFailures(
            f"{label}: {len(failed)} of {len(distinct)} runs failed (limit: {max_failed_fraction:.0%}; "
            f"[calibration] max_failed_fraction): " + ", ".join(f"{n} x {r}" for r, n in reasons.most_common())
            + f". First: {example.failure} (run {example.run_dir}). Completed runs are kept.")


def run_many(specs: list[RunSpec], store: Store, study_dir: Path, timeouts: list[float],
             workers: int | None = None, label: str = "runs", quiet: bool = False) -> list[RunResult]:
    unique: dict[str, tuple[RunSpec, float]] = {}
    for spec, timeout in zip(specs, timeouts):
        unique.setdefault(spec.canonical(), (spec, timeout))
    order = list(unique)
    jobs = [Job(spec, store, study_dir, timeout) for spec, timeout in unique.values()]
    results: dict[str, RunResult] = {}
    show = sys.stderr.isatty() and not quiet and not VERBOSE["on"]
    progress = None
    counts = {"cached": 0, "failed": 0, "ran": 0}
    executor = CHOICE.get(workers)
    if show:
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
        progress = Progress(TextColumn(f"{label}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                            TextColumn("{task.fields[status]}"), TimeRemainingColumn(), transient=True)
        progress.start()
        task = progress.add_task(label, total=len(jobs), status="")
    try:
        for i, result in executor.run(jobs):
            results[order[i]] = result
            counts["cached" if result.cached else ("failed" if not result.ok else "ran")] += 1
            running = min(executor.workers, len(jobs) - len(results))
            if progress:
                progress.update(task, advance=1, status=f"ran {counts['ran']} cached {counts['cached']} "
                                                        f"running {running} failed {counts['failed']}")
            elif VERBOSE["on"] and not quiet:
                state = "cached" if result.cached else ("FAILED " + str(result.failure) if not result.ok else "ran")
                print(f"{label}: {result.key} {result.spec.geometry} seed {result.spec.seed}: {state} "
                      f"[{result.wall_time_s:.1f} s] ({len(results)}/{len(jobs)})", file=sys.stderr)
    finally:
        if progress:
            progress.stop()
    return [results[spec.canonical()] for spec in specs]
