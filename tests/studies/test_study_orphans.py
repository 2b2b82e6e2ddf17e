"""Workers exit when the study process dies (issue 17 item 4): a SIGKILLed parent leaves no
worker computing on."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).parent.parent.parent

PARENT = r"""
import os, signal, sys, time
from studies.executors import LocalExecutor
ex = LocalExecutor(jobs=2, numba_threads=1)
pool = ex._new_pool()
pids = {pool.submit(os.getpid).result() for _ in range(8)}
for _ in range(2):
    pool.submit(time.sleep, 120)          # busy workers, as in a long DEM run
print(" ".join(map(str, sorted(pids))), flush=True)
time.sleep(0.5)
os.kill(os.getpid(), signal.SIGKILL)     # no clean-up at all
"""


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state not in ("Z", "X")  # a zombie has exited (only waiting to be reaped)


def test_workers_exit_when_the_parent_is_killed() -> None:
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-c", PARENT], env=env, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == -9, proc.stderr
    pids = [int(p) for p in proc.stdout.split()]
    assert pids and all(p != os.getpid() for p in pids)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_running(p) for p in pids):
        time.sleep(0.2)
    alive = [p for p in pids if _running(p)]
    for p in alive:  # do not leave them behind even when the test fails
        os.kill(p, 9)
    assert not alive, f"orphaned workers still running: {alive}"
