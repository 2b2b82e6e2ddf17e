"""The engine against an earlier revision of itself, in one invocation: time per step and
bit-identity of the state on scenes that exercise each wall style.

Scenes (each built through the public API, or the shearer run's own builder, so the same
script drives both source trees):

- ``settle``: the settle bed of ``benchmarks/settle/`` (18,252 spheres, five planes);
- ``cylinder``: 3,000 spheres of 10 mm diameter, from a loose lattice, falling in a bounded
  cylinder onto a plane (the repose test's walls);
- ``shearer``: the ``smoke`` shearer scene as the shearer run builds it (Dg/Dy 0.5, α 15°,
  ejection, seed 0: four meshes, three planes), its whole bonded wall let free (the run
  holds the wall away from the drum) so that the pick tips and vanes cut into it.

Each tree runs each scene in its own process (``PYTHONPATH`` = the tree), runs of the two
trees interleaved, ``--repeats`` times; reported: the median seconds per step of each, their
ratio (this tree / base), and whether the final positions, velocities and spins are
bit-identical (SHA-256 of their bytes).

    git worktree add /tmp/base <rev>
    python benchmarks/engine_ab.py --base /tmp/base [--scenes settle cylinder shearer]
        [--steps 2000] [--repeats 5] [--threads 2] [--json out.json]

The first run in each tree compiles its kernels (``cache=True``); one untimed warm-up run
of every scene and tree comes first.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _scene(name: str):
    import numpy as np

    if name == "settle":
        sys.path.insert(0, str(HERE))
        from settle import build_simulation

        return build_simulation()
    if name == "cylinder":
        from dem import Interaction, Material, Simulation

        rng = np.random.default_rng(0)
        n, r, rc = 3000, 0.005, 0.08
        g = np.arange(-rc, rc, 2.2 * r)
        gx, gy = np.meshgrid(g, g)
        layer = np.column_stack([gx.ravel(), gy.ravel()])
        layer = layer[np.hypot(layer[:, 0], layer[:, 1]) < rc - 1.5 * r]
        k = -(-n // layer.shape[0])
        pos = np.column_stack([np.tile(layer, (k, 1)), np.repeat(1.5 * r + 2.2 * r * np.arange(k), layer.shape[0])])[:n]
        pos[:, :2] += rng.uniform(-0.05 * r, 0.05 * r, (n, 2))
        sim = Simulation(gravity=(0.0, 0.0, -9.81), rolling_model="epsd2", seed=0)
        sim.add_material(Material("bead", density=2500.0, youngs_modulus=5e7, poisson_ratio=0.25))
        sim.set_interaction("bead", "bead", Interaction(0.5, 0.6, 0.1))
        sim.set_interaction("bead", "steel", Interaction(0.5, 0.6, 0.1))
        sim.add_spheres(pos, r * rng.uniform(0.9, 1.1, n), material="bead")
        sim.add_plane(material="steel")
        sim.add_cylinder(rc, bounds=(0.0, 1.0), material="steel", velocity=(0.0, 0.0, 0.0))
        return sim
    if name == "shearer":
        from dem.shearer.config import resolve
        from dem.shearer.run import _build

        cfg = resolve("smoke", {"drum.barrel_ratio": 0.5, "drum.helical_angle": 15.0}, loading_mode="ejection")
        sim, _ = _build(cfg, 0)
        sim.unfreeze(np.arange(sim.n_particles))  # the whole bonded wall free: the drum's meshes cut into it
        return sim
    raise ValueError(f"unknown scene {name!r}")


def worker(scene: str, steps: int) -> dict:
    """Build ``scene``, run 20 untimed steps (kernels loaded), time ``steps`` steps."""
    import dem

    sim = _scene(scene)
    sim.run(steps=20)
    t0 = time.perf_counter()
    sim.run(steps=steps)
    wall = time.perf_counter() - t0
    h = hashlib.sha256()
    for a in (sim.positions, sim.velocities, sim.angular_velocities):
        h.update(a.tobytes())
    return {"scene": scene, "steps": steps, "s_per_step": wall / steps, "sha256": h.hexdigest(),
            "n": int(sim.n_particles), "dem": str(Path(dem.__file__).resolve().parent)}


def _run(tree: Path, scene: str, steps: int, threads: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_NUM_THREADS": str(threads)}
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", scene, str(steps)],
                         cwd=tree, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    ap.add_argument("--base", type=Path, help="source tree of the earlier revision (a git worktree)")
    ap.add_argument("--scenes", nargs="+", default=["settle", "cylinder", "shearer"])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    if a.worker:
        print(json.dumps(worker(a.worker[0], int(a.worker[1]))))
        return 0
    if a.base is None or not (a.base / "dem").is_dir():
        ap.error("--base must be a source tree with a dem/ package (git worktree add DIR REV)")
    trees = {"base": a.base.resolve(), "this": ROOT}
    for scene in a.scenes:  # warm-up: compile or load each tree's kernels
        for tree in trees.values():
            _run(tree, scene, 20, a.threads)
    rows = []
    for scene in a.scenes:
        runs: dict[str, list[dict]] = {k: [] for k in trees}
        for rep in range(a.repeats):
            order = list(trees) if rep % 2 == 0 else list(trees)[::-1]
            for k in order:
                runs[k].append(_run(trees[k], scene, a.steps, a.threads))
        med = {k: statistics.median(r["s_per_step"] for r in v) for k, v in runs.items()}
        shas = {k: {r["sha256"] for r in v} for k, v in runs.items()}
        row = {"scene": scene, "particles": runs["this"][0]["n"], "steps": a.steps,
               "base_ms_per_step": 1e3 * med["base"], "this_ms_per_step": 1e3 * med["this"],
               "ratio_this_over_base": med["this"] / med["base"],
               "deterministic": all(len(s) == 1 for s in shas.values()),
               "bit_identical": shas["base"] == shas["this"] and len(shas["this"]) == 1,
               "base_runs_ms": [1e3 * r["s_per_step"] for r in runs["base"]],
               "this_runs_ms": [1e3 * r["s_per_step"] for r in runs["this"]]}
        rows.append(row)
        print(f"{scene:9s} n={row['particles']:6d}  base {row['base_ms_per_step']:.3f} ms/step  "
              f"this {row['this_ms_per_step']:.3f} ms/step  ratio {row['ratio_this_over_base']:.3f}  "
              f"bit-identical {row['bit_identical']}", flush=True)
    if a.json:
        a.json.write_text(json.dumps({"threads": a.threads, "repeats": a.repeats, "base": str(trees["base"]),
                                      "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
