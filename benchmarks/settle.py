"""Settling-bed throughput benchmark: drumopt against LIGGGHTS 3.8 in the same invocation.

The case of benchmarks/settle/ (a copy of the shared peer case): 18,252 spheres of 30 mm
from ``settle.data`` fall under gravity into a box of planes (E = 1e7 Pa, the material
values of ``settle.in``, dt = 5e-5 s), settle for ``nsettle`` steps; then ``nsteps`` steps
of the settled bed are timed. Reported: particle-steps per second of both codes on 1 and
2 cores (median of ``--repeats`` timed runs, the two codes' runs interleaved), their ratio,
and the physics of both settled beds after ``nsettle`` + ``nsteps`` steps (contacts, mean
overlap, kinetic energy).

    python benchmarks/settle.py [--threads 1 2] [--repeats 3] [--no-liggghts]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from host import describe as describe_host  # noqa: E402

CASE = HERE / "settle"


def read_lammps_data(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions (m), radii (m), densities (kg/m³), velocities (m/s) of a LIGGGHTS data file
    with ``atom_style granular`` (id type diameter density x y z)."""
    lines = path.read_text().splitlines()
    atoms_at = next(i for i, l in enumerate(lines) if l.strip() == "Atoms")
    vel_at = next(i for i, l in enumerate(lines) if l.strip() == "Velocities")
    rows = [l.split() for l in lines[atoms_at + 1:vel_at] if l.strip()]
    a = np.array(rows, dtype=float)
    a = a[np.argsort(a[:, 0])]
    vrows = [l.split() for l in lines[vel_at + 1:] if l.strip()]
    v = np.array(vrows, dtype=float)
    v = v[np.argsort(v[:, 0])]
    return a[:, 4:7].copy(), 0.5 * a[:, 2].copy(), a[:, 3].copy(), v[:, 1:4].copy()


def build_simulation():
    """The settle case as a drumopt Simulation (same spheres, materials, walls, dt, skin)."""
    from dem import Interaction, Material, Simulation

    pos, rad, rho, vel = read_lammps_data(CASE / "settle.data")
    sim = Simulation(gravity=(0.0, 0.0, -9.81), dt=5.0e-5, rolling_model="epsd2", skin=0.003)
    sim.add_material(Material("bead", density=float(rho[0]), youngs_modulus=1.0e7, poisson_ratio=0.28))
    sim.add_material(Material("box", density=7850.0, youngs_modulus=1.0e7, poisson_ratio=0.30))
    sim.set_interaction("bead", "bead", Interaction(0.5, 0.80, 0.10))
    sim.set_interaction("bead", "box", Interaction(0.5, 0.51, 0.05))
    sim.add_spheres(pos, rad, material="bead", velocities=vel)
    L = 1.28
    for point, normal in [((0, 0, 0), (0, 0, 1)), ((0, 0, 0), (1, 0, 0)), ((L, 0, 0), (-1, 0, 0)),
                          ((0, 0, 0), (0, 1, 0)), ((0, L, 0), (0, -1, 0))]:
        sim.add_plane(point, normal, material="box")
    return sim


def bed_physics(sim) -> dict:
    c = sim.contacts()
    return {"n_contacts": int(c["i"].size), "mean_overlap_m": float(c["overlap"].mean()) if c["i"].size else 0.0,
            "kinetic_energy": sim.kinetic_energy}


def settle_drumopt(threads: int, nsettle: int):
    """The settle case in drumopt on ``threads`` threads, after ``nsettle`` steps, and the
    time (s) those took."""
    import numba

    numba.set_num_threads(threads)
    sim = build_simulation()
    t0 = time.perf_counter()
    sim.run(steps=nsettle)
    return sim, time.perf_counter() - t0


def time_drumopt(sim, nsteps: int) -> float:
    """Seconds for the next ``nsteps`` steps of the settled bed."""
    t0 = time.perf_counter()
    sim.run(steps=nsteps)
    return time.perf_counter() - t0


