"""STL reading and writing (ASCII and binary).

Coordinates are taken as metres (STL files carry no unit; scale on the caller's side).
Facet normals stored in a file are ignored on read: the orientation is the vertex order
(counter-clockwise seen from the side the normal points to, see :mod:`dem.geometry.mesh`).

Written here rather than taken from numpy-stl or meshio: both return damaged files without
an error (numpy-stl reads 11 of 12 triangles of a binary file cut short; meshio reads an
ASCII file without ``endsolid``; both take NaN coordinates), and the checks below would be
needed around either (``benchmarks/stl_readers.py``, docs/engine.md).
"""

from __future__ import annotations

import os
import re
import struct
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from dem.geometry.mesh import triangle_normals_areas, validate_mesh_arrays, weld_vertices

from .atomic import atomic_write

__all__ = ["read_stl", "write_stl"]

PathLike = str | os.PathLike

_BIN_DTYPE = np.dtype(
    [("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")]
)  # 50 bytes per facet
assert _BIN_DTYPE.itemsize == 50


# --------------------------------------------------------------------------- reading


def read_stl(path: PathLike, *, weld_tol: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Read an ASCII or binary STL file.

    Format detection: a file whose size is exactly ``84 + 50·m`` (m = the uint32 at
    byte 80) is binary, even if its header starts with ``solid`` (unless the whole file
    is ASCII text ending in ``endsolid``); otherwise a file starting with ``solid``
    whose body is ASCII text is parsed as ASCII; anything else is a damaged binary file.

    Parameters
    ----------
    path : file to read.
    weld_tol : vertex weld distance relative to the bounding-box diagonal; 0 (default)
        merges bit-identical coordinates only.

    Returns
    -------
    vertices : (n, 3) float64, welded, in order of first appearance.
    triangles : (m, 3) int64 indices into ``vertices``.

    Raises
    ------
    ValueError naming the file (and the triangle index where relevant) for unreadable,
    truncated or empty files and non-finite coordinates.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"STL file {path}: cannot read ({exc.strerror or exc})") from None
    size = len(data)
    if size >= 84:
        (m,) = struct.unpack_from("<I", data, 80)
        expected = 84 + 50 * m
    else:
        m, expected = -1, -1
    is_solid = data[:1024].lstrip().lower().startswith(b"solid")

    # text after the first line is plain ASCII (a binary body almost never is)
    ascii_body = is_solid and data[data.find(b"\n") + 1 :].isascii()
    looks_ascii = ascii_body and b"endsolid" in data[-1024:].lower()
    if size == expected and not looks_ascii:
        corners = _parse_binary(data, m, path)
    elif ascii_body:
        corners = _parse_ascii(data, path)
    elif size < 84:
        raise ValueError(
            f"STL file {path}: truncated or not an STL file ({size} bytes; a binary STL "
            f"needs at least 84, an ASCII STL starts with 'solid')"
        )
    elif size < expected:
        raise ValueError(
            f"STL file {path}: truncated binary STL: header says {m} triangles "
            f"({expected} bytes) but the file has {size} bytes "
            f"(triangle {(size - 84) // 50} is incomplete)"
        )
    else:
        raise ValueError(
            f"STL file {path}: not a valid binary STL: header says {m} triangles "
            f"({expected} bytes) but the file has {size} bytes"
        )

    if corners.shape[0] == 0:
        raise ValueError(f"STL file {path}: contains no triangles")
    bad = ~np.isfinite(corners).all(axis=(1, 2))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"STL file {path}: triangle {i} has non-finite vertex coordinates "
            f"{corners[i].tolist()}"
        )
    ntri = corners.shape[0]
    v = corners.reshape(-1, 3)
    t = np.arange(3 * ntri, dtype=np.int64).reshape(ntri, 3)
    v, t, _ = weld_vertices(v, t, weld_tol)
    return v, t


def _parse_binary(data: bytes, m: int, path: Path) -> np.ndarray:
    rec = np.frombuffer(data, dtype=_BIN_DTYPE, count=m, offset=84)
    return rec["v"].astype(np.float64)


