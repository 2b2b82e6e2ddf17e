"""Content-addressed cache of DEM runs: one JSON file per run.

The key of a run is the sha256 of the canonical JSON of its fully resolved run config
(evaluator and its version, preset, overrides, design point, seed) together with the
drumopt code version. Files are written atomically (temp file + ``os.replace``), so an
interrupted study leaves either a complete entry or none, and resuming loads what is there.
An entry that cannot be read (not UTF-8 JSON, not an entry of this key, no result status)
counts as missing: it is set aside as ``<key>.json.corrupt-<time>``, named in a warning, and
the run is done again.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any

from dem.io.atomic import write_text as atomic_write_text  # the one atomic writer of dem and studies
from dem.version import code_version
from studies.config import canonical_json

__all__ = ["code_version", "run_key", "RunCache", "atomic_write_text", "set_aside",
           "CorruptFileWarning", "read_json"]


class CorruptFileWarning(UserWarning):
    """A file that could not be read was set aside (renamed) and will be redone."""


def set_aside(path: Path, why: str) -> Path:
    """Rename an unreadable ``path`` to ``<name>.corrupt-<UTC time>`` and warn, naming both."""
    path = Path(path)
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S%fZ")
    aside = path.with_name(f"{path.name}.corrupt-{stamp}")
    os.replace(path, aside)
    warnings.warn(f"{path}: {why}; set aside as {aside.name} (it counts as missing)",
                  CorruptFileWarning, stacklevel=3)
    return aside


def read_json(path: Path, kind: type = dict) -> Any:
    """The JSON document at ``path`` (None if absent); an unreadable one, or one that is not a
    ``kind``, is set aside (:func:`set_aside`) and reads as None."""
    path = Path(path)
    try:
        value = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        return None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        set_aside(path, f"not readable JSON ({type(exc).__name__}: {exc})")
        return None
    if not isinstance(value, kind):
        set_aside(path, f"holds a JSON {type(value).__name__}, not a {kind.__name__}")
        return None
    return value




def run_key(run_config: dict[str, Any], code: str | None = None) -> str:
    """sha256 hex digest identifying one run."""
    payload = {"code_version": code or code_version(), "run": run_config}
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()


def run_result_problem(result: dict[str, Any]) -> str | None:
    """Why ``result`` is not a study run's result (an executor Outcome), None if it is."""
    if result.get("status") not in ("ok", "failed"):
        return "has no result with a status (ok / failed)"
    if result["status"] == "ok" and not isinstance(result.get("outputs"), dict):
        return "an ok result without outputs"
    return None


class RunCache:
    """A directory of ``<key[:2]>/<key>.json`` entries: ``{"key", "config", "result"}``.

    ``check(result)`` says what is wrong with a result read back (None: nothing), e.g.
    :func:`run_result_problem`; such an entry is set aside like an unreadable one."""

    def __init__(self, root: str | Path, check: Any = None) -> None:
        self.root = Path(root)
        self.check = check

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        """The cached result of run ``key``, or None (a corrupt entry is set aside and
        counts as missing)."""
        path = self.path(key)
        entry = read_json(path)
        if entry is None:
            return None
        result = entry.get("result")
        if entry.get("key") != key:
            set_aside(path, f"is not the entry of run {key[:12]}... (its key is {str(entry.get('key'))[:12]!r})")
            return None
        if not isinstance(result, dict):
            set_aside(path, "has no result table")
            return None
        problem = self.check(result) if self.check is not None else None
        if problem:
            set_aside(path, problem)
            return None
        return result

    def put(self, key: str, config: dict[str, Any], result: dict[str, Any]) -> None:
        entry = {"key": key, "config": config, "result": result}
        atomic_write_text(self.path(key), json.dumps(entry, sort_keys=True, indent=1, default=str))

    def __contains__(self, key: str) -> bool:
        return self.get(key) is not None

    def __len__(self) -> int:
        return sum(1 for _ in self.root.glob("??/*.json")) if self.root.exists() else 0
