"""What a run left, in one shape whatever solver wrote it: the adapter reads its solver's files into it
(solvers/*.py `parse`), the geometry turns it into responses. A geometry never reads a solver's own
files or formats; files the run wrote for the geometry itself (a particle dump) are found in `run_dir`."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class RawOutput:
    run_dir: Path
    values: dict[str, float] = field(default_factory=dict)  # named scalars the deck reported
    series: dict[str, np.ndarray] = field(default_factory=dict)  # named columns it recorded (equal lengths per record)
    lines: dict[str, list[list[str]]] = field(default_factory=dict)  # marker -> the fields of each line printed with it

    def file(self, name: str) -> Path:
        """A file the run wrote for the geometry (a dump), by name."""
        return self.run_dir / name
