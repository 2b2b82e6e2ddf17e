"""Wall style ``mesh``: a rigid triangle mesh. Its contacts are found through a static cell
grid over its triangles in the mesh's own (reference) frame, built once when the walls are
packed; a particle is looked up in the cell of its centre (:func:`candidates`), and its
candidate contacts are kept or dropped nearest first (:func:`next_contact`)."""
from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import math

import numpy as np
from numba import njit

from ..contact import FASTMATH
from ..geometry.mesh import MeshTopology
from .kernels import closest_point_triangle
from .motion import Motion

NAME = "mesh"
MAX_MESH_CANDIDATES = 16  # nearest triangle contacts considered per particle and mesh


@dataclass(eq=False)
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

    def start_distance(self, pos: np.ndarray, t: float) -> None:
        """Not checked at the start: a mesh has no inside (its overlaps are caught by the
        first step's overlap check)."""
        return None

    def extent_points(self, t: float) -> np.ndarray:
        """Points (k, 3) m that the domain must hold: the mesh's vertices at time ``t``."""
        return self.vertices_at(t)


MeshArrays = namedtuple("MeshArrays", ["body", "mat", "tris", "tri_normal", "grid_lo", "grid_h", "grid_dims",
                                       "grid_off", "cell_ptr", "cell_tris"])
MeshArrays.__doc__ = """Meshes, packed: body index and material of each mesh; all meshes' triangles (T, 3, 3 m,
reference frame) and unit normals; each mesh's cell grid: corner (m), cell size (m), cells per
axis, offset of its first cell; CSR ``cell_ptr`` over all cells into ``cell_tris`` (triangle
indices)."""
Arrays = MeshArrays  # (named as its class: numba's cache pickles the class by reference)
Spec = Mesh


def scratch_rows(n_particles: int) -> int:
    """Rows of the kernels' scratch buffer that meshes need: ``MAX_MESH_CANDIDATES`` per particle."""
    return n_particles * MAX_MESH_CANDIDATES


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


def pack(walls: list[Mesh], body, margin: float) -> Arrays:
    """Pack ``walls`` (in order) with their cell grids; ``body(motion)`` numbers each wall's
    body; ``margin`` (m) = largest particle radius + slack."""
    i64 = np.int64
    mesh_body = np.array([body(w.motion) for w in walls], i64)
    mesh_mat = np.array([w.material for w in walls], i64)
    tris, tnorm = [], []
    glo, gh, gdims, goff, cptr, ctris = [], [], [], [], [np.zeros(1, i64)], []
    t_off = cell_off = 0
    for w in walls:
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

    return Arrays(mesh_body, mesh_mat, cat(tris, (0, 3, 3)), cat(tnorm, (0, 3)),
                  cat([g[None] for g in glo], (0, 3)), np.array(gh, float), cat([g[None] for g in gdims], (0, 3), i64),
                  np.array(goff, i64), cat(cptr, (1,), i64), cat(ctris, (0,), i64))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def candidates(grid_lo, grid_h, grid_dims, grid_off, cell_ptr, cell_tris, tris, tri_normal, mm, bx, by, bz, rad,
               scratch, base):
    """The candidate contacts of a sphere of radius ``rad`` (m) centred at (bx, by, bz) (mesh
    ``mm``'s body frame) with that mesh: the triangles of its centre's cell closer than
    ``rad``, at most ``MAX_MESH_CANDIDATES`` (the nearest kept), written to rows ``base …
    base + nc − 1`` of ``scratch`` as (squared distance, closest point, unit normal from it to
    the centre, state 0 = pending). Returns ``nc``."""
    h = grid_h[mm]
    cxi = int(math.floor((bx - grid_lo[mm, 0]) / h))
    cyi = int(math.floor((by - grid_lo[mm, 1]) / h))
    czi = int(math.floor((bz - grid_lo[mm, 2]) / h))
    if (cxi < 0 or cyi < 0 or czi < 0 or cxi >= grid_dims[mm, 0]
            or cyi >= grid_dims[mm, 1] or czi >= grid_dims[mm, 2]):
        return 0
    cell = grid_off[mm] + (cxi * grid_dims[mm, 1] + cyi) * grid_dims[mm, 2] + czi
    rad2_out = rad * rad * (1.0 + 1e-9)  # plane-distance rejection: a hair wider than the contact test
    nc = 0
    for q in range(cell_ptr[cell], cell_ptr[cell + 1]):
        tt = cell_tris[q]
        # the distance to a triangle is at least the distance to its plane: most of a
        # cell's triangles are rejected by this one dot product
        dn = ((bx - tris[tt, 0, 0]) * tri_normal[tt, 0] + (by - tris[tt, 0, 1]) * tri_normal[tt, 1]
              + (bz - tris[tt, 0, 2]) * tri_normal[tt, 2])
        if dn * dn >= rad2_out:
            continue
        cpx, cpy, cpz, reg = closest_point_triangle(bx, by, bz, tris, tt)
        ddx, ddy, ddz = bx - cpx, by - cpy, bz - cpz
        dd2 = ddx * ddx + ddy * ddy + ddz * ddz
        if dd2 >= rad * rad:
            continue
        slot = nc
        if nc == MAX_MESH_CANDIDATES:  # keep the nearest: replace the farthest
            slot = -1
            far = dd2
            for c in range(nc):
                if scratch[base + c, 0] > far:
                    far = scratch[base + c, 0]
                    slot = c
            if slot < 0:
                continue
        else:
            nc += 1
        dist = math.sqrt(dd2)
        if dist > 1e-12 * rad:
            lnx, lny, lnz = ddx / dist, ddy / dist, ddz / dist
        else:
            lnx, lny, lnz = tri_normal[tt, 0], tri_normal[tt, 1], tri_normal[tt, 2]
        r = base + slot
        scratch[r, 0] = dd2
        scratch[r, 1] = cpx
        scratch[r, 2] = cpy
        scratch[r, 3] = cpz
        scratch[r, 4] = lnx
        scratch[r, 5] = lny
        scratch[r, 6] = lnz
        scratch[r, 7] = 0.0  # 0 pending, 1 kept, −1 dropped
    return nc


@njit(cache=True, fastmath=FASTMATH, inline="always")
def next_contact(scratch, base, nc, rad):
    """Take the nearest pending candidate of :func:`candidates` (rows ``base …``); keep it
    only if its closest point lies in front of the tangent plane of every contact already
    kept (a point on or behind one is the same surface seen again: a shared edge or vertex
    of a flat or convex patch; concave corners keep all their faces). Returns its row, or
    −1 when it is dropped; called ``nc`` times, it visits every candidate once."""
    eps = 1e-9 * rad
    c = -1
    best = np.inf
    for k in range(nc):
        if scratch[base + k, 7] == 0.0 and scratch[base + k, 0] < best:
            best = scratch[base + k, 0]
            c = k
    rc = base + c
    for k in range(nc):
        ra = base + k
        if scratch[ra, 7] == 1.0:
            ahead = ((scratch[rc, 1] - scratch[ra, 1]) * scratch[ra, 4]
                     + (scratch[rc, 2] - scratch[ra, 2]) * scratch[ra, 5]
                     + (scratch[rc, 3] - scratch[ra, 3]) * scratch[ra, 6])
            if ahead <= eps:
                scratch[rc, 7] = -1.0
                return -1
    scratch[rc, 7] = 1.0
    return rc
