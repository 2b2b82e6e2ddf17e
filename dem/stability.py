"""Stability of a run: the bonds' stable time step, the limits every step checks, the start
checks, and what an unstable stop tells the user. Plain functions over the state arrays
(:mod:`dem.state`) and wall specs (:mod:`dem.walls`); :class:`dem.Simulation` calls them."""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from . import bonds as bondlib
from .materials import MaterialTable
from .state import Bonds, ClumpArrays, ParticleArrays, WallSlots
from .walls import kernel_labels, style_of


def bond_time_step(p: ParticleArrays, b: Bonds, c: ClumpArrays) -> float:
    """Oscillation period 2π/ω_max (s) of the stiffest bonded mode (inf without bonds);
    a simulation's ``dt`` takes ``dt_fraction`` of it. ω_max² is bounded as Gershgorin's
    theorem bounds the largest eigenvalue of the mass-scaled bond stiffness: twice the
    largest diagonal term, Σ kn A / m in translation and Σ (kn I + ks A R_i (R_i + R_j)) / I_p
    in rotation (a clump: over all its members' bonds, with the levers from its centre of
    mass; see the code); the bonds' damping ratio ζ shortens it by √(1 + ζ²) − ζ."""
    if b.i.size == 0:
        return math.inf
    rb = b.params[:, bondlib.B_RADIUS]
    area, inertia = np.pi * rb**2, 0.25 * np.pi * rb**4
    k_lin = b.params[:, bondlib.B_KN] * area
    n = p.radius.shape[0]
    ktr = np.bincount(b.i, k_lin, n) + np.bincount(b.j, k_lin, n)
    kn_i = b.params[:, bondlib.B_KN] * inertia
    ks_a = b.params[:, bondlib.B_KS] * area
    ri, rj = p.radius[b.i], p.radius[b.j]
    krot = (np.bincount(b.i, kn_i + ks_a * ri * (ri + rj), n)
            + np.bincount(b.j, kn_i + ks_a * rj * (ri + rj), n))
    w2 = 2.0 * np.maximum(ktr * p.inv_mass, krot * p.inv_inertia)
    if c.mass.size:
        # a clump is one body: its bonds' stiffness summed over its members, and in
        # rotation about its centre each bond end's lever r (centre of mass to the
        # contact point) — kn A |r × n|² for the normal spring, ks A |r|² for the shear
        # spring, kn I for bending — over the clump's least principal moment
        x, X = p.pos, c.pos[np.maximum(p.clump, 0)]
        d = x[b.j] - x[b.i]
        nrm = d / np.linalg.norm(d, axis=1)[:, None]
        rot = np.zeros(n)
        for end, sign in ((b.i, 1.0), (b.j, -1.0)):
            r = x[end] + sign * p.radius[end][:, None] * nrm - X[end]
            np.add.at(rot, end, kn_i + k_lin * (np.cross(r, nrm) ** 2).sum(axis=1)
                      + ks_a * (r * r).sum(axis=1))
        member = p.clump >= 0
        w2[member] = 0.0
        cl = p.clump[member]
        ktr_c = np.bincount(cl, ktr[member], c.mass.size)
        krot_c = np.bincount(cl, rot[member], c.mass.size)
        w2 = np.concatenate([w2, 2.0 * np.maximum(ktr_c / c.mass, krot_c / c.inertia.min(axis=1))])
    # viscous damping ζ narrows the stability limit ω dt < 2 to 2(√(1+ζ²) − ζ)
    zeta = float(b.params[:, bondlib.B_ZETA].max())
    return 2.0 * math.pi / math.sqrt(float(w2.max())) * (math.sqrt(1.0 + zeta**2) - zeta)


def stability_limits(p: ParticleArrays, walls: list, t: float, gravity: np.ndarray, overlap_limit: float,
                     domain: tuple[np.ndarray, np.ndarray] | None = None, max_speed: float | None = None
                     ) -> np.ndarray:
    """[overlap limit, max speed (m/s), domain lo (3), domain hi (3), 1/max speed²] for the
    kernels. Without a given ``domain`` (m) it is the particles' and walls' extent at time
    ``t`` (s) grown by ten system sizes (at least 1 m); without a given ``max_speed`` it is
    ten times the largest of 1 m/s, the particles' speeds, free fall over the system size and
    each wall's surface speed."""
    pts = [p.pos, *(w.extent_points(t) for w in walls)]
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    size = float(np.max(hi - lo)) + 2.0 * float(p.radius.max())
    if domain is not None:
        dlo, dhi = domain
    else:
        grow = max(10.0 * size, 1.0)
        dlo, dhi = lo - grow, hi + grow
    if max_speed is not None:
        vmax = float(max_speed)
    else:
        speeds = [1.0, float(np.sqrt((p.vel**2).sum(axis=1)).max()),
                  math.sqrt(2.0 * float(np.linalg.norm(gravity)) * size)]
        for w in walls:
            reach = size + float(np.linalg.norm(w.motion.center - 0.5 * (lo + hi)))
            speeds.append(float(np.linalg.norm(w.motion.velocity))
                          + float(np.linalg.norm(w.motion.angular_velocity)) * reach)
        vmax = 10.0 * max(speeds)
    return np.array([overlap_limit, vmax, *dlo, *dhi, 1.0 / vmax**2], dtype=np.float64)


