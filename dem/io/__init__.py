"""File input/output: STL meshes (:mod:`dem.io.stl`) and VTK XML for ParaView (:mod:`dem.io.vtk`)."""

from .stl import atomic_write, read_stl, write_stl
from .vtk import read_pvd, read_vtp, write_mesh, write_particles, write_pvd

__all__ = [
    "atomic_write",
    "read_stl",
    "write_stl",
    "read_pvd",
    "read_vtp",
    "write_mesh",
    "write_particles",
    "write_pvd",
]
