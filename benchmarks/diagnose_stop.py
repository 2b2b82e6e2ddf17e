"""Diagnose an old (0.2.0) full-scale stop (issue #19 item 1; docs/shearer.md): run the `paper`
scenario with the drumopt code on PYTHONPATH, record particle WATCH's state every 10 steps from
T_WATCH (s) on, and at the stop report what it touches: its neighbours (overlap, bonded, held,
their own contacts, their distance from the drum's triangles), its distance from every wall,
its speed and force, and the history. Reads 0.2.0's internals (``sim.walls``, ``_Crusher``).

    git worktree add /tmp/wt_020 4810347
    PYTHONPATH=/tmp/wt_020 python benchmarks/diagnose_stop.py pushing 0.67 1 882 0.43 out.json

(benchmarks/results/diagnose_stop_*.json: that command's output, and that of
``ejection 0.94 1 5475 3.25``.)
"""
import json
import sys
import time

import numpy as np

import dem.shearer.run as R
from dem.simulation import SimulationError
from dem.walls.kernels import closest_point_triangle

mode, br, seed, watch, t_watch, out = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5]), sys.argv[6]
CHUNK = 10
hist = []
state = {}


def closest_on_triangles(p, tri):
    """Distance (m) from point p to each triangle (m, 3, 3), by the engine's own closest-point
    test (:func:`dem.walls.kernels.closest_point_triangle`, Ericson §5.1.5)."""
    tri = np.ascontiguousarray(tri, dtype=np.float64)
    q = np.array([closest_point_triangle(p[0], p[1], p[2], tri, t)[:3] for t in range(len(tri))])
    return np.linalg.norm(q - p, axis=1)


def report(sim):
    i = watch
    p, r = sim.positions, sim.radii
    x = p[i]
    d = np.linalg.norm(p - x, axis=1)
    ovl = r + r[i] - d
    ovl[i] = -1
    nb = np.flatnonzero(ovl > 0)
    b = sim.bonds
    intact = b["broken"] == 0
    bonded = set(b["j"][intact & (b["i"] == i)].tolist()) | set(b["i"][intact & (b["j"] == i)].tolist())
    fr = sim.frozen
    nb_bonds = sim.bonds_per_particle()
    drum = [w for w in sim.walls if getattr(w, "name", None) == "drum"]
    tri = drum[0].vertices_at(sim.time)[drum[0].topology.tri_vertices] if drum else None

    def drum_gap(j):
        return float((closest_on_triangles(p[j], tri).min() - r[j]) / r[j]) if tri is not None else None

    def second(j):
        dj = np.linalg.norm(p - p[j], axis=1)
        oj = r + r[j] - dj
        oj[j] = -1
        k = np.flatnonzero(oj > 0)
        return {"n_touch": int(k.size), "held": int(fr[k].sum()), "max_overlap_R": float(oj.max() / r[j])}

    neigh = [{"id": int(j), "overlap_R": float(ovl[j] / r[i]), "held": bool(fr[j]), "bonded": int(j) in bonded,
              "speed": float(np.linalg.norm(sim.velocities[j])), "velocity": sim.velocities[j].tolist(),
              "n_bonds_intact": int(nb_bonds[j]), "drum_gap_R": drum_gap(j), "its_contacts": second(j)} for j in nb]
    walls = []
    for w in sim.walls:
        name = getattr(w, "name", None)
        if name is None and hasattr(w, "normal"):
            nrm = np.round(np.asarray(w.normal), 3).tolist()
            name = {(0.0, 0.0, 1.0): "floor", (0.0, -1.0, 0.0): "seam back", (0.0, 0.0, -1.0): "roof"}.get(tuple(nrm), f"plane {nrm}")
        if hasattr(w, "normal") and hasattr(w, "point"):
            gap = float(np.dot(x - np.asarray(w.point), np.asarray(w.normal)) - r[i])
        else:
            try:
                tri = w.vertices_at(sim.time)[w.topology.tri_vertices]
                gap = float(closest_on_triangles(x, tri).min() - r[i])
            except Exception as e:  # noqa
                gap = f"n/a ({e})"
        walls.append({"wall": name, "gap_R": gap / r[i] if isinstance(gap, float) else gap})
    return {"t": sim.time, "step": sim.steps, "position": x.tolist(), "radius": float(r[i]),
            "velocity": sim.velocities[i].tolist(), "force": sim.forces[i].tolist(), "held": bool(fr[i]),
            "n_bonds_intact": len(bonded), "neighbours": neigh,
            "walls": sorted(walls, key=lambda w: w["gap_R"] if isinstance(w["gap_R"], float) else 9)[:6]}


orig = R._Crusher.advance


def advance(self, sim, target_steps):
    if sim.time + 1e-12 < t_watch:
        return orig(self, sim, target_steps)
    while sim.steps < target_steps:
        n = min(CHUNK, target_steps - sim.steps)
        try:
            orig(self, sim, sim.steps + n)
        except SimulationError as e:
            state["stop"] = report(sim)
            state["error"] = str(e)
            raise
        p, r = sim.positions, sim.radii
        d = np.linalg.norm(p - p[watch], axis=1)
        o = (r + r[watch] - d) / r[watch]
        o[watch] = -1
        hist.append({"t": sim.time, "force": sim.forces[watch].tolist(), "n_bonds": int(sim.bonds_per_particle()[watch]), "speed": float(np.linalg.norm(sim.velocities[watch])),
                     "max_overlap_R": float(o.max()), "n_touch": int((o > 0).sum()), "held": bool(sim.frozen[watch])})


R._Crusher.advance = advance
t0 = time.time()
try:
    R.run_scenario({"preset": "paper", "loading_mode": mode, "drum.barrel_ratio": br}, seed=seed)
    state["finished"] = True
except SimulationError:
    state["finished"] = False
state["wall_s"] = time.time() - t0
state["history"] = hist
json.dump(state, open(out, "w"), indent=1, default=float)
print(json.dumps({k: v for k, v in state.items() if k != "history"}, indent=1, default=float)[:3000])