_FACET_RE = re.compile(
    rb"facet\s+normal\s+\S+\s+\S+\s+\S+\s+outer\s+loop\s+"
    rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)\s+"
    rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)\s+"
    rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)\s+"
    rb"endloop\s+endfacet\b",
    re.IGNORECASE,
)
_FACET_START_RE = re.compile(rb"(?<![a-z_])facet\s+normal\b", re.IGNORECASE)
_ENDSOLID_RE = re.compile(rb"\bendsolid\b", re.IGNORECASE)


def _parse_ascii(data: bytes, path: Path) -> np.ndarray:
    starts = [mt.start() for mt in _FACET_START_RE.finditer(data)]
    rows: list[tuple[bytes, ...]] = []
    for i, pos in enumerate(starts):
        mt = _FACET_RE.match(data, pos)
        if mt is None:
            snippet = data[pos : pos + 60].split(b"\n")[0].decode("ascii", "replace")
            raise ValueError(
                f"STL file {path}: ASCII triangle {i} is malformed or incomplete "
                f"(file truncated?) near byte {pos}: {snippet!r}"
            )
        rows.append(mt.groups())
    if not rows:
        raise ValueError(f"STL file {path}: contains no triangles (ASCII STL without facets)")
    last_end = _FACET_RE.match(data, starts[-1]).end()  # type: ignore[union-attr]
    if _ENDSOLID_RE.search(data, last_end) is None:
        raise ValueError(
            f"STL file {path}: ASCII STL is truncated: no 'endsolid' after triangle "
            f"{len(rows) - 1}"
        )
    try:
        corners = np.array(rows, dtype=np.float64)
    except ValueError:
        for i, row in enumerate(rows):
            try:
                [float(x) for x in row]
            except ValueError:
                raise ValueError(
                    f"STL file {path}: triangle {i} has unparsable coordinates "
                    f"{[x.decode('ascii', 'replace') for x in row]}"
                ) from None
        raise
    return corners.reshape(-1, 3, 3)


# --------------------------------------------------------------------------- writing


def write_stl(
    path: PathLike,
    vertices: ArrayLike,
    triangles: ArrayLike,
    binary: bool = True,
    name: str = "drumopt",
) -> None:
    """Write a triangle mesh to an STL file atomically (temp file + ``os.replace``).

    Parameters
    ----------
    path : output file.
    vertices : (n, 3) float, m.  triangles : (m, 3) int.
    binary : binary (float32 coordinates) or ASCII (17 significant digits, exact
        float64 round-trip).
    name : solid name (ASCII) / header text (binary; the header never starts with
        ``solid`` so other readers do not mistake the file for ASCII).
    """
    path = Path(path)
    v, t = validate_mesh_arrays(vertices, triangles, where=f"write_stl {path}")
    normals, _ = triangle_normals_areas(v, t)
    clean = "".join(ch if 32 <= ord(ch) < 127 else "_" for ch in str(name)).strip() or "drumopt"
    if binary:
        header = f"binary STL {clean}".encode("ascii")[:80].ljust(80, b" ")
        rec = np.zeros(t.shape[0], dtype=_BIN_DTYPE)
        rec["normal"] = normals
        rec["v"] = v[t]
        with atomic_write(path, "wb") as f:
            f.write(header)
            f.write(struct.pack("<I", t.shape[0]))
            f.write(rec.tobytes())
    else:
        clean = clean.replace(" ", "_")
        p = v[t].tolist()
        nl = normals.tolist()
        lines = [f"solid {clean}\n"]
        for k in range(t.shape[0]):
            n = nl[k]
            a, b, c = p[k]
            lines.append(
                f"  facet normal {n[0]!r} {n[1]!r} {n[2]!r}\n    outer loop\n"
                f"      vertex {a[0]!r} {a[1]!r} {a[2]!r}\n"
                f"      vertex {b[0]!r} {b[1]!r} {b[2]!r}\n"
                f"      vertex {c[0]!r} {c[1]!r} {c[2]!r}\n"
                f"    endloop\n  endfacet\n"
            )
        lines.append(f"endsolid {clean}\n")
        with atomic_write(path, "w") as f:
            f.write("".join(lines))
