"""File input/output: STL meshes (:mod:`dem.io.stl`), VTK frames for ParaView (:mod:`dem.io.vtk`, written with meshio) and
atomic writes (:mod:`dem.io.atomic`)."""

from .atomic import atomic_path, atomic_write, write_json, write_text
from .stl import read_stl, write_stl
from .vtk import read_pvd, write_mesh, write_particles, write_pvd

__all__ = [
    "atomic_path",
    "atomic_write",
    "write_json",
    "write_text",
    "read_stl",
    "write_stl",
    "read_pvd",
    "write_mesh",
    "write_particles",
    "write_pvd",
]
