"""Where the optuna studies of a study are kept.

``open_storage(url)`` gives an :class:`SearchStorage`:

- ``""`` - in memory only;
- ``"journal:PATH"`` or a path ending in ``.journal`` - an optuna journal file. Searching
  the surrogate makes thousands of tiny writes; optuna's file backend fsyncs each one
  (~8 ms), so this backend buffers them in memory and appends them to the file in one write
  on :meth:`SearchStorage.flush` (after each search). One writer per file is assumed;
- anything with ``://`` - an optuna RDB URL (``sqlite:///...``, ``postgresql://...``),
  used as is; the one to give when several workers share the studies.
"""
from __future__ import annotations

from typing import Any

from optuna.storages import JournalStorage
from optuna.storages.journal import BaseJournalBackend, JournalFileBackend

__all__ = ["BufferedJournalBackend", "SearchStorage", "open_storage"]


class BufferedJournalBackend(BaseJournalBackend):
    """A journal backend over a file: reads it once, buffers appends until :meth:`flush`."""

    def __init__(self, path: str) -> None:
        self._file = JournalFileBackend(path)
        self._logs: list[dict[str, Any]] = list(self._file.read_logs(0))
        self._written = len(self._logs)

    def read_logs(self, log_number_from: int) -> list[dict[str, Any]]:
        return self._logs[log_number_from:]

    def append_logs(self, logs: list[dict[str, Any]]) -> None:
        self._logs.extend(logs)

    def flush(self) -> None:
        """Append the buffered logs to the file (one write, one fsync)."""
        new = self._logs[self._written:]
        if new:
            self._file.append_logs(new)
            self._written = len(self._logs)


class SearchStorage:
    """An optuna storage (``.storage``, None = in memory) and a ``flush()`` to persist it."""

    def __init__(self, url: str = "") -> None:
        self.url = url
        self._backend: BufferedJournalBackend | None = None
        self.storage: Any = None
        if url.startswith("journal:") or url.endswith(".journal"):
            self._backend = BufferedJournalBackend(url.removeprefix("journal:"))
            self.storage = JournalStorage(self._backend)
        elif url:
            self.storage = url

    def flush(self) -> None:
        if self._backend is not None:
            self._backend.flush()


def open_storage(url: str = "") -> SearchStorage:
    """The storage a study's ``optimise.storage`` names (see module docstring)."""
    return SearchStorage(url)
