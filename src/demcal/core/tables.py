"""Writing the papers' tables: CSV for machines, Markdown for people."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from ..core.fileio import atomic_write


def markdown(frame: pd.DataFrame, digits: int = 6) -> str:
    def cell(v):
        if isinstance(v, float):
            return "" if math.isnan(v) else f"{v:.{digits}g}"
        return str(v)
    head = "| " + " | ".join(str(c) for c in frame.columns) + " |"
    rule = "|" + "---|" * len(frame.columns)
    rows = ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([head, rule, *rows]) + "\n"


def write_table(folder: Path, name: str, frame: pd.DataFrame, title: str = "") -> None:
    atomic_write(folder / f"{name}.csv", frame.to_csv(index=False))
    atomic_write(folder / f"{name}.md", (f"# {title}\n\n" if title else "") + markdown(frame))


def write_json(folder: Path, name: str, data) -> None:
    atomic_write(folder / f"{name}.json", json.dumps(data, indent=2, default=float))
