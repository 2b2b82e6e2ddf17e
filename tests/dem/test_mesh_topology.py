"""MeshTopology: validation, welding, edges, normals; mesh generators."""

from __future__ import annotations

import numpy as np
import pytest

from dem.geometry.mesh import (
    MeshTopology,
    box_mesh,
    cylinder_mesh,
    plane_mesh,
    weld_vertices,
)


def _check_edges_consistent(topo: MeshTopology) -> None:
    t, e = topo.tri_vertices, topo.edge_vertices
    for k in range(3):
        a, b = t[:, k], t[:, (k + 1) % 3]
        ev = e[topo.tri_edges[:, k]]
        assert np.array_equal(ev[:, 0], np.minimum(a, b))
        assert np.array_equal(ev[:, 1], np.maximum(a, b))
    assert (e[:, 0] < e[:, 1]).all()
    assert topo.edge_n_tris.sum() == 3 * topo.n_triangles


def _contiguous(topo: MeshTopology) -> None:
    for name in ("vertices", "tri_vertices", "edge_vertices", "tri_edges", "normals", "areas",
                 "bbox_lo", "bbox_hi", "edge_triangles", "tri_neighbors", "edge_n_tris"):
        a = getattr(topo, name)
        assert a.flags.c_contiguous, name
        assert a.dtype in (np.float64, np.int64), name


def test_box_counts_and_orientation():
    v, t = box_mesh([0, 0, 0], [1.0, 2.0, 3.0])
    topo = MeshTopology(v, t)
    assert (topo.n_vertices, topo.n_triangles, topo.n_edges) == (8, 12, 18)
    assert topo.is_closed
    _check_edges_consistent(topo)
    _contiguous(topo)
    assert topo.signed_volume() == pytest.approx(6.0)
    assert topo.surface_area() == pytest.approx(22.0)
    assert np.allclose(np.linalg.norm(topo.normals, axis=1), 1.0)
    out = np.einsum("ij,ij->i", topo.normals, topo.centroids - [0.5, 1.0, 1.5])
    assert (out > 0).all()
    np.testing.assert_array_equal(topo.bbox_lo, [0, 0, 0])
    np.testing.assert_array_equal(topo.bbox_hi, [1, 2, 3])
    # every triangle has three neighbours on a closed mesh, and adjacency is symmetric
    assert (topo.tri_neighbors >= 0).all()
    for tri in range(topo.n_triangles):
        for nb in topo.tri_neighbors[tri]:
            assert tri in topo.tri_neighbors[nb]
    inward = MeshTopology(*box_mesh([0, 0, 0], [1.0, 2.0, 3.0], inward=True))
    assert inward.signed_volume() == pytest.approx(-6.0)


@pytest.mark.parametrize("n", [1, 2, 5])
def test_plane_grid(n):
    normal = np.array([0.3, -0.4, 0.866])
    v, t = plane_mesh([1.0, 2.0, 3.0], normal, 2.0, n)
    topo = MeshTopology(v, t)
    assert topo.n_triangles == 2 * n * n
    assert topo.n_vertices == (n + 1) ** 2
    assert topo.n_edges == 2 * n * (n + 1) + n * n
    assert (topo.edge_n_tris == 1).sum() == 4 * n  # boundary edges
    _check_edges_consistent(topo)
    unit = normal / np.linalg.norm(normal)
    np.testing.assert_allclose(topo.normals, np.broadcast_to(unit, (2 * n * n, 3)), atol=1e-12)
    assert topo.surface_area() == pytest.approx(4.0)
    assert np.allclose((topo.vertices - [1, 2, 3]) @ unit, 0.0, atol=1e-12)


def test_plane_rectangle():
    topo = MeshTopology(*plane_mesh([0, 0, 0], [0, 0, 1], (2.0, 0.5), 3))
    assert topo.surface_area() == pytest.approx(1.0)
    np.testing.assert_allclose(topo.normals[:, 2], 1.0)


