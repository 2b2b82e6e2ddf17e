"""Triangle-mesh topology and mesh generators (plain numpy; results feed numba kernels).

Conventions
-----------
* Units: SI (metres, m², m³).
* Normal orientation: a triangle ``(v0, v1, v2)`` has the unit normal
  ``n = (v1 - v0) × (v2 - v0) / |...|`` — its vertices are listed **counter-clockwise
  when seen from the side the normal points to** (right-hand rule).  Generators
  produce outward normals unless ``inward=True`` (then every triangle is flipped,
  which is what a container wall facing its contents wants).
* Edge order of a triangle: ``(v0v1, v1v2, v2v0)``; ``tri_edges[t, k]`` is the id of
  the edge from ``tri_vertices[t, k]`` to ``tri_vertices[t, (k + 1) % 3]``.
* Undirected edges are stored with ``edge_vertices[e, 0] < edge_vertices[e, 1]`` and
  sorted lexicographically, so the numbering is deterministic.

All arrays exposed by :class:`MeshTopology` are C-contiguous ``float64`` / ``int64``.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "MeshTopology",
    "validate_mesh_arrays",
    "weld_vertices",
    "triangle_normals_areas",
    "box_mesh",
    "plane_mesh",
    "cylinder_mesh",
]


# --------------------------------------------------------------------------- validation


def validate_mesh_arrays(
    vertices: ArrayLike, triangles: ArrayLike, *, where: str = "mesh"
) -> tuple[np.ndarray, np.ndarray]:
    """Check shapes, dtypes, finiteness and index range; return contiguous copies.

    Parameters
    ----------
    vertices : (n, 3) array of float, coordinates in m.
    triangles : (m, 3) array of int, vertex indices (0-based).
    where : label used in error messages (e.g. a file name).

    Returns
    -------
    (vertices float64 (n, 3), triangles int64 (m, 3)), C-contiguous.

    Raises
    ------
    ValueError naming ``where`` and the offending vertex / triangle index.
    """
    try:
        v = np.array(vertices, dtype=np.float64, order="C", copy=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: vertices are not a numeric (n, 3) array ({exc})") from None
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"{where}: vertices must have shape (n, 3), got {v.shape}")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{where}: vertex {i} has non-finite coordinates {v[i].tolist()}")

    t_in = np.asarray(triangles)
    if t_in.ndim != 2 or t_in.shape[1] != 3:
        raise ValueError(f"{where}: triangles must have shape (m, 3), got {t_in.shape}")
    if t_in.shape[0] == 0:
        raise ValueError(f"{where}: mesh has no triangles")
    if t_in.dtype.kind not in "iu":
        raise ValueError(
            f"{where}: triangle indices must be integers, got dtype {t_in.dtype}"
        )
    t = np.array(t_in, dtype=np.int64, order="C", copy=True)
    out = (t < 0) | (t >= v.shape[0])
    if out.any():
        i = int(np.flatnonzero(out.any(axis=1))[0])
        raise ValueError(
            f"{where}: triangle {i} has vertex indices {t_in[i].tolist()} out of range "
            f"[0, {v.shape[0]})"
        )
    # +0.0 turns -0.0 into 0.0 so welding by exact value treats them as equal.
    v += 0.0
    return v, t


# --------------------------------------------------------------------------- welding


def weld_vertices(
    vertices: np.ndarray, triangles: np.ndarray, rel_tol: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge duplicate vertices.

    Parameters
    ----------
    vertices : (n, 3) float64, m.
    triangles : (m, 3) int64.
    rel_tol : merge distance relative to the bounding-box diagonal of ``vertices``;
        0 merges only bit-identical coordinates (the usual case for STL files).
        With ``rel_tol > 0`` vertices closer than ``rel_tol * diagonal`` are merged
        transitively (single linkage) and take the coordinates of the group's first
        vertex.

    Returns
    -------
    (welded vertices (k, 3), remapped triangles (m, 3), vertex_map (n,)) where
    ``vertex_map[i]`` is the welded index of input vertex ``i``. Welded vertices are
    numbered in order of first appearance in the input.
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64) + 0.0
    t = np.ascontiguousarray(triangles, dtype=np.int64)
    n = v.shape[0]
    if rel_tol < 0 or not np.isfinite(rel_tol):
        raise ValueError(f"weld_vertices: rel_tol must be finite and >= 0, got {rel_tol}")
    if n == 0:
        return v.copy(), t.copy(), np.zeros(0, dtype=np.int64)
    if rel_tol == 0.0:
        first, inverse = _unique_rows(v)  # first input index of each group, group of each row
        group_first = first
    else:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree

        diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
        tol = rel_tol * diag
        pairs = cKDTree(v).query_pairs(tol, output_type="ndarray") if tol > 0 else None
        if pairs is None or len(pairs) == 0:
            group_first, inverse = _unique_rows(v)
        else:
            g = coo_matrix(
                (np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n)
            )
            ncomp, inverse = connected_components(g, directed=False)
            inverse = inverse.astype(np.int64)
            group_first = np.full(ncomp, n, dtype=np.int64)
            np.minimum.at(group_first, inverse, np.arange(n, dtype=np.int64))
    # renumber groups by first appearance
    order = np.argsort(group_first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    vertex_map = np.ascontiguousarray(rank[inverse], dtype=np.int64)
    welded = np.ascontiguousarray(v[group_first[order]])
    return welded, np.ascontiguousarray(vertex_map[t]), vertex_map


def _unique_rows(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first index of each distinct row, group id of each row) for an (n, 3) float64 array.

    Rows are compared bit-wise (callers normalise -0.0 to 0.0; NaN is rejected earlier).
    """
    rows = np.ascontiguousarray(v).view(np.dtype((np.void, v.dtype.itemsize * v.shape[1])))
    _, first, inverse = np.unique(rows.ravel(), return_index=True, return_inverse=True)
    return first.astype(np.int64), inverse.reshape(-1).astype(np.int64)


