"""A run's snapshots as one ParaView time series: the solver writes snapshot_STEP.vtk every N steps
(the opt-in condition `snapshots = N`), and this collection file lists them in step order, so ParaView
opens RUN/snapshots.pvd and plays the heap forming or the beam cracking."""
from __future__ import annotations

import re
from pathlib import Path
from xml.sax.saxutils import quoteattr

from ..core.fileio import atomic_write

PVD = "snapshots.pvd"
_SNAPSHOT = re.compile(r"snapshot_(\d+)\.vtk")


def write_series(run_dir: Path) -> Path | None:
    """Write RUN/snapshots.pvd over the run's snapshot files (their step as the time); None when it has none."""
    steps = sorted((int(m.group(1)), p.name) for p in run_dir.iterdir() if (m := _SNAPSHOT.fullmatch(p.name)))
    if not steps:
        return None
    datasets = "\n".join(f'    <DataSet timestep="{step}" part="0" file={quoteattr(name)}/>' for step, name in steps)
    path = run_dir / PVD
    atomic_write(path, '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
                       f"{datasets}\n  </Collection>\n</VTKFile>\n")
    return path
