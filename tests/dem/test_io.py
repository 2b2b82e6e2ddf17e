"""STL and VTK XML input/output."""

from __future__ import annotations

import os
import struct
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from dem.geometry.mesh import MeshTopology, box_mesh, cylinder_mesh
from dem.io import read_pvd, read_stl, write_mesh, write_particles, write_pvd, write_stl


def _same_mesh(v1, t1, v2, t2, atol=0.0):
    """Same triangles (as coordinate triples, same winding) irrespective of vertex numbering."""
    assert t1.shape == t2.shape
    np.testing.assert_allclose(v1[t1], v2[t2], atol=atol, rtol=0)


def _binary_stl_bytes(corners: np.ndarray, header: bytes) -> bytes:
    out = [header[:80].ljust(80, b" "), struct.pack("<I", len(corners))]
    for tri in corners:
        out.append(struct.pack("<3f", 0, 0, 0) + struct.pack("<9f", *tri.ravel()) + b"\0\0")
    return b"".join(out)


# --------------------------------------------------------------------------- STL


@pytest.mark.parametrize("binary", [True, False])
def test_stl_roundtrip(tmp_path, binary):
    v, t = cylinder_mesh([0.1, 0.2, 0.3], [0, 1, 0], 0.35, 0.8, 20, capped=True)
    f = tmp_path / "drum.stl"
    write_stl(f, v, t, binary=binary, name="drum shell")
    v2, t2 = read_stl(f)
    assert v2.shape == v.shape  # welded back to the shared vertices
    _same_mesh(v, t, v2, t2, atol=1e-6 if binary else 0.0)  # binary is float32
    assert v2.dtype == np.float64 and t2.dtype == np.int64
    assert v2.flags.c_contiguous and t2.flags.c_contiguous
    topo = MeshTopology(v2, t2)
    assert topo.is_closed and topo.signed_volume() > 0
    head = f.read_bytes()[:5]
    assert (head == b"solid") != binary  # our binary header never starts with "solid"
    assert not [p for p in os.listdir(tmp_path) if p != "drum.stl"]  # no temp left behind


def test_binary_stl_with_solid_header(tmp_path):
    v, t = box_mesh([0, 0, 0], [1, 2, 3])
    f = tmp_path / "solid_header.stl"
    f.write_bytes(_binary_stl_bytes(v[t], b"solid exported by some CAD tool"))
    v2, t2 = read_stl(f)
    assert v2.shape == (8, 3) and t2.shape == (12, 3)
    _same_mesh(v, t, v2, t2)
    f.write_bytes(f.read_bytes()[:-7])
    with pytest.raises(ValueError, match=r"solid_header\.stl: truncated binary STL.*triangle 11"):
        read_stl(f)


def test_ascii_stl_variants(tmp_path):
    text = """solid two
facet normal 0 0 1
 outer loop
  vertex 0 0 0
  vertex 1 0 0
  vertex 0 1 0
 endloop
endfacet
FACET NORMAL 0 0 0
 OUTER LOOP
  VERTEX 1 0 0
  VERTEX 1 1 0
  VERTEX 0 1 0
 ENDLOOP
ENDFACET
endsolid two
"""
    f = tmp_path / "two.stl"
    f.write_text(text)
    v, t = read_stl(f)
    assert v.shape == (4, 3) and t.tolist() == [[0, 1, 2], [1, 3, 2]]


