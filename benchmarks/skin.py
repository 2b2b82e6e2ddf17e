"""The Verlet skin against run time, on a shearer run (issue #21 item 1).

The skin (``Simulation.skin``, m; the shearer sets ``dem.shearer.run.SKIN_FACTOR`` × the smallest
radius, the engine's own default is 0.25 × it) sets how
far a particle may move before the pair list is rebuilt, and how many non-touching pairs the
list carries. It is a cost knob only: every pair within contact reach is in the list whatever
its value, and a listed pair that does not touch adds nothing. Each factor runs in a fresh
process (kernels from numba's disk cache, the packing cached), the factors interleaved in
each repeat; the script checks that every factor gives the same summary to the last digit
and reports each factor's median wall time, steps a second and list rebuilds.

    python benchmarks/skin.py --preset paper --mode pushing --duration 4 --factors 0.25 0.5 1.0 \
        --threads 2 --repeats 1 --out benchmarks/results/skin_DATE.json
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from host import describe as describe_host

CHILD = r"""
import json, sys, time
import dem.shearer.run as R
R.SKIN_FACTOR = float(sys.argv[1]); cfg = json.loads(sys.argv[2])
sims = []
build = R._build
def capture(*a, **k):
    sim, info = build(*a, **k)
    sims.append(sim)
    return sim, info
R._build = capture
t = time.perf_counter()
s = R.run_scenario(cfg)
wall = time.perf_counter() - t
keys = ("loading_rate", "loading_rate_interval", "axial_velocity", "excavated_mass", "n_crushed", "n_bonds_intact",
        "steps", "zone_mass")
print(json.dumps({"wall_s": wall, "run_s": s["run_s"], "steps": s["steps"], "rebuilds": sims[0].n_rebuilds,
                  "pairs_at_end": int(sims[0]._pl.cols.shape[0]), "summary": {k: s[k] for k in keys}}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper", choices=["smoke", "lab", "paper"])
    ap.add_argument("--mode", default="pushing", choices=["ejection", "pushing"])
    ap.add_argument("--barrel-ratio", type=float, default=0.67)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated s (the steady window: its second half)")
    ap.add_argument("--factors", type=float, nargs="+", default=[0.25, 0.5, 1.0],
                    help="skin as a fraction of the smallest radius (0.25: the engine's default)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    cfg = {"preset": a.preset, "loading_mode": a.mode, "barrel_ratio": a.barrel_ratio, "seed": a.seed,
           "run": {"duration": a.duration},
           "metrics": {"steady_window_start": 0.5 * a.duration, "steady_window_end": a.duration}}
    env = {**os.environ, "NUMBA_NUM_THREADS": str(a.threads)}
    runs = []
    for rep in range(a.repeats):
        for f in a.factors:
            out = subprocess.run([sys.executable, "-c", CHILD, str(f), json.dumps(cfg)], env=env,
                                 capture_output=True, text=True, check=True)
            r = {"factor": f, "repeat": rep, **json.loads(out.stdout.strip().splitlines()[-1])}
            runs.append(r)
            print(f"skin {f:g} r_min, repeat {rep}: {r['run_s']:.1f} s, {r['rebuilds']} rebuilds, "
                  f"loading rate {r['summary']['loading_rate']!r}", flush=True)
    ref = runs[0]["summary"]
    by = {f: [r for r in runs if r["factor"] == f] for f in a.factors}
    median = {f: statistics.median(r["run_s"] for r in rs) for f, rs in by.items()}
    table = {str(f): {"median_run_s": median[f], "ratio_to_first": median[f] / median[a.factors[0]],
                      "steps_per_s": rs[0]["steps"] / median[f],
                      "rebuilds": rs[0]["rebuilds"], "pairs_at_end": rs[0]["pairs_at_end"]}
             for f, rs in by.items()}
    result = {"config": cfg, "threads": a.threads, "repeats": a.repeats, "host": describe_host(),
              "identical_summaries": all(r["summary"] == ref for r in runs), "factors": table, "runs": runs,
              "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=1))
    print(json.dumps({k: result[k] for k in ("identical_summaries", "factors")}, indent=1))


if __name__ == "__main__":
    main()
