"""Geometry helpers: triangle-mesh topology and mesh generators (see :mod:`dem.geometry.mesh`)."""

from .mesh import (
    MeshTopology,
    box_mesh,
    cylinder_mesh,
    plane_mesh,
    triangle_normals_areas,
    validate_mesh_arrays,
    weld_vertices,
)

__all__ = [
    "MeshTopology",
    "box_mesh",
    "cylinder_mesh",
    "plane_mesh",
    "triangle_normals_areas",
    "validate_mesh_arrays",
    "weld_vertices",
]