def check_start_walls(p: ParticleArrays, walls: list, t: float, overlap_limit: float) -> None:
    """A clear error for particles that start behind a wall or deeply overlapping it, for each
    wall style that has an inside (``start_distance``)."""
    for k, w in enumerate(walls):
        dist = w.start_distance(p.pos, t)
        if dist is None:
            continue
        bad = dist < (1.0 - overlap_limit) * p.radius
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"particle {i} at {p.pos[i].tolist()} starts inside or deeply overlapping wall {k} "
                f"({style_of(w).NAME}): distance {dist[i]:.4g} m for radius {p.radius[i]:.4g} m "
                f"({int(bad.sum())} particles in all)")


def overlap_diagnosis(p: ParticleArrays, b: Bonds, slots: WallSlots, walls: list, materials: MaterialTable,
                      t: float, dt: float, i: int, overlap: float = 0.0) -> dict:
    """What particle ``i`` touches and whether an impact can explain its overlap (see
    :meth:`dem.Simulation.overlap_diagnosis`); ``slots`` are the wall contacts of the last
    step, ``t`` (s) the time and ``dt`` (s) the step."""
    n = p.radius.shape[0]
    x, r = p.pos[i], float(p.radius[i])
    d = np.linalg.norm(p.pos - x, axis=1)
    touch = (d < p.radius + r) & (np.arange(n) != i)
    if p.clump[i] >= 0:
        touch &= p.clump != p.clump[i]
    ovl_pair = float(((p.radius + r - d)[touch] / np.minimum(p.radius[touch], r)).max()) if touch.any() else 0.0
    intact = b.broken == bondlib.BROKEN_INTACT
    partners = np.concatenate([b.j[(b.i == i) & intact], b.i[(b.j == i) & intact]])
    bonded = np.zeros(n, bool)
    bonded[partners] = True
    kernel_walls = kernel_labels(walls)
    touched = [kernel_walls[int(slots.obj[k * n + i])] for k in range(int(slots.count[i]))]
    names = sorted({label for label, _ in touched})
    wall_speed = 0.0
    for _, w in touched:
        _, c = w.motion.transform(t)
        v = w.motion.velocity + np.cross(w.motion.angular_velocity, x - c)
        wall_speed = max(wall_speed, float(np.linalg.norm(v)))
    speed = float(np.linalg.norm(p.vel[i]))
    v_app = speed + wall_speed
    coal = materials[materials.names[int(p.mtype[i])]]
    e_star = coal.youngs_modulus / (1.0 - coal.poisson_ratio**2)  # against a rigid wall: the softest case
    m = float(p.mass[i])
    impact = (15.0 * m * v_app**2 / (16.0 * e_star * math.sqrt(r))) ** 0.4 / r
    step = v_app * dt / r
    ovl = max(ovl_pair, float(overlap))
    jam = impact < 0.5 * ovl and step < 0.1 * ovl
    return {"particle": int(i), "overlap": ovl, "speed": speed, "walls": names,
            "held": int((touch & (p.frozen > 0)).sum()), "bonded": int((touch & bonded).sum()),
            "free": int((touch & (p.frozen == 0) & ~bonded).sum()), "approach_speed": v_app,
            "impact_overlap": impact, "step_overlap": step, "kind": "jam" if jam else "impact"}


def instability_message(p: ParticleArrays, limits: np.ndarray, danger: np.ndarray,
                        diagnose: Callable[[int, float], dict], t: float, steps: int, dt: float,
                        dt_fraction: float) -> str:
    """The message of an unstable stop: which particle, what went wrong (NaN, left the domain,
    too fast, too deep an overlap and what it touches, from ``diagnose(i, overlap)``) and the
    knob that helps (the time step, or for a kinematic jam the geometry)."""
    lim = limits
    d = np.where(np.isnan(danger), np.inf, danger)
    i = int(np.argmax(d))
    x, v = p.pos[i], p.vel[i]
    speed = float(np.linalg.norm(v))
    knob = (f"Likely cause: the time step is too large for the contact stiffness or impact speed — reduce "
            f"dt_fraction (now {dt_fraction}, dt = {dt:.3g} s) or the Young's modulus of the materials.")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        what = f"particle {i} has NaN/infinite position or velocity"
    elif np.any(x < lim[2:5]) or np.any(x > lim[5:8]):
        what = (f"particle {i} left the domain {lim[2:5].round(3).tolist()}–{lim[5:8].round(3).tolist()} m "
                f"(at {x.round(3).tolist()} m)")
    elif speed > lim[1]:
        what = f"particle {i} moves at {speed:.4g} m/s, above max_speed = {lim[1]:.4g} m/s (energy blow-up)"
    else:
        what = (f"particle {i} at {np.round(x, 4).tolist()} m overlaps by {danger[i] * lim[0]:.3g} × its radius "
                f"(limit {lim[0]})")
        g = diagnose(i, float(danger[i] * lim[0]))
        touches = ", ".join([*(f"wall '{w}'" for w in g["walls"]),
                             *(f"{g[k]} {k} particle{'s' if g[k] != 1 else ''}" for k in ("held", "bonded", "free")
                               if g[k])]) or "nothing"
        what += f"; it touches {touches}"
        if g["kind"] == "jam":
            knob = (f"This is a kinematic jam, not a time-step problem: an impact at its approach speed "
                    f"({g['approach_speed']:.3g} m/s) would overlap only {g['impact_overlap']:.2g} × its radius, so "
                    f"it is being driven into what it touches (a moving wall against fixed walls or held "
                    f"particles, or a gap narrower than the particle). Widen the clearance, let held particles "
                    f"near moving parts go free, or treat such particles as crushed (the shearer scenario does); "
                    f"a smaller dt_fraction will not help.")
    return f"unstable run at t = {t:.6g} s (step {steps}): {what}. {knob}"
