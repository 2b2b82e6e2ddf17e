"""Bonded-wall benchmark: what does the intact, held part of a coal wall cost per step?

The shearer scenario holds a bonded wall of tens of thousands of particles of which only a
few hundred to a few thousand near the drum move (``Simulation.freeze``). Here: a jittered
lattice of touching 10 mm spheres (default 37 × 30 × 30 = 33,300) glued by parallel bonds
into a wall standing on a floor plane; a rotating cylinder (the "cutter", axis along the
face, y) grinds the middle of its face while it is fed slowly into it; the ``--active``
particles nearest the cutter's path are free, all others frozen (frozen particles ignore
walls, so the cylinder may be unbounded: no open ends for a particle to slip in through).

The peer, run in the same invocation with the same time step: the same free particles plus
only the frozen particles bonded to them (the minimal boundary), i.e. the system without the
rest of the intact wall. Reported per ``--threads`` value and active count: the median
(of ``--repeats`` interleaved timed runs of ``--nsteps`` steps) cost per step of both, and
``ratio = cost(full wall) / cost(active + boundary)`` (target < 1.10; also the ratio of the
fastest runs, steadier on a shared host), plus whether the free
particles' trajectories agree bit for bit (they do unless a free particle reaches a frozen
particle of the wall that the peer lacks).

    python benchmarks/bonded_wall.py [--threads 1 2] [--active 1000] [--repeats 5] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

R = 0.010  # particle radius (m)
CUTTER_R = 0.05  # cutter radius (m)
CUTTER_BITE = 0.1 * R  # initial interference of the cutter with the wall face (m)
CUTTER_V = 0.02  # feed speed into the wall (m/s)
CUTTER_W = 20.0  # rotation about its axis (rad/s)


def wall_positions(shape: tuple[int, int, int], seed: int = 0) -> np.ndarray:
    """A lattice of touching spheres (spacing 2R) with ±1 % R jitter, x-major order."""
    nx, ny, nz = shape
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    return R + 2.0 * R * g + rng.uniform(-0.01 * R, 0.01 * R, g.shape)


def cut_region(pos: np.ndarray, n_active: int, x0: float, x1: float, zc: float) -> np.ndarray:
    """Ids of the ``n_active`` particles nearest the region swept by the cutter (axis along y
    at height ``zc``, moving from x = x0 to x1)."""
    xs = np.clip(pos[:, 0], x0, x1)
    d = np.hypot(pos[:, 0] - xs, pos[:, 2] - zc)
    return np.sort(np.argsort(d, kind="stable")[:n_active])


def build(pos: np.ndarray, free: np.ndarray, dt: float | None, cutter: tuple[float, float, float], floor: float):
    """A Simulation of the spheres ``pos``, bonded, all frozen except ``free``, with the cutter."""
    from dem import Interaction, Material, Simulation

    sim = Simulation(gravity=(0.0, 0.0, -9.81), dt=dt, skin=0.25 * R)
    sim.add_material(Material("coal", density=1400.0, youngs_modulus=5.0e7, poisson_ratio=0.3))
    sim.add_material(Material("steel", density=7800.0, youngs_modulus=5.0e7, poisson_ratio=0.3))
    sim.set_interaction("coal", "coal", Interaction(0.5, 0.6, 0.05))
    sim.set_interaction("coal", "steel", Interaction(0.5, 0.6, 0.05))
    sim.add_spheres(pos, R, material="coal")
    sim.add_bonds(normal_strength=1.0e5, shear_strength=1.0e5, damping=0.1)
    frozen = np.ones(len(pos), bool)
    frozen[free] = False
    sim.freeze(np.flatnonzero(frozen))
    xc, yc, zc = cutter
    sim.add_cylinder(CUTTER_R, point=(xc, yc, zc), axis=(0.0, 1.0, 0.0), inside=False, material="steel",
                     velocity=(CUTTER_V, 0.0, 0.0), angular_velocity=(0.0, CUTTER_W, 0.0))
    sim.add_plane(point=(0.0, 0.0, floor), normal=(0.0, 0.0, 1.0), material="steel")
    return sim


def run_case(shape, n_active: int, threads: int, nsteps: int, repeats: int, warm: int) -> dict:
    import numba

    numba.set_num_threads(threads)
    pos = wall_positions(shape)
    lo = pos.min(axis=0) - R
    hi = pos.max(axis=0) + R
    yc, zc = 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])
    xc0 = lo[0] - CUTTER_R + CUTTER_BITE  # the cutter bites into the wall face
    cut = (xc0, yc, zc)
    full0 = build(pos, np.zeros(0, np.int64), None, cut, lo[2])
    dt = full0.dt
    travel = CUTTER_V * dt * (warm + repeats * nsteps)
    free = cut_region(pos, n_active, xc0, xc0 + travel, zc)
    full = build(pos, free, dt, cut, lo[2])
    # the peer: the free particles and the frozen ones bonded to them, in the same order
    b = full.bonds
    isfree = np.zeros(len(pos), bool)
    isfree[free] = True
    touch = isfree[b["i"]] | isfree[b["j"]]
    keep = np.union1d(free, np.concatenate([b["i"][touch], b["j"][touch]]))
    peer = build(pos[keep], np.searchsorted(keep, free), dt, cut, lo[2])
    free_in_peer = np.searchsorted(keep, free)
    for s in (full, peer):
        s.run(steps=warm)
    tf, tp = [], []
    for _ in range(repeats):  # interleaved, so drifts in machine load hit both alike
        t0 = time.perf_counter()
        full.run(steps=nsteps)
        tf.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        peer.run(steps=nsteps)
        tp.append(time.perf_counter() - t0)
    mf, mp = statistics.median(tf), statistics.median(tp)
    dx = float(np.abs(full.positions[free] - peer.positions[free_in_peer]).max())
    return {
        "threads": threads, "n_particles": full.n_particles, "n_active": int(free.size),
        "n_peer": peer.n_particles, "n_boundary": int(peer.n_particles - free.size), "dt_s": dt,
        "nsteps": nsteps, "repeats": repeats,
        "full_times_s": tf, "peer_times_s": tp,
        "full_us_per_step": 1e6 * mf / nsteps, "peer_us_per_step": 1e6 * mp / nsteps,
        "ratio": mf / mp, "ratio_of_minima": min(tf) / min(tp),
        "bonds_broken": int((full.bonds["broken"] > 0).sum()),
        "rebuilds": [full.n_rebuilds, peer.n_rebuilds],
        "free_trajectories_identical": dx == 0.0, "free_max_position_difference_m": dx,
        "cutter_travel_m": travel,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--active", type=int, nargs="+", default=[1000], help="free particles near the cutter")
    ap.add_argument("--shape", type=int, nargs=3, default=[37, 30, 30], help="lattice (x y z); x into the wall")
    ap.add_argument("--nsteps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--warm", type=int, default=200, help="untimed steps first (compilation, first contacts)")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    a = ap.parse_args(argv)
    results = []
    for n_act in a.active:
        for t in a.threads:
            r = run_case(tuple(a.shape), n_act, t, a.nsteps, a.repeats, a.warm)
            results.append(r)
            print(f"{t} thread(s), {r['n_active']} free of {r['n_particles']}: full wall "
                  f"{r['full_us_per_step']:.1f} µs/step, active + boundary ({r['n_peer']}) "
                  f"{r['peer_us_per_step']:.1f} µs/step, ratio {r['ratio']:.3f} (of minima {r['ratio_of_minima']:.3f}) "
                  f"(rebuilds {r['rebuilds']}, bonds broken {r['bonds_broken']}, "
                  f"free trajectories identical: {r['free_trajectories_identical']})", flush=True)
    if a.json:
        a.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
