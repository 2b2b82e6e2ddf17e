"""Where a fresh install's numba compilation goes (issue #21 item 5: the quickstart's first run
per worker spends ~130 s compiling).

Runs a short `smoke` shearer run (0.2 s simulated, the packing from the cache: run one smoke
run first) in a fresh process with an empty numba cache directory, and records numba's
compile events: each compiled function's inclusive compile time (a function's time includes
the functions it calls that compile with it). Then runs it again on the warm cache.

    python benchmarks/compile_time.py [--threads 1] [--top 25] [--json FILE]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from host import describe as describe_host

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from numba.core import event as ev
from dem.shearer import run_scenario
import_s = time.perf_counter() - t0
starts, rows = {}, []
class Rec(ev.Listener):
    def on_start(self, event):
        starts[id(event.data["dispatcher"]), str(event.data["args"])] = time.perf_counter()
    def on_end(self, event):
        d = event.data["dispatcher"]
        k = id(d), str(event.data["args"])
        if k in starts:
            rows.append({"function": f"{d.py_func.__module__}.{d.py_func.__qualname__}",
                         "seconds": time.perf_counter() - starts.pop(k)})
cfg = {"preset": "smoke", "seed": 0, "run.duration": 0.2, "metrics.steady_window_start": 0.0,
       "metrics.steady_window_end": 0.2}
t1 = time.perf_counter()
with ev.install_listener("numba:compile", Rec()):
    s = run_scenario(cfg)
print(json.dumps({"import_s": import_s, "run_s": time.perf_counter() - t1, "status": s["status"], "compiles": rows}))
"""


def _child(cache: str, threads: int) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "NUMBA_NUM_THREADS": str(threads)}
    t0 = time.perf_counter()
    cpu0 = os.times()
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, check=True, capture_output=True,
                         text=True).stdout.strip().splitlines()[-1]
    cpu1 = os.times()
    r = json.loads(out)
    r["process_wall_s"] = time.perf_counter() - t0
    r["process_cpu_s"] = (cpu1.children_user - cpu0.children_user) + (cpu1.children_system - cpu0.children_system)
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="numba_cache_") as cache:
        cold = _child(cache, a.threads)
        warm = _child(cache, a.threads)
    rows = sorted(cold["compiles"], key=lambda r: -r["seconds"])
    print(f"cold: {cold['process_wall_s']:.1f} s wall, {cold['process_cpu_s']:.1f} s CPU "
          f"(import {cold['import_s']:.1f} s, run {cold['run_s']:.1f} s, {len(rows)} compiles); "
          f"warm: {warm['process_wall_s']:.1f} s wall, {warm['process_cpu_s']:.1f} s CPU "
          f"(run {warm['run_s']:.1f} s, {len(warm['compiles'])} compiles)")
    print("inclusive compile time, largest first:")
    for r in rows[:a.top]:
        print(f"  {r['seconds']:7.2f} s  {r['function']}")
    if a.json:
        a.json.write_text(json.dumps({"threads": a.threads, "cold": cold, "warm": warm, "host": describe_host(),
                                      "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, indent=1))


if __name__ == "__main__":
    main()