def test_stl_truncated_and_bad_files(tmp_path):
    v, t = box_mesh([0, 0, 0], [1, 1, 1])
    good = tmp_path / "good.stl"
    write_stl(good, v, t)
    data = good.read_bytes()

    f = tmp_path / "cut.stl"
    f.write_bytes(data[:-30])
    with pytest.raises(ValueError, match=r"cut\.stl.*truncated.*triangle 11"):
        read_stl(f)
    f.write_bytes(data[:50])
    with pytest.raises(ValueError, match=r"cut\.stl.*truncated"):
        read_stl(f)

    write_stl(good, v, t, binary=False)
    text = good.read_text()
    cut = text.index("endloop", len(text) // 2)  # inside a facet
    f.write_text(text[:cut])
    with pytest.raises(ValueError, match=r"cut\.stl.*triangle \d+ is malformed or incomplete"):
        read_stl(f)
    cut = text.index("facet normal", len(text) // 2)  # between facets
    f.write_text(text[:cut])
    with pytest.raises(ValueError, match=r"cut\.stl.*truncated: no 'endsolid' after triangle \d+"):
        read_stl(f)
    f.write_text(text.replace("endsolid drumopt\n", ""))
    with pytest.raises(ValueError, match=r"cut\.stl.*no 'endsolid'"):
        read_stl(f)
    f.write_text(text.replace("vertex 1.0 1.0 1.0", "vertex 1.0 nan 1.0", 1))
    with pytest.raises(ValueError, match=r"cut\.stl: triangle \d+ has non-finite"):
        read_stl(f)
    f.write_text(text.replace("vertex 1.0 1.0 1.0", "vertex 1.0 x 1.0", 1))
    with pytest.raises(ValueError, match=r"cut\.stl: triangle \d+ has unparsable"):
        read_stl(f)

    f.write_bytes(b"x" * 80 + struct.pack("<I", 0))
    with pytest.raises(ValueError, match=r"cut\.stl: contains no triangles"):
        read_stl(f)
    f.write_text("solid empty\nendsolid empty\n")
    with pytest.raises(ValueError, match=r"cut\.stl: contains no triangles"):
        read_stl(f)
    with pytest.raises(ValueError, match=r"missing\.stl: cannot read"):
        read_stl(tmp_path / "missing.stl")


def test_stl_welding_tolerance(tmp_path):
    corners = np.array(
        [[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0], [0, 1 + 1e-7, 0]]], float
    )
    f = tmp_path / "soup.stl"
    f.write_bytes(_binary_stl_bytes(corners, b"soup"))
    v, t = read_stl(f)
    assert v.shape == (5, 3)
    v, t = read_stl(f, weld_tol=1e-5)
    assert v.shape == (4, 3)
    assert MeshTopology(v, t).n_edges == 5


def test_write_stl_validates(tmp_path):
    with pytest.raises(ValueError, match="bad.stl.*triangle 0 .* out of range"):
        write_stl(tmp_path / "bad.stl", np.zeros((3, 3)), [[0, 1, 3]])
    assert not (tmp_path / "bad.stl").exists()


# --------------------------------------------------------------------------- VTK


@pytest.mark.parametrize("binary", [True, False])
def test_vtk_particles_roundtrip(tmp_path, binary):
    rng = np.random.default_rng(1)
    n = 37
    pos = rng.random((n, 3))
    rad = 0.01 + 0.005 * rng.random(n)
    vel = rng.normal(size=(n, 3))
    mat = rng.integers(0, 3, n).astype(np.int32)
    exc = rng.random(n) > 0.5
    f = tmp_path / "p.vtu"
    write_particles(f, pos, rad, {"velocity": vel, "material": mat, "excavated": exc}, binary=binary)

    root = ET.parse(f).getroot()  # plain XML: what ParaView's reader sees
    assert root.get("type") == "UnstructuredGrid"
    piece = root.find("UnstructuredGrid/Piece")
    assert piece.get("NumberOfPoints") == str(n) and piece.get("NumberOfCells") == str(n)
    names = [el.get("Name") for el in piece.findall("PointData/DataArray")]
    assert names == ["radius", "velocity", "material", "excavated"]
    rtol = 0.0 if binary else 1e-11  # meshio's ASCII keeps 12 significant digits
    if not binary:
        r_text = piece.find("PointData/DataArray[@Name='radius']").text.split()
        np.testing.assert_allclose(np.array(r_text, float), rad, rtol=rtol, atol=0)

    d = meshio.read(f)
    np.testing.assert_allclose(d.points, pos, rtol=rtol, atol=1e-300)
    np.testing.assert_allclose(d.point_data["radius"], rad, rtol=rtol, atol=0)
    np.testing.assert_allclose(d.point_data["velocity"], vel, rtol=rtol, atol=1e-300)
    np.testing.assert_array_equal(d.point_data["material"], mat)
    np.testing.assert_array_equal(d.point_data["excavated"], exc.astype(np.uint8))
    assert [c.type for c in d.cells] == ["vertex"]
    np.testing.assert_array_equal(d.cells[0].data.ravel(), np.arange(n))


def test_vtk_particles_errors_and_empty(tmp_path):
    f = tmp_path / "p.vtu"
    with pytest.raises(ValueError, match=r"p\.vtu: array 'v' must have shape \(2,\)"):
        write_particles(f, np.zeros((2, 3)), np.ones(2), {"v": np.zeros(3)})
    with pytest.raises(ValueError, match="reserved"):
        write_particles(f, np.zeros((2, 3)), np.ones(2), {"radius": np.zeros(2)})
    with pytest.raises(ValueError, match="positions row 1 is non-finite"):
        write_particles(f, [[0, 0, 0], [np.inf, 0, 0]], np.ones(2))
    assert not f.exists() and not list(tmp_path.iterdir())  # nothing written, no temporary left
    write_particles(f, np.zeros((0, 3)), np.zeros(0))  # an empty frame is a valid file
    piece = ET.parse(f).getroot().find("UnstructuredGrid/Piece")
    assert piece.get("NumberOfPoints") == "0" and piece.get("NumberOfCells") == "0"


@pytest.mark.parametrize("binary", [True, False])
def test_vtk_mesh_roundtrip(tmp_path, binary):
    v, t = box_mesh([0, 0, 0], [1, 2, 3])
    wear = np.linspace(0, 1, 12)
    f = tmp_path / "m.vtu"
    write_mesh(f, v, t, cell_data={"wear": wear, "normal": MeshTopology(v, t).normals},
               point_data={"id": np.arange(8)}, binary=binary)
    d = meshio.read(f)
    assert [c.type for c in d.cells] == ["triangle"]
    np.testing.assert_array_equal(d.points, v)  # whole numbers: exact in ASCII too
    np.testing.assert_array_equal(d.cells[0].data, t)
    np.testing.assert_allclose(d.cell_data["wear"][0], wear, rtol=0.0 if binary else 1e-11, atol=0)
    assert d.cell_data["normal"][0].shape == (12, 3)
    np.testing.assert_array_equal(d.point_data["id"], np.arange(8))
    with pytest.raises(ValueError, match=r"m\.vtu: array 'wear' must have shape \(12,\)"):
        write_mesh(f, v, t, cell_data={"wear": np.zeros(8)})


def test_pvd(tmp_path):
    entries = [(0.0, "p_0000.vtp"), (0.05, "p_0001.vtp"), (0.05, "drum_0001.vtp", 1)]
    f = tmp_path / "run.pvd"
    write_pvd(f, entries)
    root = ET.parse(f).getroot()
    assert root.get("type") == "Collection"
    ds = root.findall("Collection/DataSet")
    assert [d.get("file") for d in ds] == ["p_0000.vtp", "p_0001.vtp", "drum_0001.vtp"]
    assert read_pvd(f) == [(0.0, "p_0000.vtp", 0), (0.05, "p_0001.vtp", 0), (0.05, "drum_0001.vtp", 1)]
    with pytest.raises(ValueError, match="entry 1 has a non-finite time"):
        write_pvd(f, [(0.0, "a.vtp"), (float("nan"), "b.vtp")])
    assert len(read_pvd(f)) == 3  # failed write left the old file intact


# --------------------------------------------------------------------------- atomic writes


def test_atomic_writes_replace_whole_files_or_leave_them(tmp_path):
    from dem.io import atomic_path, write_text

    f = tmp_path / "frame.vtu"
    write_text(f, "old")
    os.chmod(f, 0o640)
    with pytest.raises(RuntimeError):
        with atomic_path(f) as tmp:
            assert tmp.parent == tmp_path and tmp.suffix == ".vtu" and tmp != f
            tmp.write_text("half")
            raise RuntimeError("the writer failed")
    assert f.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["frame.vtu"]
    with atomic_path(f) as tmp:
        tmp.write_text("new")
        assert f.read_text() == "old"  # a reader still sees the old file until the end
    assert f.read_text() == "new" and (f.stat().st_mode & 0o777) == 0o640  # the old file's permissions
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frame.vtu"]
    with pytest.raises(ValueError, match="directory .* does not exist"):
        with atomic_path(tmp_path / "no" / "f.vtu"):
            pass
