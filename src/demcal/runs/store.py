"""The content-hash store: one directory per run key under the study's `runs/` folder.

A directory holds spec.json (written before the solver starts: the spec, the solver version and the
list of input files), the rendered input, the solver's stdout/stderr/log and raw outputs, and
result.json (written last, atomically). A run is complete when result.json exists. A directory whose
input files do not hash to its name, or whose spec.json or result.json cannot be read whole, is
corrupt: reported and moved aside, never used.
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import threading
import time
from pathlib import Path

from ..core.fileio import atomic_write, output_folder
from ..core.result import RunResult
from ..core.spec import RunSpec, run_key


class CorruptRun(Exception):
    pass


CLAIM_WRITE_S = 10.0  # s: an unreadable claim older than this has no live writer
CLAIM_POLL_S = 0.5


class Claim:
    """`runs/<key>.claim`, created exclusively (O_EXCL: atomic on local and NFSv3+ filesystems) before a
    run starts and removed when it ends, so two processes or Dask workers sharing a store never run one
    key at once. A claim whose process is gone (same host, dead pid: a SIGKILL) is stale and taken over.
    Waiting on a live claim ends when the other process's result appears (`result`) or its claim goes."""

    def __init__(self, store: "Store", key: str, timeout_s: float):
        self.store, self.key, self.timeout_s = store, key, timeout_s
        self.path = store.root / f"{key}.claim"
        self.result: RunResult | None = None
        self.held = False

    def _owner_alive(self) -> bool:
        try:
            host, pid = self.path.read_text().split()[:2]
        except FileNotFoundError:
            return True  # released just now: the next attempt takes it
        except (OSError, ValueError):
            # unreadable or empty (a claim from before claims were written whole): its writer is gone
            # once it is older than any write takes
            try:
                return time.time() - self.path.stat().st_mtime < CLAIM_WRITE_S
            except FileNotFoundError:
                return True
        if host != socket.gethostname():
            return True
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            return False
        except (PermissionError, ValueError):
            return True
        return True

    def _create(self) -> None:
        """Make the claim whole or not at all: write a private file, then hard-link it to the claim's
        name (atomic, and FileExistsError when another holds it), so a kill never leaves an empty claim."""
        private = self.path.with_name(f".{self.path.name}.{os.getpid()}.{threading.get_ident()}")
        private.write_text(f"{socket.gethostname()} {os.getpid()} {time.time():.0f}\n")
        try:
            os.link(private, self.path)
        finally:
            private.unlink(missing_ok=True)

    def __enter__(self) -> "Claim":
        output_folder(self.store.root.parent, self.store.root.name)
        deadline = time.monotonic() + self.timeout_s + 60.0
        while True:
            try:
                self._create()
            except FileExistsError:
                if not self._owner_alive():
                    self.path.unlink(missing_ok=True)
                    continue
                done = self.store.finished(self.key)
                if done is not None:
                    self.result = done
                    return self
                if time.monotonic() > deadline:
                    raise TimeoutError(f"run {self.key} is claimed by {self.path.read_text().strip()} "
                                       f"and did not finish in {self.timeout_s:g} s")
                time.sleep(CLAIM_POLL_S)
                continue
            self.held = True
            self.result = self.store.finished(self.key)  # finished between our cache check and the claim
            return self

    def __exit__(self, *exc) -> None:
        if self.held:
            self.path.unlink(missing_ok=True)


class Store:
    def __init__(self, root: Path):
        self.root = Path(root)

    def run_dir(self, key: str) -> Path:
        return self.root / key

    def verify(self, key: str) -> None:
        """Raise CorruptRun unless the directory's input files, as listed in spec.json, hash to its name."""
        directory = self.run_dir(key)
        spec_file = directory / "spec.json"
        try:
            data = json.loads(spec_file.read_text())
            RunSpec.from_json(data["spec"])
            files = {name: (directory / name).read_bytes() for name in data["inputs"]}
            actual = run_key(files, data["solver_version"])
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise CorruptRun(f"{spec_file}: unreadable run specification or input file "
                             f"({exc.__class__.__name__}: {exc})") from None
        if actual != key:
            raise CorruptRun(f"{directory}: its input files hash to {actual}, not {key}")

    def load(self, key: str) -> RunResult | None:
        """The completed result for key, or None. Raises CorruptRun for a damaged or tampered directory."""
        result_file = self.run_dir(key) / "result.json"
        if not result_file.exists():
            return None
        self.verify(key)
        try:
            data = json.loads(result_file.read_text())
            if data.get("key") != key:
                raise CorruptRun(f"{result_file}: result belongs to run {data.get('key')}, not {key}")
            return RunResult.from_json(data, self.run_dir(key))
        except CorruptRun:
            raise
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise CorruptRun(f"{result_file}: unreadable result ({exc.__class__.__name__}: {exc})") from None

    def finished(self, key: str) -> RunResult | None:
        """The successful result for key, or None (also for a damaged directory: the run is redone)."""
        try:
            done = self.load(key)
        except CorruptRun:
            return None
        return done if done is not None and done.ok else None

    def quarantine(self, key: str) -> Path:
        """Move a corrupt directory aside (kept for inspection) so the key can be run afresh."""
        target = self.root / f"{key}.corrupt-{int(time.time())}"
        shutil.move(str(self.run_dir(key)), str(target))
        return target

    def claim(self, key: str, timeout_s: float) -> Claim:
        return Claim(self, key, timeout_s)

    def prepare(self, key: str, spec: RunSpec, solver_version: str, files: dict[str, str]) -> Path:
        """A clean directory with the rendered input files and spec.json (which lists them)."""
        directory = output_folder(self.root.parent, self.root.name) / key
        if directory.is_symlink():  # planted: drop the link itself, never what it points to
            directory.unlink()
        elif directory.exists():
            shutil.rmtree(directory)  # an incomplete or failed earlier attempt
        directory.mkdir()
        for name, text in files.items():
            atomic_write(directory / name, text)
        atomic_write(directory / "spec.json", json.dumps(
            {"key": key, "solver_version": solver_version, "inputs": sorted(files), "spec": spec.to_json()},
            indent=2))
        return directory

    def save(self, result: RunResult) -> None:
        atomic_write(self.run_dir(result.key) / "result.json", json.dumps(result.to_json(), indent=1))
