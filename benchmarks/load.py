"""Speed on a loaded host: drumopt and LIGGGHTS 3.8 on the settle bed, quiet and beside other work.

A user's laptop is never quiet. This measures how much a run slows down, against the same
run on a quiet host in the same invocation, in three conditions on ``--threads`` cores:

- ``quiet``: nothing else running;
- ``busy``: one busy normal-priority process per core (a user's other work);
- ``beside``: a second, long-running copy of the same code on the same case (two DEM runs
  at once).

Codes: ``drumopt`` as shipped (numba's OpenMP layer with libgomp's default wait: spin
300,000 iterations at a barrier, then sleep), ``drumopt-short-spin`` (``GOMP_SPINCOUNT=1000``,
the wait policy a loaded host is said to favour), and LIGGGHTS on ``--threads`` MPI
processes. Each timed run is a fresh process that
builds the settle case of benchmarks/settle/ (18,252 spheres), runs ``--nsettle`` steps and
then times ``--nsteps`` steps; the codes and conditions are interleaved within each repeat.
Reported: median seconds per condition, the slowdown (condition / quiet), its spread over
repeats (max/min), and the fair share (how much slower a run is when it gets only its share
of the cores: 2x in both loaded conditions when ``--threads`` equals the core count).

    python benchmarks/load.py [--threads 2] [--repeats 3] [--nsettle 2000] [--nsteps 3000]
                              [--no-liggghts] [--json FILE]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from host import describe as describe_host

SHORT_SPIN = "1000"
CODES = ("drumopt", "drumopt-short-spin", "liggghts")
CONDITIONS = ("quiet", "busy", "beside")
BUSY = "import time\nwhile True:\n    pass\n"


def worker(threads: int, nsettle: int, nsteps: int) -> None:
    """In a fresh process: build and settle the case, say 'ready', time ``nsteps`` steps."""
    import numba

    from settle import build_simulation

    numba.set_num_threads(threads)
    sim = build_simulation()
    sim.run(steps=nsettle)
    print("ready", flush=True)
    t0 = time.perf_counter()
    sim.run(steps=nsteps)
    print(json.dumps({"loop_time_s": time.perf_counter() - t0}), flush=True)


def _env(code: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY")}
    if code == "drumopt-short-spin":
        env["GOMP_SPINCOUNT"] = SHORT_SPIN
    return env


def _start(code: str, threads: int, nsettle: int, nsteps: int) -> subprocess.Popen:
    """A run of ``code`` as its own process group (so that it can be killed whole)."""
    if code == "liggghts":
        from liggghts import CASE_DIR, _command

        wd = Path(tempfile.mkdtemp(prefix="load_liggghts_"))
        for f in ("settle.data", "settle.in"):
            shutil.copyfile(CASE_DIR / f, wd / f)
        cmd = _command(threads, "settle.in", nsettle, nsteps)
        return subprocess.Popen(cmd, cwd=wd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--threads", str(threads),
           "--nsettle", str(nsettle), "--nsteps", str(nsteps)]
    return subprocess.Popen(cmd, env=_env(code), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def _kill(p: subprocess.Popen) -> None:
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    p.wait()


def _wait_ready(p: subprocess.Popen, code: str) -> None:
    """Block until a background run is past its set-up (drumopt prints 'ready'; LIGGGHTS
    prints its first 'Loop time' when the settle phase ends)."""
    marker = "Loop time" if code == "liggghts" else "ready"
    for line in p.stdout:
        if marker in line:
            return
    raise RuntimeError(f"background {code} run ended before it was ready (exit {p.wait()})")


def timed_run(code: str, threads: int, nsettle: int, nsteps: int) -> float:
    """Seconds for the timed ``nsteps`` of one fresh run of ``code``."""
    p = _start(code, threads, nsettle, nsteps)
    out, _ = p.communicate()
    if p.returncode != 0:
        raise RuntimeError(f"{code} run failed (exit {p.returncode}):\n{out[-3000:]}")
    if code == "liggghts":
        from liggghts import parse_liggghts_output

        return float(parse_liggghts_output(out)["loop_time_s"])
    return float(json.loads(out.strip().splitlines()[-1])["loop_time_s"])


def measure(code: str, condition: str, threads: int, nsettle: int, nsteps: int) -> float:
    """One timed run of ``code`` under ``condition``."""
    background: list[subprocess.Popen] = []
    try:
        if condition == "busy":
            cores = os.cpu_count() or threads
            background = [subprocess.Popen([sys.executable, "-c", BUSY], start_new_session=True)
                          for _ in range(cores)]
        elif condition == "beside":
            bg = _start(code, threads, nsettle, 10**8)
            background = [bg]
            _wait_ready(bg, code)
        return timed_run(code, threads, nsettle, nsteps)
    finally:
        for p in background:
            _kill(p)


def summarise(times: dict, threads: int) -> dict:
    cores = os.cpu_count() or threads
    fair = {"quiet": 1.0, "busy": (cores + threads) / cores if threads <= cores else 2.0,
            "beside": 2.0 * threads / cores if threads <= cores else 2.0}
    out = {}
    for code, by_cond in times.items():
        quiet = statistics.median(by_cond["quiet"])
        out[code] = {c: {"times_s": t, "median_s": statistics.median(t),
                         "slowdown": statistics.median(t) / quiet, "spread": max(t) / min(t),
                         "fair_share": max(1.0, fair[c])}
                     for c, t in by_cond.items()}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=2, help="OpenMP threads / MPI processes per run")
    ap.add_argument("--nsettle", type=int, default=2000, help="steps before the timed part")
    ap.add_argument("--nsteps", type=int, default=3000, help="timed steps")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-liggghts", action="store_true")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.threads < 1 or a.nsteps < 1 or a.nsettle < 0 or a.repeats < 1:
        ap.error("--threads, --nsteps and --repeats must be >= 1, --nsettle >= 0")
    if a.worker:
        worker(a.threads, a.nsettle, a.nsteps)
        return 0
    from liggghts import liggghts_available

    # a SIGTERM unwinds like Ctrl-C, so that measure() kills its background processes
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    codes = [c for c in CODES if c != "liggghts" or (not a.no_liggghts and liggghts_available())]
    timed_run("drumopt", 1, 2, 2)  # compile (or load the cache) outside the timings
    times = {c: {k: [] for k in CONDITIONS} for c in codes}
    for r in range(a.repeats):
        for cond in CONDITIONS:
            for code in codes:
                t = measure(code, cond, a.threads, a.nsettle, a.nsteps)
                times[code][cond].append(t)
                print(f"repeat {r + 1}: {code:18s} {cond:7s} {t:7.2f} s", flush=True)
    res = summarise(times, a.threads)
    print(f"\n{a.threads} thread(s) per run on {os.cpu_count()} cores, {a.nsteps} timed steps, "
          f"median of {a.repeats}; slowdown = condition / quiet (spread = max/min over repeats)")
    for code, by_cond in res.items():
        cells = "  ".join(f"{c} {v['median_s']:.2f} s ({v['slowdown']:.2f}x, fair {v['fair_share']:.1f}x, "
                          f"spread {v['spread']:.2f})" for c, v in by_cond.items())
        print(f"{code:18s} {cells}")
    if a.json:
        meta = {"threads": a.threads, "cores": os.cpu_count(), "nsettle": a.nsettle, "nsteps": a.nsteps,
                "repeats": a.repeats, "date": time.strftime("%Y-%m-%d %H:%M"), "host": describe_host()}
        a.json.write_text(json.dumps({"meta": meta, "results": res}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
