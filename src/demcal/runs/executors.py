"""Where solver runs execute: this machine's cores (default) or a Dask cluster.

The contract (as Optuna's samplers have one): an Executor takes jobs — (spec, store, study folder,
timeout) — and yields each job's RunResult as it completes; `workers` says how many run at once; it is
a context manager that frees what it started. The run itself is always `runner.execute`, so caching,
claims, failures-as-values and atomic writes are the same everywhere.

- LocalExecutor: threads that each wait on one solver process (the solver is the work; threads are
  enough to keep every core busy).
- DaskExecutor: `distributed` futures, one per job, on an existing scheduler (`--scheduler
  tcp://host:8786`, e.g. a dask-jobqueue SLURMCluster) or on a LocalCluster started here, bound to
  127.0.0.1 with no dashboard, one single-threaded worker process per core. Workers must see the
  study folder at the same path (a shared filesystem) and have demcal installed.
"""
from __future__ import annotations

import os
from abc import ABC, abstractmethod
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from ..core.result import RunResult
from ..core.spec import RunSpec
from ..errors import DemcalError
from .handlers import HANDLERS, MAX_CORRECTIONS
from .runner import execute, kill_all_running
from .store import Store

CONNECT_TIMEOUT_S = 10


@dataclass(frozen=True)
class Job:
    spec: RunSpec
    store: Store
    study_dir: Path | None
    timeout_s: float


def run_job(job: Job) -> RunResult:
    """One requested run, with the failure handlers' bounded corrections (runs/handlers.py)."""
    result = execute(job.spec, job.store, job.study_dir, job.timeout_s)
    if result.ok:
        return result
    original, history = result, []
    spec, timeout = job.spec, job.timeout_s
    while not result.ok and len(history) < MAX_CORRECTIONS and result.run_dir is not None:
        handler = next((h for h in HANDLERS if h.applies(result)), None)
        correction = handler.correct(spec, timeout, history) if handler else None
        if correction is None:
            break
        history.append({"handler": handler.name, "failed_key": result.key, "reason": result.failure.reason.name.lower(),
                        "message": result.failure.message, "change": correction.change})
        spec, timeout = correction.spec, correction.timeout_s
        result = execute(spec, job.store, job.study_dir, timeout)
    if history:
        result.corrections = history
        if (result.run_dir / "result.json").exists():
            job.store.save(result)
        if result.ok and original.key != result.key and (original.run_dir / "result.json").exists():
            original.corrected_by = result.key
            job.store.save(original)
    return result


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


class Executor(ABC):
    workers: int

    @abstractmethod
    def run(self, jobs: list[Job]) -> Iterator[tuple[int, RunResult]]:
        """Yield (index in jobs, result) as runs complete. On KeyboardInterrupt: stop what runs, re-raise."""

    def close(self) -> None:
        pass


class LocalExecutor(Executor):
    def __init__(self, workers: int | None = None):
        self.workers = workers or default_workers()

    def run(self, jobs):
        pool = ThreadPoolExecutor(max_workers=self.workers)
        try:
            futures = {pool.submit(run_job, job): i for i, job in enumerate(jobs)}
            for future in as_completed(futures):
                yield futures[future], future.result()
        except BaseException:  # Ctrl-C / SIGTERM: cancel what has not started, kill what runs
            pool.shutdown(wait=False, cancel_futures=True)
            kill_all_running()
            pool.shutdown(wait=True)
            raise
        pool.shutdown(wait=True)


class DaskExecutor(Executor):
    def __init__(self, scheduler: str | None = None, workers: int | None = None):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise DemcalError("--executor dask needs the Dask `distributed` package, an optional part of demcal: "
                              "pip install 'demcal[dask]' (or -e '.[dask]' in a checkout); nothing was run") from None
        self.cluster = None
        if scheduler:
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError, ValueError) as exc:  # no traceback for a mistyped address
                raise DemcalError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler there "
                                  f"({exc.__class__.__name__}: {exc}); nothing was run") from None
        else:
            self.cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1,
                                        processes=True, host="127.0.0.1", dashboard_address=None)
            self.client = Client(self.cluster)
        info = self.client.scheduler_info()
        self.workers = max(1, sum(w.get("nthreads", 1) for w in info.get("workers", {}).values()))

    def run(self, jobs):
        from distributed import as_completed as dask_completed
        # pure=False: a job is identified by its index here; the store dedupes by key on the workers
        futures = self.client.map(run_job, jobs, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for future in dask_completed(futures):
                yield index[future.key], future.result()
        except BaseException:
            self.client.cancel(futures)
            raise

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


class ExecutorChoice:
    """What the command line chose for this demcal process (`--executor`, `--scheduler`). A Dask
    executor is made once and kept for the whole command (a cluster per batch of runs would cost
    seconds each time); `close()` frees it when the command ends."""

    def __init__(self):
        self.kind, self.scheduler, self._kept = "local", None, None

    def get(self, workers: int | None) -> Executor:
        if self.kind == "local":
            return LocalExecutor(workers)
        if self._kept is None:
            self._kept = EXECUTORS[self.kind](self.scheduler, workers)
        return self._kept

    def close(self) -> None:
        if self._kept is not None:
            self._kept.close()
            self._kept = None


EXECUTORS = {"local": lambda scheduler, workers: LocalExecutor(workers), "dask": DaskExecutor}
CHOICE = ExecutorChoice()


def choose(kind: str = "local", scheduler: str | None = None) -> None:
    if kind not in EXECUTORS:
        raise ValueError(f"unknown executor '{kind}' (allowed: {', '.join(EXECUTORS)})")
    CHOICE.close()
    CHOICE.kind, CHOICE.scheduler = kind, scheduler
