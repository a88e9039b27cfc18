"""Writing demcal's output files: whole or not at all, with the user's umask, never through a link.

A study folder is someone's data and may come from someone else: a symbolic link planted in it
(`STUDY/rendered -> ~/.ssh`, `STUDY/report/report.html -> ~/.bashrc`) must not redirect what demcal
writes. Every output folder is made through `output_folder`, which refuses a link at any level below
the folder it starts from, and every file through `atomic_write`, which refuses a link in the file's
place.
"""
from __future__ import annotations

import fnmatch
import os
import shutil
import tempfile
from pathlib import Path


class UnsafeOutput(OSError):
    """An output path demcal will not write: a symbolic link, or a file where a folder belongs."""


def _umask() -> int:
    """The process's umask, read without changing it (Linux /proc): os.umask can only be read by setting
    it, which would open a window in which another thread's files get the wrong mode."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _refuse_link(path: Path) -> None:
    if path.is_symlink():
        raise UnsafeOutput(f"{path} is a symbolic link (to {os.readlink(path)}); demcal does not write "
                           "through links: remove it or give another folder")


def output_folder(root: Path, *parts: str) -> Path:
    """root/part/... created as needed; refuses a symbolic link at root/part or any level below it,
    and a file where a folder belongs. `root` itself is the user's choice and may be a link."""
    folder = Path(root)
    if folder.exists() and not folder.is_dir():
        raise UnsafeOutput(f"{folder} is a file, not a folder")
    for part in parts:
        folder = folder / part
        _refuse_link(folder)
        if folder.exists() and not folder.is_dir():
            raise UnsafeOutput(f"{folder} is a file, not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def atomic_write(path: Path, content: str | bytes) -> None:
    """Write via a temporary file in the same folder and rename: a reader never sees half a file, and a
    link in the file's place is refused (never followed). The file gets the user's umask."""
    path = Path(path)
    _refuse_link(path)
    if path.is_dir():
        raise UnsafeOutput(f"{path} is a folder, not a file")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(content.encode() if isinstance(content, str) else content)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600: a colleague in the group could not read it
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):  # a full disk, a lost permission: say which file could not be written
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise


def remove_older(folder: Path, before: float, patterns: tuple[str, ...], keep: tuple[str, ...] = ()) -> None:
    """Remove the entries of `folder` whose name matches a pattern of `patterns` and none of `keep` (fnmatch)
    and that were last modified before `before` (a time.time()); a folder goes whole, a symbolic link as the
    link (never what it points to)."""
    def matches(name: str, among: tuple[str, ...]) -> bool:
        return any(fnmatch.fnmatch(name, p) for p in among)
    if not folder.is_dir() or folder.is_symlink():
        return
    for path in sorted(folder.iterdir()):
        if not matches(path.name, patterns) or matches(path.name, keep) or path.lstat().st_mtime >= before:
            continue
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
