"""Worker-process initialiser, kept free of heavy imports.

It runs in each fresh (spawned) worker before any task is unpickled, so the thread-count
variables it sets are in place before numpy or numba are first imported there.
"""
from __future__ import annotations

import os
import sys

THREAD_VARS = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def init_worker(threads: int) -> None:
    """Pin this worker's numba / BLAS thread pools to ``threads``."""
    for var in THREAD_VARS:
        os.environ[var] = str(threads)
    numba = sys.modules.get("numba")
    if numba is not None:  # already imported (not expected under spawn)
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
