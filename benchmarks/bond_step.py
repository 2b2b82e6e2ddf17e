"""The bonds' real stable time step, and what a longer step does to the smoke drum's answer.

``dt`` of a bonded run is ``dt_fraction`` × ``Simulation.bond_time_step``, the period of a
Gershgorin bound on the bond network's top frequency. Two measurements:

- ``stability``: the ``--preset`` coal wall alone (default smoke; ``--max-particles`` N keeps
  the slab of the N particles nearest its x start, across its whole height and depth) (its packing, coal and bonds, the pocket removed;
  every particle free, no gravity, velocities N(0, 1 mm/s), seed 1) run ``--steps`` steps at
  each ``--fractions`` value; reported: bonds still intact and kinetic energy at the end over
  the start. A step past the real limit grows the energy and breaks bonds.
- ``cut``: full smoke runs (4 s, the preset's window) at ``run.dt_fraction`` = each of
  ``--cut-fractions`` for ``--seeds`` seeds in ``--mode``, two runs at a time on one thread
  each; reported: the loading rate per run and the mean ± standard error per fraction, the
  crush events of each run (by kind and by what they touched; each event in the JSON) and
  the wall time.

    python benchmarks/bond_step.py stability [--preset paper] [--fractions 0.2 0.3 0.4 0.45 0.5 0.52 0.55 0.6] [--steps 12000]
    python benchmarks/bond_step.py cut [--cut-fractions 0.2 0.3] [--seeds 0 1 2 3 4] [--mode ejection]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor


def stability(fractions: list[float], steps: int, threads: int, preset: str = "smoke",
              max_particles: int = 0) -> list[dict]:
    import numba
    import numpy as np

    from dem.coals import load_coal
    from dem.materials import Material
    from dem.shearer import coal_wall
    from dem.shearer.config import resolve
    from dem.simulation import Simulation

    numba.set_num_threads(threads)
    cfg = resolve(preset, {})
    pos, rad, _, _ = coal_wall.packing(cfg, 0)
    keep = ~coal_wall.pocket_mask(cfg, pos, rad)
    pos, rad = pos[keep], rad[keep]
    if 0 < max_particles < pos.shape[0]:  # a slab of the wall across its whole height and depth
        first = np.argsort(pos[:, 0], kind="stable")[:max_particles]
        first.sort()
        pos, rad = pos[first], rad[first]
    coal = load_coal(cfg.coal.model)
    v0 = np.random.default_rng(1).normal(0.0, 1e-3, pos.shape)
    rows = []
    for f in fractions:
        sim = Simulation(gravity=(0.0, 0.0, 0.0), dt_fraction=f, rolling_model=coal.rolling_model, seed=0)
        c = cfg.coal
        sim.add_material(Material("coal", density=c.density, youngs_modulus=c.youngs_modulus,
                                  poisson_ratio=c.poisson_ratio))
        coal.apply(sim)
        sim.add_spheres(pos, rad, material="coal", velocities=v0)
        n_bonds = coal_wall.add_bonds(sim, cfg)
        ke0 = sim.kinetic_energy
        t0 = time.perf_counter()
        sim.run(steps=steps)
        rows.append({"preset": preset, "fraction": f, "dt_s": sim.dt, "dt_over_rayleigh": sim.dt / sim.rayleigh_time,
                     "n_particles": sim.n_particles, "bonds": n_bonds, "intact": sim.n_bonds,
                     "ke_ratio": sim.kinetic_energy / ke0, "wall_s": time.perf_counter() - t0})
        r = rows[-1]
        print(f"f = {f:.3f}: dt = {r['dt_s']:.3e} s ({r['dt_over_rayleigh']:.3f} T_R), intact {r['intact']}/"
              f"{r['bonds']}, KE end/start {r['ke_ratio']:.3g}", flush=True)
    return rows


def _cut_run(args: tuple[float, int, str]) -> dict:
    import numba

    numba.set_num_threads(1)
    from dem.shearer.run import run_scenario

    f, seed, mode = args
    t0 = time.perf_counter()
    s = run_scenario({"preset": "smoke", "loading_mode": mode, "barrel_ratio": 0.5, "helical_angle": 15.0,
                      "run.dt_fraction": f}, seed=seed)
    ce = s.get("crush_events", {})
    return {"fraction": f, "seed": seed, "mode": mode, "status": s.get("status"),
            "loading_rate": s.get("loading_rate"), "steady": s.get("steady"),
            "loading_rate_cumulative": s.get("loading_rate_cumulative"),
            "n_cut": s.get("fate", {}).get("n_cut"), "steps": s.get("steps"),
            "crushed": ce.get("n"), "crush_kinds": ce.get("kinds"), "crushed_against": ce.get("against_walls"),
            "crushed_in_free_chains": ce.get("in_free_chains"), "crush_events": ce.get("events"),
            "wall_s": time.perf_counter() - t0}


def cut(fractions: list[float], seeds: list[int], mode: str) -> dict:
    tasks = [(f, s, mode) for s in seeds for f in fractions]  # interleaved
    with ProcessPoolExecutor(2) as pool:
        rows = list(pool.map(_cut_run, tasks))
    for r in rows:
        print(f"f = {r['fraction']:.2f} seed {r['seed']}: {r['status']}, loading rate {r['loading_rate']:.2f} % "
              f"(steady {r['steady']}), cumulative {r['loading_rate_cumulative']:.2f} %, crushed {r['crushed']} "
              f"{r['crush_kinds']}, {r['steps']} steps, {r['wall_s']:.0f} s", flush=True)
    summary = {}
    for f in fractions:
        lr = [r["loading_rate"] for r in rows if r["fraction"] == f and r["loading_rate"] is not None]
        wall = [r["wall_s"] for r in rows if r["fraction"] == f]
        summary[str(f)] = {"mean": statistics.mean(lr), "sem": statistics.stdev(lr) / len(lr) ** 0.5 if len(lr) > 1
                           else float("nan"), "n": len(lr), "median_wall_s": statistics.median(wall)}
        m = summary[str(f)]
        print(f"f = {f:.2f}: loading rate {m['mean']:.2f} ± {m['sem']:.2f} % (n = {m['n']}), "
              f"median {m['median_wall_s']:.0f} s a run", flush=True)
    return {"runs": rows, "summary": summary}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=["stability", "cut"])
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.2, 0.3, 0.4, 0.45, 0.5, 0.52, 0.55, 0.6])
    ap.add_argument("--steps", type=int, default=12000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--preset", choices=["smoke", "lab", "paper"], default="smoke",
                    help="the coal wall of this preset (stability only)")
    ap.add_argument("--max-particles", type=int, default=0,
                    help="only the wall's slab of this many particles nearest its x start (0: all; stability only)")
    ap.add_argument("--cut-fractions", type=float, nargs="+", default=[0.2, 0.3])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--mode", choices=["ejection", "pushing"], default="ejection")
    ap.add_argument("--json", default=None, help="also write the results here")
    a = ap.parse_args(argv)
    bad = [f for f in a.fractions + a.cut_fractions if not 0.0 < f <= 1.0]
    if bad:
        ap.error(f"fractions must lie in (0, 1] (got {bad})")
    if a.steps < 1 or a.threads < 1:
        ap.error("--steps and --threads must be >= 1")
    res = stability(a.fractions, a.steps, a.threads, a.preset, a.max_particles) if a.what == "stability" else \
        cut(a.cut_fractions, a.seeds, a.mode)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"what": a.what, "args": vars(a), "date": time.strftime("%Y-%m-%d %H:%M"), "results": res},
                      fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