@pytest.mark.parametrize("capped", [False, True])
@pytest.mark.parametrize("inward", [False, True])
def test_cylinder_normals(capped, inward):
    c = np.array([0.1, 0.2, 0.3])
    ax = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    ns, R, L = 24, 0.4, 1.2
    topo = MeshTopology(*cylinder_mesh(c, ax, R, L, ns, capped=capped, inward=inward, n_axial=2))
    side = 2 * ns * 2
    assert topo.n_triangles == side + (2 * ns if capped else 0)
    assert topo.is_closed == capped
    _check_edges_consistent(topo)
    rel = topo.centroids - c
    axial = rel @ ax
    radial = rel - axial[:, None] * ax
    sign = -1.0 if inward else 1.0
    s_side = np.einsum("ij,ij->i", topo.normals[:side], radial[:side])
    assert (sign * s_side > 0).all()
    assert np.allclose(topo.normals[:side] @ ax, 0.0, atol=1e-12)
    if capped:
        cap = topo.normals[side:] @ ax
        assert (sign * cap * np.sign(axial[side:]) > 0.999).all()
        vol = np.pi * R**2 * L * (ns / (2 * np.pi)) * np.sin(2 * np.pi / ns)  # inscribed polygon
        assert topo.signed_volume() == pytest.approx(sign * vol)
    ring = topo.vertices[np.unique(topo.tri_vertices[:side])] - c
    ring_r = np.linalg.norm(ring - (ring @ ax)[:, None] * ax, axis=1)
    np.testing.assert_allclose(ring_r, R)
    assert np.abs(ring @ ax).max() == pytest.approx(L / 2)


def test_degenerate_triangle_named():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], float)
    t = np.array([[0, 1, 2], [0, 1, 3]])  # triangle 1 is collinear
    with pytest.raises(ValueError, match="triangle 1 is degenerate"):
        MeshTopology(v, t)
    with pytest.raises(ValueError, match="triangle 0 is degenerate.*same vertex"):
        MeshTopology(v, [[0, 0, 2], [0, 1, 2]])
    # duplicate coordinates weld into a repeated vertex -> degenerate
    v2 = np.vstack([v, [[1, 0, 0]]])
    with pytest.raises(ValueError, match="triangle 1 is degenerate"):
        MeshTopology(v2, [[0, 1, 2], [1, 4, 2]])
    # near-zero area relative to mesh scale
    v3 = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 1e-14, 0]], float)
    with pytest.raises(ValueError, match="triangle 1 is degenerate: area"):
        MeshTopology(v3, [[0, 1, 2], [0, 1, 3]])


@pytest.mark.parametrize(
    "verts, tris, msg",
    [
        (np.zeros((3, 2)), [[0, 1, 2]], r"vertices must have shape \(n, 3\)"),
        ([[0, 0, 0], [1, 0, np.nan], [0, 1, 0]], [[0, 1, 2]], "vertex 1 has non-finite"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2], [0, 1, 3]], "triangle 1 .* out of range"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, -1]], "triangle 0 .* out of range"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0.0, 1.0, 2.0]], "must be integers"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.zeros((0, 3), int), "no triangles"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1]], r"triangles must have shape \(m, 3\)"),
    ],
)
def test_validation_errors(verts, tris, msg):
    with pytest.raises(ValueError, match=msg):
        MeshTopology(verts, tris, name="part.stl")


def test_welding_and_unreferenced_vertices():
    # two triangles given as a triangle soup (6 vertices, 2 shared), plus an unused vertex
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [9, 9, 9]], float)
    t = np.array([[0, 1, 2], [3, 4, 5]])
    topo = MeshTopology(v, t)
    assert topo.n_vertices == 4 and topo.n_edges == 5
    assert topo.vertex_map.tolist() == [0, 1, 2, 1, 3, 2, -1]
    assert topo.tri_neighbors.tolist() == [[-1, 1, -1], [-1, -1, 0]]
    np.testing.assert_array_equal(topo.bbox_hi, [1, 1, 0])  # unused vertex dropped
    # tolerant welding
    v[3] += 1e-9
    assert MeshTopology(v, t).n_vertices == 5
    assert MeshTopology(v, t, weld_tol=1e-6).n_vertices == 4
    # -0.0 and 0.0 weld
    w, tt, vm = weld_vertices(np.array([[0.0, 0, 0], [-0.0, 0, 0]]), np.array([[0, 1, 1]]))
    assert w.shape == (1, 3) and vm.tolist() == [0, 0]


def test_generator_argument_errors():
    with pytest.raises(ValueError, match="hi > lo"):
        box_mesh([0, 0, 0], [1, 0, 1])
    with pytest.raises(ValueError, match="normal must be non-zero"):
        plane_mesh([0, 0, 0], [0, 0, 0], 1.0)
    with pytest.raises(ValueError, match="n_segments"):
        cylinder_mesh([0, 0, 0], [0, 1, 0], 1.0, 1.0, 2)
