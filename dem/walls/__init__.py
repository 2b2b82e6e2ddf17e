"""Walls: analytic planes and cylinders, and triangle meshes, each a rigid body with
prescribed motion (translation velocity of its centre + rotation about that centre).

The Python side keeps a list of wall *specs*; :func:`pack_walls` turns them into the
:class:`dem.state.WallArrays` the kernels read. Mesh contacts are found through a static
cell grid in each mesh's own (reference) frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry.mesh import MeshTopology
from ..state import WallArrays


def vec3(value, name: str) -> np.ndarray:
    """A finite 3-vector, or a clear error naming ``name``."""
    a = np.asarray(value, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers (got {value!r})")
    return a


def unit3(value, name: str) -> np.ndarray:
    a = vec3(value, name)
    n = float(np.linalg.norm(a))
    if n == 0.0:
        raise ValueError(f"{name} must be a non-zero vector (got {value!r})")
    return a / n


@dataclass
class Motion:
    """Prescribed rigid motion: centre c(t) = center + velocity·t (m, m/s); rotation with
    constant ``angular_velocity`` (rad/s) about an axis through c(t)."""

    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def make(cls, center=None, velocity=None, angular_velocity=None) -> "Motion":
        return cls(
            vec3((0, 0, 0) if center is None else center, "center"),
            vec3((0, 0, 0) if velocity is None else velocity, "velocity"),
            vec3((0, 0, 0) if angular_velocity is None else angular_velocity, "angular_velocity"),
        )

    def transform(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(R(t), c(t)) of this body at time ``t`` (s)."""
        from .kernels import body_transforms

        rot, cen = body_transforms(self.center[None], self.velocity[None], self.angular_velocity[None], float(t))
        return rot[0], cen[0]


@dataclass
class Plane:
    """Infinite one-sided plane; ``normal`` points into the domain."""

    point: np.ndarray
    normal: np.ndarray
    material: int
    motion: Motion
    name: str = ""


@dataclass
class Cylinder:
    """Cylinder of ``radius`` (m) about ``axis`` through ``point``; particles ``inside`` or
    outside; ``bounds`` = axial extent (m, from ``point``)."""

    point: np.ndarray
    axis: np.ndarray
    radius: float
    inside: bool
    bounds: tuple[float, float]
    material: int
    motion: Motion
    name: str = ""


@dataclass
class Mesh:
    """Triangle mesh (reference configuration, m) with its topology."""

    topology: MeshTopology
    material: int
    motion: Motion
    name: str = "mesh"

    def vertices_at(self, t: float) -> np.ndarray:
        """World vertex positions at time ``t`` (s)."""
        rot, cen = self.motion.transform(t)
        return cen + (self.topology.vertices - self.motion.center) @ rot.T


def _mesh_grid(topo: MeshTopology, margin: float, max_cells: int = 2_000_000):
    """Static cell grid over a mesh's triangles inflated by ``margin`` (m)."""
    v = topo.vertices[topo.tri_vertices]  # (m,3,3)
    tlo = v.min(axis=1) - margin
    thi = v.max(axis=1) + margin
    lo = tlo.min(axis=0)
    hi = thi.max(axis=0)
    ext = hi - lo
    # cell about the particle scale, but never more than max_cells
    h = max(2.0 * margin, 1e-9)
    while np.prod(np.floor(ext / h) + 1) > max_cells:
        h *= 1.5
    dims = (np.floor(ext / h) + 1).astype(np.int64)
    ilo = np.clip(np.floor((tlo - lo) / h).astype(np.int64), 0, dims - 1)
    ihi = np.clip(np.floor((thi - lo) / h).astype(np.int64), 0, dims - 1)
    # a triangle is listed in the cells of its inflated bounding box that its plane's slab of
    # half-width ``margin`` crosses: a point of a cell within ``margin`` of the triangle is
    # within ``margin`` of its plane, and the plane distance varies over a cell by at most
    # ±h/2 (|nx| + |ny| + |nz|) about the centre's. A long sliver (a helical vane strip) has a
    # box spanning many cells that its plane never comes near.
    normals = topo.normals
    cells, owners = [], []
    for t in range(v.shape[0]):
        ranges = [np.arange(ilo[t, d], ihi[t, d] + 1) for d in range(3)]
        c = np.stack(np.meshgrid(*ranges, indexing="ij"), axis=-1).reshape(-1, 3)
        centre = lo + (c + 0.5) * h
        n = normals[t]
        dist = np.abs((centre - v[t, 0]) @ n)
        c = c[dist <= margin + 0.5 * h * np.abs(n).sum() + 1e-12 * h]
        cells.append((c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2])
        owners.append(np.full(c.shape[0], t, np.int64))
    cell = np.concatenate(cells) if cells else np.zeros(0, np.int64)
    tri = np.concatenate(owners) if owners else np.zeros(0, np.int64)
    order = np.lexsort((tri, cell))  # by cell, then triangle (as the lists were built before)
    ptr = np.zeros(int(np.prod(dims)) + 1, np.int64)
    ptr[1:] = np.cumsum(np.bincount(cell, minlength=int(np.prod(dims))))
    return lo, h, dims, ptr, np.ascontiguousarray(tri[order])


