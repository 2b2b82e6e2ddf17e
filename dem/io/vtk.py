"""VTK output that ParaView opens: particles and meshes as ``.vtu`` files (meshio), frames
listed in a ``.pvd`` collection.

The files are VTK XML UnstructuredGrid written by `meshio <https://github.com/nschloe/meshio>`_
(binary: zlib-compressed base64, or ASCII text): particles as one ``vertex`` cell per
sphere with a ``radius`` point array, meshes as ``triangle`` cells. meshio writes no
``.pvd`` collection, so :func:`write_pvd` / :func:`read_pvd` are ours. Arrays are checked
here (shape, dtype, finite points) before anything is written, and every write is atomic
(:func:`dem.io.atomic.atomic_path`). Read a frame back with ``meshio.read(path)``.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Mapping, Sequence
from xml.sax.saxutils import quoteattr

import numpy as np
from numpy.typing import ArrayLike

from .atomic import atomic_path, atomic_write

__all__ = ["write_particles", "write_mesh", "write_pvd", "read_pvd"]

PathLike = str | os.PathLike


def _as_vtk_array(values: ArrayLike, n: int, what: str, path: Path) -> np.ndarray:
    """``values`` as an array of shape (n,) or (n, k) of a type VTK stores (booleans as UInt8)."""
    a = np.asarray(values)
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)
    elif a.dtype.kind == "f" and a.dtype.itemsize not in (4, 8):
        a = a.astype(np.float64)
    elif a.dtype.kind not in "iuf":
        raise ValueError(f"{path}: array {what!r} has unsupported dtype {a.dtype}")
    if a.ndim == 0 or a.shape[0] != n or a.ndim > 2:
        raise ValueError(f"{path}: array {what!r} must have shape ({n},) or ({n}, k), got {a.shape}")
    if a.ndim == 2 and a.shape[1] < 1:
        raise ValueError(f"{path}: array {what!r} has zero components")
    return np.ascontiguousarray(a)


def _arrays(tag: str, data: Mapping[str, ArrayLike] | None, n: int, path: Path,
            first: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = dict(first or {})
    for name, values in (data or {}).items():
        if not isinstance(name, str) or not name or name.strip() != name:
            raise ValueError(f"{path}: {tag} array name {name!r} must be a non-empty string")
        if name in arrays:
            raise ValueError(f"{path}: {tag} array name {name!r} is reserved or duplicated")
        arrays[name] = _as_vtk_array(values, n, name, path)
    return arrays


def _points(points: ArrayLike, path: Path, what: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{path}: {what} must have shape (n, 3), got {p.shape}")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{path}: {what} row {i} is non-finite: {p[i].tolist()}")
    return np.ascontiguousarray(p)


def _write(path: Path, points: np.ndarray, cells: list, binary: bool, **data) -> None:
    import meshio  # here, not at import: it takes ~0.4 s to import

    mesh = meshio.Mesh(points, cells, **data)
    with atomic_path(path) as tmp:
        meshio.write(tmp, mesh, file_format="vtu", binary=binary)


def write_particles(
    path: PathLike,
    positions: ArrayLike,
    radii: ArrayLike,
    point_data: Mapping[str, ArrayLike] | None = None,
    *,
    binary: bool = True,
) -> None:
    """Write spheres as a ``.vtu`` with one vertex cell per particle.

    Parameters
    ----------
    path : output file (``.vtu``).
    positions : (n, 3) float, m.  radii : (n,) float, m (written as point array
        ``radius``; in ParaView use a Glyph filter, Sphere, scale by ``radius``, factor 2
        for diameter-sized spheres).
    point_data : extra per-particle arrays, (n,) or (n, k) (e.g. ``velocity`` (n, 3)
        m/s, ``material`` int, ``excavated`` bool → UInt8).
    binary : zlib-compressed binary (default, exact) or ASCII text (12 significant digits).
    """
    path = Path(path)
    p = _points(positions, path, "positions")
    n = p.shape[0]
    r = _as_vtk_array(np.asarray(radii, dtype=np.float64), n, "radius", path)
    if r.ndim != 1:
        raise ValueError(f"{path}: radii must have shape ({n},), got {r.shape}")
    arrays = _arrays("point", point_data, n, path, first={"radius": r})
    _write(path, p, [("vertex", np.arange(n, dtype=np.int64).reshape(n, 1))], binary, point_data=arrays)


def write_mesh(
    path: PathLike,
    vertices: ArrayLike,
    triangles: ArrayLike,
    cell_data: Mapping[str, ArrayLike] | None = None,
    *,
    point_data: Mapping[str, ArrayLike] | None = None,
    binary: bool = True,
) -> None:
    """Write a triangle mesh as a ``.vtu``.

    Parameters
    ----------
    vertices : (n, 3) float, m.  triangles : (m, 3) int.
    cell_data : per-triangle arrays, (m,) or (m, k) (e.g. wear, normal force).
    point_data : per-vertex arrays, (n,) or (n, k).
    """
    from dem.geometry.mesh import validate_mesh_arrays

    path = Path(path)
    v, t = validate_mesh_arrays(vertices, triangles, where=str(path))
    pd = _arrays("point", point_data, v.shape[0], path)
    cd = _arrays("cell", cell_data, t.shape[0], path)
    _write(path, v, [("triangle", t)], binary, point_data=pd, cell_data={k: [a] for k, a in cd.items()})


def write_pvd(
    path: PathLike, entries: Sequence[tuple[float, str] | tuple[float, str, int]]
) -> None:
    """Write a ParaView collection (``.pvd``) listing ``(time s, file[, part])`` entries.

    ``file`` should be relative to the ``.pvd``'s directory. ``part`` (default 0) lets
    several datasets share one time step (e.g. particles = 0, drum mesh = 1).
    """
    path = Path(path)
    lines = [
        '<?xml version="1.0"?>\n',
        '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n',
        "<Collection>\n",
    ]
    for i, entry in enumerate(entries):
        if len(entry) not in (2, 3):
            raise ValueError(f"{path}: entry {i} must be (time, file) or (time, file, part), got {entry!r}")
        time, file = entry[0], entry[1]
        part = int(entry[2]) if len(entry) == 3 else 0
        try:
            tf = float(time)
        except (TypeError, ValueError):
            raise ValueError(f"{path}: entry {i} has a non-numeric time {time!r}") from None
        if not math.isfinite(tf):
            raise ValueError(f"{path}: entry {i} has a non-finite time {time!r}")
        fs = Path(file).as_posix() if isinstance(file, os.PathLike) else str(file)
        if not fs:
            raise ValueError(f"{path}: entry {i} has an empty file name")
        lines.append(
            f'<DataSet timestep="{tf!r}" group="" part="{part}" file={quoteattr(fs)}/>\n'
        )
    lines.append("</Collection>\n</VTKFile>\n")
    with atomic_write(path, "w") as f:
        f.write("".join(lines))


def read_pvd(path: PathLike) -> list[tuple[float, str, int]]:
    """Parse a ``.pvd`` into ``[(time, file, part), ...]`` in file order."""
    root = ET.parse(path).getroot()
    return [
        (float(ds.get("timestep")), ds.get("file"), int(ds.get("part", "0")))
        for ds in root.iter("DataSet")
    ]
