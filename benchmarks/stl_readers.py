"""How STL readers take damaged files: drumopt's ``read_stl`` against numpy-stl and meshio.

Writes a 12-triangle box (binary and ASCII) and nine damaged variants (cut short, no
``endsolid``, a NaN or an unparsable coordinate, no triangles), reads each with every reader
and prints what it returned: an error, or how many triangles and whether all are finite. A
reader that returns fewer triangles without an error hands the engine a drum with a hole.
The libraries are not drumopt dependencies: ``pip install numpy-stl meshio`` first.

    python benchmarks/stl_readers.py
"""
from __future__ import annotations

import struct
import tempfile
import warnings
from pathlib import Path

import numpy as np

from dem.geometry.mesh import box_mesh
from dem.io import read_stl, write_stl


def cases(d: Path) -> dict[str, bytes]:
    v, t = box_mesh([0, 0, 0], [1, 1, 1])
    write_stl(d / "b.stl", v, t)
    write_stl(d / "a.stl", v, t, binary=False)
    data, text = (d / "b.stl").read_bytes(), (d / "a.stl").read_text()
    return {
        "binary, last 30 bytes cut": data[:-30],
        "binary, first 50 bytes only": data[:50],
        "ascii, cut inside a facet": text[:text.index("endloop", len(text) // 2)].encode(),
        "ascii, cut between facets": text[:text.index("facet normal", len(text) // 2)].encode(),
        "ascii, no endsolid": text.replace("endsolid drumopt\n", "").encode(),
        "ascii, a NaN coordinate": text.replace("vertex 1.0 1.0 1.0", "vertex 1.0 nan 1.0", 1).encode(),
        "ascii, an unparsable coordinate": text.replace("vertex 1.0 1.0 1.0", "vertex 1.0 x 1.0", 1).encode(),
        "binary, zero triangles": b"x" * 80 + struct.pack("<I", 0),
        "ascii, empty solid": b"solid empty\nendsolid empty\n",
    }


def _drumopt(f: Path) -> np.ndarray:
    v, t = read_stl(f)
    return v[t]


def readers() -> dict:
    out = {"drumopt": _drumopt}
    try:
        from stl import mesh as npstl

        out["numpy-stl"] = lambda f: npstl.Mesh.from_file(str(f)).vectors
    except ImportError:
        pass
    try:
        import meshio

        def _meshio(f):
            m = meshio.read(f, file_format="stl")
            return m.points[m.cells[0].data] if m.cells else np.zeros((0, 3, 3))

        out["meshio"] = _meshio
    except ImportError:
        pass
    return out


def main() -> int:
    d = Path(tempfile.mkdtemp())
    rs = readers()
    for name, data in cases(d).items():
        f = d / "case.stl"
        f.write_bytes(data)
        row = []
        for lib, read in rs.items():
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    tri = np.asarray(read(f))
                row.append(f"{lib}: {tri.shape[0]} triangles{'' if np.isfinite(tri).all() else ', non-finite'}")
            except Exception as exc:  # what the user would see
                row.append(f"{lib}: {type(exc).__name__}: {str(exc)[:50]}")
        print(f"{name:32s} | " + " | ".join(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
