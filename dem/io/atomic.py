"""Atomic file writes: a reader sees the old file or the new one, never half of one.

The one helper that ``dem`` and ``studies`` write every file with (summaries, timeseries,
caches, meshes, VTK). ``surrogate`` and ``optimise`` do not import ``dem`` (docs/design.md §2),
so the surrogate's files go through ``surrogate.io``'s own writer.
"""
from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import IO, Any, Iterator

PathLike = str | os.PathLike

__all__ = ["atomic_path", "atomic_write", "write_text", "write_json"]


@contextlib.contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """A temporary path next to ``path`` (same suffix) for a writer that takes only a file
    name (e.g. meshio); on success it is flushed to disk and ``os.replace``-d onto ``path``.

    Readers never see a half-written file; on an exception the temporary file is removed
    and ``path`` is left untouched. The final file gets the existing file's permissions,
    or 0644 for a new one.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise ValueError(f"cannot write {path}: directory {directory} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}", dir=directory)
    os.close(fd)
    try:
        yield Path(tmp)
        fd = os.open(tmp, os.O_RDONLY)  # on disk before it replaces the old file, whoever wrote it
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        try:
            perm = path.stat().st_mode & 0o777
        except FileNotFoundError:
            perm = 0o644
        os.chmod(tmp, perm)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_write(path: PathLike, mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file next to ``path`` (:func:`atomic_path`), closed, flushed to disk and
    moved onto ``path`` on success; on an exception ``path`` is left untouched."""
    if "w" not in mode:
        raise ValueError(f"atomic_write: mode must be a write mode, got {mode!r}")
    with atomic_path(path) as tmp:
        kw = {} if "b" in mode else {"encoding": "utf-8", "newline": "\n"}
        with open(tmp, mode, **kw) as f:
            yield f


def write_text(path: PathLike, text: str, *, make_parents: bool = True) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically, making its directory first by default."""
    path = Path(path)
    if make_parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, "w") as f:
        f.write(text)


def write_json(path: PathLike, data: Any, *, indent: int | None = 2, make_parents: bool = True,
               **dumps: Any) -> None:
    """Write ``data`` as JSON (``indent``, more :func:`json.dumps` options) to ``path`` atomically,
    with a final newline."""
    write_text(path, json.dumps(data, indent=indent, **dumps) + "\n", make_parents=make_parents)
