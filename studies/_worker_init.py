"""Worker-process initialiser, kept free of heavy imports.

It runs in each fresh (spawned) worker before any task is unpickled, so the thread-count
variables it sets are in place before numpy or numba are first imported there. It also
starts a heartbeat: a worker whose parent (the study process) has died - SIGKILLed, say -
exits within about a second instead of computing on, orphaned, against the resume.
"""
from __future__ import annotations

import os
import sys
import threading

THREAD_VARS = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
HEARTBEAT_S = 0.5


def _watch_parent(parent: int, period: float) -> None:
    event = threading.Event()
    while not event.wait(period):
        if os.getppid() != parent:  # reparented: the study process is gone
            os._exit(70)


def start_heartbeat(period: float = HEARTBEAT_S) -> threading.Thread:
    """Exit this process (status 70) soon after its parent dies (a daemon thread)."""
    t = threading.Thread(target=_watch_parent, args=(os.getppid(), period),
                         name="drumopt-parent-heartbeat", daemon=True)
    t.start()
    return t


def init_worker(threads: int) -> None:
    """Pin this worker's numba / BLAS thread pools to ``threads``; exit with the parent."""
    for var in THREAD_VARS:
        os.environ[var] = str(threads)
    numba = sys.modules.get("numba")
    if numba is not None:  # already imported (not expected under spawn)
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    start_heartbeat()
