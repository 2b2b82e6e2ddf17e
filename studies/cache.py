"""Content-addressed cache of DEM runs: one JSON file per run.

The key of a run is the sha256 of the canonical JSON of its fully resolved run config
(evaluator and its version, preset, overrides, design point, seed) together with the
drumopt code version. Files are written atomically (temp file + ``os.replace``), so an
interrupted study leaves either a complete entry or none, and resuming loads what is there.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from studies.config import canonical_json

__all__ = ["code_version", "run_key", "RunCache", "atomic_write_text"]


def code_version() -> str:
    """drumopt's installed version (part of every cache key)."""
    try:
        return version("drumopt")
    except PackageNotFoundError:  # pragma: no cover
        return "unknown"


def run_key(run_config: dict[str, Any], code: str | None = None) -> str:
    """sha256 hex digest identifying one run."""
    payload = {"code_version": code or code_version(), "run": run_config}
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that readers see the old or the new file, never half."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


class RunCache:
    """A directory of ``<key[:2]>/<key>.json`` entries: ``{"key", "config", "result"}``."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        """The cached result of run ``key``, or None (a corrupt entry counts as missing)."""
        try:
            entry = json.loads(self.path(key).read_text(encoding="utf-8"))
        except (FileNotFoundError, json.JSONDecodeError):
            return None
        return entry.get("result") if entry.get("key") == key else None

    def put(self, key: str, config: dict[str, Any], result: dict[str, Any]) -> None:
        entry = {"key": key, "config": config, "result": result}
        atomic_write_text(self.path(key), json.dumps(entry, sort_keys=True, indent=1, default=str))

    def __contains__(self, key: str) -> bool:
        return self.get(key) is not None

    def __len__(self) -> int:
        return sum(1 for _ in self.root.glob("??/*.json")) if self.root.exists() else 0
