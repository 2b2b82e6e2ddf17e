"""One full-scale (`paper`) shearer run, timed (issue #21 item 1: the full-scale steady cut in
minutes on 2 cores).

Runs ``run_scenario`` in a fresh process per repeat with NUMBA_NUM_THREADS set, records the
wall time of the whole run (build, the 10-s cut, metrics; the packing and the compiled
kernels come from the on-disk caches, so run a `paper` run once beforehand) and the run's own
figures, and
writes them to JSON. The summaries of every thread count must agree to the last digit (the
kernels do not depend on the thread count); the script says whether they did.

    python benchmarks/paper_run.py --threads 2 --mode ejection --barrel-ratio 0.67 --seed 1 \
        --out benchmarks/results/paper_run_DATE.json
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from host import describe as describe_host

CHILD = r"""
import json, sys, time
from dem.shearer import run_scenario
cfg = json.loads(sys.argv[1])
t0 = time.perf_counter()
s = run_scenario(cfg)
wall = time.perf_counter() - t0
keep = ("loading_rate", "loading_rate_interval", "steady", "axial_velocity", "steps", "crushed_mass",
        "excavated_mass", "run_s", "build_s", "status")
print(json.dumps({"wall_s": wall, **{k: s[k] for k in keep}}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[2])
    ap.add_argument("--mode", default="ejection", choices=["ejection", "pushing"])
    ap.add_argument("--barrel-ratio", type=float, default=0.67)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    cfg = {"preset": "paper", "loading_mode": a.mode, "barrel_ratio": a.barrel_ratio, "seed": a.seed}
    rows = []
    for rep in range(a.repeats):
        for th in a.threads:  # interleaved
            env = {**os.environ, "NUMBA_NUM_THREADS": str(th)}
            t0 = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(cfg)], env=env, check=True,
                                 capture_output=True, text=True).stdout.strip().splitlines()[-1]
            r = {"threads": th, "repeat": rep, "process_wall_s": time.perf_counter() - t0, **json.loads(out)}
            rows.append(r)
            print(json.dumps(r), flush=True)
    same = len({json.dumps({k: r[k] for k in ("loading_rate", "axial_velocity", "steps", "crushed_mass")})
                for r in rows}) == 1
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"config": cfg, "runs": rows, "identical_summaries": same,
                                 "host": describe_host()}, indent=1))
    print(f"identical summaries across runs: {same}; wrote {a.out}")


if __name__ == "__main__":
    main()