def summarise_drumopt(sim, threads: int, times: list[float], settle_s: float, nsteps: int, physics: dict) -> dict:
    med = statistics.median(times)
    out = {"threads": threads, "loop_times_s": times, "loop_time_s": med, "settle_time_s": settle_s,
           "particle_steps_per_s": sim.n_particles * nsteps / med, "n_particles": sim.n_particles}
    out.update(physics)
    return out


def summarise_peer(np_: int, runs: list[dict], pos, rad, nsteps: int) -> dict:
    from liggghts import bed_contact_stats

    res = runs[-1]
    med = statistics.median(r["loop_time_s"] for r in runs)
    stats = bed_contact_stats(pos, rad)
    return {"np": np_, "loop_times_s": [r["loop_time_s"] for r in runs], "loop_time_s": med,
            "particle_steps_per_s": res["n_particles"] * nsteps / med, "n_contacts": res["n_contacts"],
            "mean_overlap_m": stats["mean_overlap_m"], "kinetic_energy": res["kinetic_energy"]}


def run_pair(n: int, nsettle: int, nsteps: int, repeats: int, peer: bool) -> tuple[dict, dict | None]:
    """drumopt and LIGGGHTS on ``n`` cores, their timed runs interleaved (drumopt, LIGGGHTS,
    drumopt, …) so that a slow spell of a shared host weighs on both alike."""
    from liggghts import liggghts_available, run_liggghts_settle, run_liggghts_settle_bed

    peer = peer and liggghts_available()
    sim, settle_s = settle_drumopt(n, nsettle)
    times, runs, bed, physics = [], [], None, None
    for r in range(repeats):
        times.append(time_drumopt(sim, nsteps))
        if r == 0:  # the bed after nsettle + nsteps steps, as in each LIGGGHTS run
            physics = bed_physics(sim)
        if peer:
            if r < repeats - 1:
                runs.append(run_liggghts_settle(n, nsettle, nsteps))
            else:  # the last run also dumps its bed for the physics check
                res, pos, rad = run_liggghts_settle_bed(n, nsettle, nsteps)
                runs.append(res)
                bed = (pos, rad)
    ours = summarise_drumopt(sim, n, times, settle_s, nsteps, physics)
    theirs = summarise_peer(n, runs, *bed, nsteps) if peer else None
    return ours, theirs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--nsettle", type=int, default=12000)
    ap.add_argument("--nsteps", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-liggghts", action="store_true")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    a = ap.parse_args(argv)
    results = []
    # compile once outside the timings
    warm = build_simulation()
    warm.run(steps=2)
    host = describe_host()
    for n in a.threads:
        ours, peer = run_pair(n, a.nsettle, a.nsteps, a.repeats, not a.no_liggghts)
        row = {"cores": n, "drumopt": ours, "liggghts": peer, "host": host}
        if peer:
            row["ratio"] = ours["particle_steps_per_s"] / peer["particle_steps_per_s"]
        results.append(row)
        print(f"{n} core(s): drumopt {ours['particle_steps_per_s']:.3e} particle-steps/s "
              f"({ours['loop_time_s']:.2f} s / {a.nsteps} steps; contacts {ours['n_contacts']}, "
              f"mean overlap {ours['mean_overlap_m']:.3e} m, KE {ours['kinetic_energy']:.3e} J)")
        if peer:
            print(f"          LIGGGHTS {peer['particle_steps_per_s']:.3e} particle-steps/s "
                  f"({peer['loop_time_s']:.2f} s; contacts {peer['n_contacts']}, mean overlap "
                  f"{peer['mean_overlap_m']:.3e} m, KE {peer['kinetic_energy']:.3e} J)")
            print(f"          ratio drumopt/LIGGGHTS = {row['ratio']:.2f}")
    if a.json:
        a.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