# --------------------------------------------------------------------------- geometry


def triangle_normals_areas(
    vertices: np.ndarray, triangles: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (m, 3) and areas (m,) in m² of each triangle.

    Degenerate triangles get a zero normal (no error here; see :class:`MeshTopology`).
    """
    p = vertices[triangles]
    c = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    norm = np.linalg.norm(c, axis=1)
    normals = np.zeros_like(c)
    ok = norm > 0
    normals[ok] = c[ok] / norm[ok, None]
    return np.ascontiguousarray(normals), np.ascontiguousarray(0.5 * norm)


class MeshTopology:
    """Validated, welded triangle mesh with edge topology.

    Parameters
    ----------
    vertices : (n, 3) float, m.
    triangles : (m, 3) int, vertex indices, counter-clockwise seen from the side the
        normal points to.
    weld_tol : relative weld distance (see :func:`weld_vertices`); 0 = exact.
    area_rel_tol : a triangle is degenerate (``ValueError``) when its area is
        ``<= area_rel_tol * L²`` with L the bounding-box diagonal (mesh scale), or when
        it references the same (welded) vertex twice.
    name : label used in error messages.

    Attributes (all C-contiguous)
    ----------
    vertices : (nv, 3) float64 — welded vertices actually used by triangles, m.
    tri_vertices : (m, 3) int64 — triangles indexing ``vertices`` (alias ``triangles``).
    vertex_map : (n_input,) int64 — input vertex → welded vertex (-1 if unreferenced).
    edge_vertices : (ne, 2) int64 — undirected edges, ``[lo, hi]``, sorted.
    tri_edges : (m, 3) int64 — edge ids in the order (v0v1, v1v2, v2v0).
    edge_n_tris : (ne,) int64 — number of triangles sharing each edge (1 = boundary,
        2 = manifold interior, >2 = non-manifold).
    edge_triangles : (ne, 2) int64 — the first two triangles sharing the edge (lowest
        ids), -1 where absent.
    tri_neighbors : (m, 3) int64 — the other triangle across edge k of triangle t
        (the first one if non-manifold), -1 on a boundary.
    normals : (m, 3) float64 — unit normals.
    areas : (m,) float64 — areas, m².
    bbox_lo, bbox_hi : (3,) float64 — axis-aligned bounding box, m.
    """

    def __init__(
        self,
        vertices: ArrayLike,
        triangles: ArrayLike,
        *,
        weld_tol: float = 0.0,
        area_rel_tol: float = 1e-12,
        name: str = "mesh",
    ) -> None:
        v, t = validate_mesh_arrays(vertices, triangles, where=name)
        n_in = v.shape[0]
        v, t, vmap = weld_vertices(v, t, weld_tol)

        # drop unreferenced vertices, keep first-appearance order
        used = np.zeros(v.shape[0], dtype=bool)
        used[t.ravel()] = True
        if not used.all():
            new_index = np.cumsum(used, dtype=np.int64) - 1
            new_index[~used] = -1
            v = v[used]
            t = new_index[t]
            vmap = new_index[vmap]
        self.vertices: np.ndarray = np.ascontiguousarray(v, dtype=np.float64)
        self.tri_vertices: np.ndarray = np.ascontiguousarray(t, dtype=np.int64)
        self.vertex_map: np.ndarray = np.ascontiguousarray(vmap, dtype=np.int64)
        assert self.vertex_map.shape == (n_in,)

        m = t.shape[0]
        self.bbox_lo: np.ndarray = np.ascontiguousarray(self.vertices.min(axis=0))
        self.bbox_hi: np.ndarray = np.ascontiguousarray(self.vertices.max(axis=0))
        scale = float(np.linalg.norm(self.bbox_hi - self.bbox_lo))

        # degenerate triangles
        rep = (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 2] == t[:, 0])
        if rep.any():
            i = int(np.flatnonzero(rep)[0])
            raise ValueError(
                f"{name}: triangle {i} is degenerate: it uses the same vertex twice "
                f"(welded vertex indices {t[i].tolist()})"
            )
        self.normals, self.areas = triangle_normals_areas(self.vertices, t)
        thresh = area_rel_tol * scale * scale
        small = self.areas <= thresh
        if small.any():
            i = int(np.flatnonzero(small)[0])
            raise ValueError(
                f"{name}: triangle {i} is degenerate: area {self.areas[i]:.3e} m² <= "
                f"{area_rel_tol:g} × (mesh scale {scale:.3e} m)²; vertices "
                f"{self.vertices[t[i]].tolist()}"
            )

        # edges
        nv = self.vertices.shape[0]
        directed = t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        lo = np.minimum(directed[:, 0], directed[:, 1])
        hi = np.maximum(directed[:, 0], directed[:, 1])
        keys = lo * nv + hi
        ukeys, inverse = np.unique(keys, return_inverse=True)
        inverse = inverse.reshape(-1)
        self.edge_vertices: np.ndarray = np.ascontiguousarray(
            np.stack([ukeys // nv, ukeys % nv], axis=1), dtype=np.int64
        )
        self.tri_edges: np.ndarray = np.ascontiguousarray(inverse.reshape(m, 3), dtype=np.int64)
        ne = ukeys.size
        self.edge_n_tris: np.ndarray = np.ascontiguousarray(
            np.bincount(inverse, minlength=ne), dtype=np.int64
        )
        # first two triangles per edge (lowest triangle ids): slots sorted by (edge, tri)
        tri_of_slot = np.repeat(np.arange(m, dtype=np.int64), 3)
        order = np.lexsort((tri_of_slot, inverse))
        e_sorted = inverse[order]
        t_sorted = tri_of_slot[order]
        start = np.searchsorted(e_sorted, np.arange(ne))
        et = np.full((ne, 2), -1, dtype=np.int64)
        et[:, 0] = t_sorted[start]
        has2 = self.edge_n_tris >= 2
        et[has2, 1] = t_sorted[start[has2] + 1]
        self.edge_triangles: np.ndarray = np.ascontiguousarray(et)
        a = et[self.tri_edges, 0]
        b = et[self.tri_edges, 1]
        me = np.arange(m, dtype=np.int64)[:, None]
        self.tri_neighbors: np.ndarray = np.ascontiguousarray(np.where(a == me, b, a))

    # ------------------------------------------------------------------ conveniences
    @property
    def triangles(self) -> np.ndarray:
        """Alias of :attr:`tri_vertices`."""
        return self.tri_vertices

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.tri_vertices.shape[0])

    @property
    def n_edges(self) -> int:
        return int(self.edge_vertices.shape[0])

    @property
    def is_closed(self) -> bool:
        """True when every edge is shared by exactly two triangles (watertight, manifold)."""
        return bool((self.edge_n_tris == 2).all())

    @property
    def centroids(self) -> np.ndarray:
        """(m, 3) triangle centroids, m."""
        return np.ascontiguousarray(self.vertices[self.tri_vertices].mean(axis=1))

    def surface_area(self) -> float:
        """Total area, m²."""
        return float(self.areas.sum())

    def signed_volume(self) -> float:
        """Enclosed volume in m³ (positive for outward normals on a closed mesh)."""
        p = self.vertices[self.tri_vertices]
        return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)

    def __repr__(self) -> str:
        return (
            f"MeshTopology({self.n_vertices} vertices, {self.n_triangles} triangles, "
            f"{self.n_edges} edges, bbox {self.bbox_lo.tolist()}..{self.bbox_hi.tolist()})"
        )


# --------------------------------------------------------------------------- generators


def _vec3(x: ArrayLike, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ValueError(f"{what} must be 3 finite numbers, got {x!r}")
    return a


def _unit(x: ArrayLike, what: str) -> np.ndarray:
    a = _vec3(x, what)
    n = float(np.linalg.norm(a))
    if n == 0.0:
        raise ValueError(f"{what} must be non-zero, got {x!r}")
    return a / n


def _frame(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit u, w with u × w = normal (normal unit)."""
    ref = np.eye(3)[int(np.argmin(np.abs(normal)))]
    u = np.cross(ref, normal)
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    return u, w


def _pack(v: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.ascontiguousarray(v, dtype=np.float64), np.ascontiguousarray(t, dtype=np.int64)


def box_mesh(
    lo: ArrayLike, hi: ArrayLike, *, inward: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box from corner ``lo`` to corner ``hi`` (m): 8 vertices, 12 triangles.

    Normals point outward (``inward=True``: into the box, for a container).
    """
    lo_, hi_ = _vec3(lo, "box_mesh lo"), _vec3(hi, "box_mesh hi")
    if not (hi_ > lo_).all():
        raise ValueError(f"box_mesh: need hi > lo on every axis, got lo={lo_}, hi={hi_}")
    # vertex i has bit 0 -> x, bit 1 -> y, bit 2 -> z
    v = np.array([[(hi_ if (i >> k) & 1 else lo_)[k] for k in range(3)] for i in range(8)])
    quads = [  # each listed counter-clockwise seen from outside
        (0, 2, 3, 1),  # z = lo  (normal -z)
        (4, 5, 7, 6),  # z = hi  (+z)
        (0, 1, 5, 4),  # y = lo  (-y)
        (2, 6, 7, 3),  # y = hi  (+y)
        (0, 4, 6, 2),  # x = lo  (-x)
        (1, 3, 7, 5),  # x = hi  (+x)
    ]
    t = []
    for a, b, c, d in quads:
        t += [(a, b, c), (a, c, d)]
    tri = np.array(t, dtype=np.int64)
    if inward:
        tri = tri[:, ::-1]
    return _pack(v, tri)


def plane_mesh(
    center: ArrayLike,
    normal: ArrayLike,
    size: float | Sequence[float],
    n_divisions: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Flat square (or rectangle) of ``2·n²`` triangles centred at ``center`` (m).

    ``size`` is the side length in m, or ``(size_u, size_w)``. The in-plane axes are
    u = normalise(e × normal) with e the coordinate axis least aligned with the normal,
    and w = normal × u. All triangles have unit normal ``normal``.
    """
    c = _vec3(center, "plane_mesh center")
    nrm = _unit(normal, "plane_mesh normal")
    s = np.broadcast_to(np.asarray(size, dtype=np.float64), (2,))
    if not (np.isfinite(s).all() and (s > 0).all()):
        raise ValueError(f"plane_mesh: size must be > 0, got {size!r}")
    n = int(n_divisions)
    if n < 1 or n != n_divisions:
        raise ValueError(f"plane_mesh: n_divisions must be an integer >= 1, got {n_divisions!r}")
    u, w = _frame(nrm)
    a = np.linspace(-0.5, 0.5, n + 1)
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    v = c + (a[i.ravel()] * s[0])[:, None] * u + (a[j.ravel()] * s[1])[:, None] * w
    idx = (i * (n + 1) + j)
    p00 = idx[:-1, :-1].ravel()
    p10 = idx[1:, :-1].ravel()
    p11 = idx[1:, 1:].ravel()
    p01 = idx[:-1, 1:].ravel()
    # counter-clockwise in (u, w), so the normal is u × w = normal
    t = np.concatenate([np.stack([p00, p10, p11], 1), np.stack([p00, p11, p01], 1)])
    return _pack(v, t)


def cylinder_mesh(
    center: ArrayLike,
    axis: ArrayLike,
    radius: float,
    length: float,
    n_segments: int = 32,
    capped: bool = False,
    inward: bool = False,
    *,
    n_axial: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Cylinder of ``radius`` and ``length`` (m) about ``axis`` through ``center`` (its mid-point).

    The side has ``n_segments`` facets around and ``n_axial`` rings along the axis
    (``2·n_segments·n_axial`` triangles); ``capped=True`` adds two fan discs
    (``n_segments`` triangles each, one centre vertex each), giving a closed mesh.
    Normals point away from the axis (``inward=True``: toward it, and into the
    cylinder on the caps).
    """
    c = _vec3(center, "cylinder_mesh center")
    ax = _unit(axis, "cylinder_mesh axis")
    if not (np.isfinite(radius) and radius > 0 and np.isfinite(length) and length > 0):
        raise ValueError(
            f"cylinder_mesh: radius and length must be > 0, got radius={radius}, length={length}"
        )
    ns, na = int(n_segments), int(n_axial)
    if ns < 3 or ns != n_segments:
        raise ValueError(f"cylinder_mesh: n_segments must be an integer >= 3, got {n_segments!r}")
    if na < 1 or na != n_axial:
        raise ValueError(f"cylinder_mesh: n_axial must be an integer >= 1, got {n_axial!r}")
    u, w = _frame(ax)  # u × w = ax
    phi = 2.0 * np.pi * np.arange(ns) / ns
    ring = radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w)  # (ns, 3)
    s = np.linspace(-0.5 * length, 0.5 * length, na + 1)
    v = (c + s[:, None, None] * ax + ring[None, :, :]).reshape(-1, 3)
    k = np.arange(ns)
    k1 = (k + 1) % ns
    tris = []
    for r in range(na):
        b0, b1 = r * ns, (r + 1) * ns
        # going around in +phi is counter-clockwise about +ax; outward normal = dphi × dax
        tris.append(np.stack([b0 + k, b0 + k1, b1 + k1], 1))
        tris.append(np.stack([b0 + k, b1 + k1, b1 + k], 1))
    t = np.concatenate(tris)
    if capped:
        i_lo, i_hi = v.shape[0], v.shape[0] + 1
        v = np.vstack([v, c - 0.5 * length * ax, c + 0.5 * length * ax])
        top = na * ns
        cap_lo = np.stack([np.full(ns, i_lo), k1, k], 1)  # normal -ax
        cap_hi = np.stack([np.full(ns, i_hi), top + k, top + k1], 1)  # normal +ax
        t = np.concatenate([t, cap_lo, cap_hi])
    if inward:
        t = t[:, ::-1]
    return _pack(v, t)
