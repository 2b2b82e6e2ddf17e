"""One study process per results directory: a lock file holding the holder's PID and host.

``StudyLock(out).acquire()`` creates ``out/.drumopt.lock`` exclusively (``O_CREAT|O_EXCL``)
with ``{"pid", "host", "started"}``. A lock already there is

- **live** when its host is this host and its process still exists: :class:`StudyLocked`;
- **stale** when its host is this host and its process is gone (a killed study), or its PID
  now belongs to another process (the lock records the process's start, where the system
  tells it: Linux's boot id and start time), or it is unreadable (torn): it is set aside with
  a warning and taken over;
- **foreign** when its host is another: refused too (this host cannot see that process),
  with how to remove it if that study is known to be over.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import socket
import warnings
from pathlib import Path
from typing import Any

from studies.cache import CorruptFileWarning

__all__ = ["LOCK_FILE", "StudyLock", "StudyLocked", "pid_alive", "process_start"]

LOCK_FILE = ".drumopt.lock"


class StudyLocked(ValueError):
    """Another study process holds the results directory."""


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this host."""
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OverflowError, ValueError):
        return False
    return True


def process_start(pid: int) -> str | None:
    """An identifier of when process ``pid`` started ("<boot id>:<start time in clock ticks>"),
    which a later process that reuses the PID does not share; None where the system does not
    tell it (no /proc) or the process is gone."""
    try:
        boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
        stat = Path(f"/proc/{int(pid)}/stat").read_text()
        # the command name (field 2) may hold spaces: the fields after its ')' are fixed
        start = stat[stat.rindex(")") + 2:].split()[19]
    except (OSError, ValueError, IndexError):
        return None
    return f"{boot}:{start}"


def _holder_alive(holder: dict[str, Any]) -> bool:
    """The lock's process still runs: its PID exists and, where both starts are known, it is
    the same process (not a later one that reused the PID)."""
    if not pid_alive(holder["pid"]):
        return False
    recorded, now = holder.get("pid_start"), process_start(holder["pid"])
    return recorded is None or now is None or recorded == now


class StudyLock:
    """The lock of one results directory (a context manager)."""

    def __init__(self, out: str | Path) -> None:
        self.path = Path(out) / LOCK_FILE
        self.held = False
        self.info = {"pid": os.getpid(), "host": socket.gethostname(),
                     "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                     "pid_start": process_start(os.getpid())}

    def holder(self) -> dict[str, Any] | None:
        """The lock file's content; None if absent; ``{}`` if unreadable."""
        try:
            data = json.loads(self.path.read_bytes().decode("utf-8"))
        except FileNotFoundError:
            return None
        except (UnicodeDecodeError, json.JSONDecodeError):
            return {}
        return data if isinstance(data, dict) and "pid" in data and "host" in data else {}

    def acquire(self) -> "StudyLock":
        for _ in range(5):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                self._handle_existing()
                continue
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(self.info, fh)
                fh.flush()
                os.fsync(fh.fileno())
            self.held = True
            return self
        raise StudyLocked(f"{self.path}: could not take the lock (it keeps reappearing)")

    def _handle_existing(self) -> None:
        holder = self.holder()
        if holder is None:
            return  # released meanwhile: try again
        if holder:
            where = f"process {holder['pid']} on {holder['host']} (since {holder.get('started', '?')})"
            if holder["host"] != self.info["host"]:
                raise StudyLocked(
                    f"{self.path.parent} is in use by {where}, another host; if that study is no "
                    f"longer running there, delete {self.path} and try again")
            if _holder_alive(holder):
                raise StudyLocked(
                    f"{self.path.parent} is in use by {where}: another `drumopt study run/resume` "
                    f"is running on it; wait for it, or stop it first")
            why = (f"stale lock of {where}, which is gone" if not pid_alive(holder["pid"]) else
                   f"stale lock of {where}: that PID now belongs to another process")
        else:
            import time

            try:
                young = time.time() - self.path.stat().st_mtime < 2.0
            except FileNotFoundError:
                return
            if young:  # perhaps being written by a process that just created it
                time.sleep(0.3)
                return
            why = "unreadable lock file"
        # set the stale lock aside (only if it is still the one we judged)
        stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S%fZ")
        aside = self.path.with_name(f"{self.path.name}.stale-{stamp}")
        if self.holder() == holder:
            try:
                os.replace(self.path, aside)
            except FileNotFoundError:
                return
            warnings.warn(f"{self.path}: {why}; set aside as {aside.name} and taken over",
                          CorruptFileWarning, stacklevel=3)

    def release(self) -> None:
        if self.held:
            self.held = False
            if self.holder() == self.info:
                try:
                    self.path.unlink()
                except FileNotFoundError:
                    pass

    def __enter__(self) -> "StudyLock":
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()
