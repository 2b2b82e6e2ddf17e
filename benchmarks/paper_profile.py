"""Where a full-scale (`paper`) run's time goes (issue #21 item 1).

Runs one `paper` run to its end and then, on its final state (the costliest part of a run:
the most free particles), times each engine kernel on its own, repeatedly:

- ``pairs``: :func:`dem.engine.pair_forces` (Hertz–Mindlin and the parallel bonds of every
  listed pair);
- ``walls + integration``: :func:`dem.engine.particle_forces` (every wall style, gravity,
  the kick), and the same with the meshes left out, whose difference is the meshes' share;
- ``rebuild``: :func:`dem.engine.rebuild` (the Verlet list), times the run's rebuilds per step;
- ``Python``: the run's wall time less the time spent inside the engine's ``advance`` calls,
  split (``python_parts_s``) into the samples (``_sample``: fates, zones, envelope, filling
  rate), the chain, waking the wall (``wake`` and ``unfreeze``), the list rebuilds that
  ``Simulation.run`` makes before its first step (``_prepare``: after every wake, crush or
  chain park), the crusher's own handling of a stopped step (diagnosis, parking) and the
  summary; ``rest`` is what none of these hold (the loop, ``run``'s argument checks).

The kernels' numbers are per step at the final state; ``advance_step_ms`` beside them is a
measured fused step at the same state.

    python benchmarks/paper_profile.py --threads 2 --mode pushing --barrel-ratio 0.67 --seed 1 \
        --out benchmarks/results/paper_profile_DATE.json
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from host import describe as describe_host


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper", choices=["smoke", "lab", "paper"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--mode", default="pushing", choices=["ejection", "pushing"])
    ap.add_argument("--barrel-ratio", type=float, default=0.67)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--calls", type=int, default=300, help="calls of each kernel at the final state")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    os.environ["NUMBA_NUM_THREADS"] = str(a.threads)

    import numpy as np

    import dem.shearer.run as R
    from dem import engine
    from dem.contact import ROLLING_MODELS

    captured: dict = {"engine_s": 0.0}
    parts = {k: 0.0 for k in ("sample", "chain", "wake", "unfreeze", "prepare", "crusher", "summary")}
    build = R._build

    def timer(fn, part):
        def timed(*args, **kw):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                parts[part] += time.perf_counter() - t0
        return timed

    def capture(cfg, seed, attempt=0):
        sim, info = build(cfg, seed, attempt)
        inner = sim._advance

        def timed(k: int) -> None:
            t0 = time.perf_counter()
            try:
                inner(k)
            finally:  # a chunk that a crush stops raises: its steps are engine time too
                captured["engine_s"] += time.perf_counter() - t0

        sim._advance = timed
        sim._prepare = timer(sim._prepare, "prepare")
        sim.unfreeze = timer(sim.unfreeze, "unfreeze")
        captured["sim"] = sim
        return sim, info

    R._build = capture
    R._sample = timer(R._sample, "sample")
    R._summary = timer(R._summary, "summary")
    R._Chain.advance = timer(R._Chain.advance, "chain")
    R._Crusher.advance = timer(R._Crusher.advance, "crusher")  # less the engine and prepare in it, below
    R.coal_wall.wake = timer(R.coal_wall.wake, "wake")
    cfg = {"preset": a.preset, "loading_mode": a.mode, "barrel_ratio": a.barrel_ratio, "seed": a.seed}
    t0 = time.perf_counter()
    summary = R.run_scenario(cfg)
    run_wall = time.perf_counter() - t0
    sim = captured["sim"]
    # every engine step and list rebuild of the run is made inside the crusher's advance
    parts["crusher"] -= captured["engine_s"] + parts["prepare"]
    python_s = run_wall - captured["engine_s"]
    parts["rest"] = python_s - sum(parts.values())

    p, pl, act, bonds, c, table = sim._p, sim._pl, sim._act, sim._bonds, sim._c, sim._table
    ovl, disp2, fsum, scratch = sim._work_buffers()
    wa, wb = sim._slots
    w = sim._wall_arrays
    rm = ROLLING_MODELS[sim.rolling_model]
    g = np.asarray(sim.gravity, dtype=np.float64)
    nomesh = w._replace(mesh=w.mesh._replace(body=w.mesh.body[:0]))

    def clock(fn) -> float:
        fn()  # warm
        t = time.perf_counter()
        for _ in range(a.calls):
            fn()
        return (time.perf_counter() - t) / a.calls

    pairs = clock(lambda: engine.pair_forces(p, pl, act.active, bonds, c.pos, table, rm, sim.dt, fsum, False))
    walls = clock(lambda: engine.particle_forces(p, pl, act.active, w, wa, wb, c.pos, table, g, rm, sim.dt, sim.time,
                                                 False, False, ovl, disp2, fsum, sim._limits, scratch))
    walls_nomesh = clock(lambda: engine.particle_forces(p, pl, act.active, nomesh, wa, wb, c.pos, table, g, rm, sim.dt,
                                                        sim.time, False, False, ovl, disp2, fsum, sim._limits,
                                                        scratch))
    rebuild = clock(lambda: engine.rebuild(p, pl, bonds, act, sim.skin, sim._max_cells()))
    steps0, reb0 = sim.steps, sim.n_rebuilds
    t = time.perf_counter()
    sim.run(steps=a.calls)
    step = (time.perf_counter() - t) / a.calls
    rebuilds_per_step_end = (sim.n_rebuilds - reb0) / max(1, sim.steps - steps0)
    rebuilds_per_step_run = reb0 / summary["steps"]
    per_step = {"pairs_ms": 1e3 * pairs, "walls_and_integration_ms": 1e3 * walls,
                "of_which_meshes_ms": 1e3 * (walls - walls_nomesh),
                "rebuild_ms_per_call": 1e3 * rebuild,
                "rebuild_ms_per_step": 1e3 * rebuild * rebuilds_per_step_run,
                "advance_step_ms": 1e3 * step}
    out = {"config": cfg, "threads": a.threads, "run_wall_s": run_wall, "engine_s": captured["engine_s"],
           "python_s": python_s, "python_parts_s": parts,
           "steps": summary["steps"],
           "rebuilds": reb0, "rebuilds_per_step_run": rebuilds_per_step_run,
           "rebuilds_per_step_end": rebuilds_per_step_end, "final_state_per_step": per_step,
           "n_particles": int(p.pos.shape[0]), "n_free_at_end": int(act.active.shape[0]),
           "n_pairs_at_end": int(pl.cols.shape[0]), "loading_rate": summary["loading_rate"],
           "host": describe_host()}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