KERNEL_ORDER = (Plane, Cylinder, Mesh)  # the kernels' wall-object order (pack_walls)


def kernel_ids(walls: list) -> np.ndarray:
    """The wall-object id the kernels give each of ``walls`` (in their order): planes first,
    then cylinders, then meshes, each kind in order of addition (:func:`pack_walls`)."""
    ids = np.empty(len(walls), np.int64)
    k = 0
    for kind in KERNEL_ORDER:
        for w, wall in enumerate(walls):
            if isinstance(wall, kind):
                ids[w] = k
                k += 1
    return ids


def pack_walls(walls: list, margin: float) -> WallArrays:
    """Pack wall specs into kernel arrays; ``margin`` (m) = largest particle radius + slack."""
    bodies: list[Motion] = []

    def body(m: Motion) -> int:
        bodies.append(m)
        return len(bodies) - 1

    planes = [w for w in walls if isinstance(w, Plane)]
    cyls = [w for w in walls if isinstance(w, Cylinder)]
    meshes = [w for w in walls if isinstance(w, Mesh)]
    i64 = np.int64
    plane_body = np.array([body(w.motion) for w in planes], i64)
    plane_point = np.array([w.point for w in planes], float).reshape(-1, 3)
    plane_normal = np.array([w.normal for w in planes], float).reshape(-1, 3)
    plane_mat = np.array([w.material for w in planes], i64)
    cyl_body = np.array([body(w.motion) for w in cyls], i64)
    cyl_point = np.array([w.point for w in cyls], float).reshape(-1, 3)
    cyl_axis = np.array([w.axis for w in cyls], float).reshape(-1, 3)
    cyl_radius = np.array([w.radius for w in cyls], float)
    cyl_inside = np.array([int(w.inside) for w in cyls], i64)
    cyl_bounds = np.array([w.bounds for w in cyls], float).reshape(-1, 2)
    cyl_mat = np.array([w.material for w in cyls], i64)

    mesh_body = np.array([body(w.motion) for w in meshes], i64)
    mesh_mat = np.array([w.material for w in meshes], i64)
    tris, tnorm = [], []
    glo, gh, gdims, goff, cptr, ctris = [], [], [], [], [np.zeros(1, i64)], []
    t_off = cell_off = 0
    for w in meshes:
        topo = w.topology
        tris.append(topo.vertices[topo.tri_vertices])
        tnorm.append(topo.normals)
        lo, h, dims, ptr, idx = _mesh_grid(topo, margin)
        glo.append(lo)
        gh.append(h)
        gdims.append(dims)
        goff.append(cell_off)
        cptr.append(ptr[1:] + cptr[-1][-1])
        ctris.append(idx + t_off)
        cell_off += int(np.prod(dims))
        t_off += topo.tri_vertices.shape[0]

    def cat(parts, shape, dtype=float):
        return np.ascontiguousarray(np.concatenate(parts) if parts else np.zeros(shape, dtype), dtype=dtype)

    c0 = np.array([b.center for b in bodies], float).reshape(-1, 3)
    bv = np.array([b.velocity for b in bodies], float).reshape(-1, 3)
    bw = np.array([b.angular_velocity for b in bodies], float).reshape(-1, 3)
    return WallArrays(
        np.ascontiguousarray(c0), np.ascontiguousarray(bv), np.ascontiguousarray(bw),
        plane_body, np.ascontiguousarray(plane_point), np.ascontiguousarray(plane_normal), plane_mat,
        cyl_body, np.ascontiguousarray(cyl_point), np.ascontiguousarray(cyl_axis), cyl_radius, cyl_inside,
        np.ascontiguousarray(cyl_bounds), cyl_mat,
        mesh_body, mesh_mat, cat(tris, (0, 3, 3)), cat(tnorm, (0, 3)),
        cat([g[None] for g in glo], (0, 3)), np.array(gh, float), cat([g[None] for g in gdims], (0, 3), i64),
        np.array(goff, i64), cat(cptr, (1,), i64), cat(ctris, (0,), i64),
    )
