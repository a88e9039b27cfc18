"""3-D pictures of final states, drawn off-screen with pyvista (VTK; EGL or OSMesa, no display), and the
same particles written as VTK PolyData (.vtp) next to each picture for ParaView.

What a geometry's final state is coloured by is declared on the geometry (`Geometry.final_state`);
readers are keyed by the file's format, never by the geometry's name."""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from ..geometries import GEOMETRIES
from ..responses.heap import read_dump
from .figures import Figure, slug


def _read_liggghts_dump(path: Path) -> dict[str, np.ndarray]:
    data = read_dump(path)  # id type x y z radius
    return {"points": data[:, 2:5], "radius": data[:, 5]}


def _read_yade_vtk(path: Path) -> dict[str, np.ndarray]:
    import pyvista as pv
    mesh = pv.read(path)
    out = {"points": np.asarray(mesh.points), "radius": np.asarray(mesh.point_data["radius"])}
    for name in ("displacement", "broken_bonds"):
        if name in mesh.point_data:
            out[name] = np.asarray(mesh.point_data[name])
    return out


READERS: dict[str, Callable[[Path], dict[str, np.ndarray]]] = {".dump": _read_liggghts_dump, ".vtk": _read_yade_vtk}

# colour_by -> (scalar from the particles, colour-bar title)
SCALARS: dict[str, tuple[Callable[[dict], np.ndarray], str]] = {
    "height_mm": (lambda d: 1e3 * (d["points"][:, 2] - np.min(d["points"][:, 2] - d["radius"])), "height (mm)"),
    "displacement_mm": (lambda d: 1e3 * np.linalg.norm(d["displacement"], axis=1), "displacement (mm)"),
    "broken_bonds": (lambda d: d["broken_bonds"].astype(float), "bonds broken"),
}


def render_final_state(run_dir: Path, geometry_name: str, test: str, label: str, folder: Path) -> Figure | None:
    """Picture (PNG) and ParaView file (VTP) of one run's final particles; None when it left none."""
    state = GEOMETRIES[geometry_name].final_state
    if state is None or run_dir is None or not (run_dir / state.file).is_file():
        return None
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkLogger
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)  # "bad X server connection": EGL is used instead
    pv.OFF_SCREEN = True
    data = READERS[Path(state.file).suffix](run_dir / state.file)
    if state.colour_by == "broken_bonds" and "broken_bonds" not in data:
        return None  # a run made before demcal recorded broken bonds
    scalar, title = SCALARS[state.colour_by]
    cloud = pv.PolyData(data["points"])
    cloud["radius"] = data["radius"]
    cloud[title] = scalar(data)
    name = f"render_{slug(test)}_{slug(label)}"
    cloud.save(folder / f"{name}.vtp")
    spheres = cloud.glyph(geom=pv.Sphere(radius=1.0, theta_resolution=14, phi_resolution=14), scale="radius",
                          orient=False, factor=1.0)
    plotter = pv.Plotter(off_screen=True, window_size=(900, 600))
    plotter.set_background("white")
    highlight = state.colour_by == "broken_bonds"
    plotter.add_mesh(spheres, scalars=title, cmap="Reds" if highlight else "viridis", smooth_shading=True,
                     clim=[0, max(1.0, float(np.max(cloud[title])))] if highlight else None,
                     scalar_bar_args={"title": title, "color": "black", "vertical": True, "position_x": 0.86,
                                      "position_y": 0.15, "height": 0.7, "width": 0.06, "title_font_size": 16,
                                      "label_font_size": 14, "n_labels": 5, "fmt": "%.3g"})
    plotter.camera_position = "xz"  # looking along y, then a little from above and aside
    plotter.camera.elevation = 20
    plotter.camera.azimuth = 25
    plotter.reset_camera()
    plotter.camera.zoom(1.1)
    plotter.screenshot(str(folder / f"{name}.png"))
    plotter.close()
    return Figure("final states", name, f"{test}: final state ({label})",
                  f"{state.caption[0].upper()}{state.caption[1:]}; {len(cloud.points)} particles. "
                  f"ParaView: {name}.vtp (point data: radius, {title}).")
