"""drumopt's installed version: the one lookup that run summaries, calibration records and
study cache keys share (``surrogate`` keeps its own, as it never imports ``dem``)."""
from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

__all__ = ["code_version"]


def code_version() -> str:
    """drumopt's installed version (``"unknown"`` when running from a bare checkout)."""
    try:
        return version("drumopt")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "unknown"
