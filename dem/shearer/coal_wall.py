"""The bonded coal wall (docs/design.md §3.3, §4): a dense random packing, settled, cached, bonded.

1. **Packing** (:func:`packing`): spheres with radii uniform in r(1 ± spread) are dropped from
   a jittered loose lattice into the wall's box (floor and four side planes) and settled
   under gravity with the coal's density, a low sliding friction
   (``run.packing_friction``, for a dense bed) and a settling stiffness of at most 1e7 Pa
   (a step √(E/1e7) times longer than the run's). Particles above the wall height are then
   removed, and every radius is shrunk by half of its largest overlap with a neighbour or
   the floor, so the wall starts touching but stress-free (radii change by ~1–3 %). The
   result is cached on disk (``$DRUMOPT_CACHE`` or ``~/.cache/drumopt``) under the hash of
   everything it depends on, so a second run does not rebuild it. With lump coal
   (``coal.shape`` a clump shape of :mod:`dem.clumps`, e.g. the source study's pyramid) the
   same is done with rigid clumps in random orientations whose volume-equivalent radii are
   uniform in r(1 ± spread); the lattice spacing is the lumps' bounding diameter, a lump is
   kept only when all its members lie in the box, and each lump is shrunk about its centre
   (orientation kept) until no member overlaps a member of another lump or the box.
2. **Pocket**: the particles inside the envelope the drum has swept by t = 0 are removed — that
   coal has been cut before the run starts. With ``drum.start_engagement = 1`` (the default) the
   wall starts at the drum axis, and the face ahead of the drum is the front half of the cutting
   circle: the drum cuts at full height from the first step, as along a face already under way.
3. **Bonds**: every pair closer than ``bonds.gap`` × the smallest radius is glued with
   parallel bonds (:meth:`dem.Simulation.add_bonds`); for lumps, every pair of members of two
   lumps (clump to clump: a lump is held to each neighbour by the bonds of its members that
   touch it).
4. **Held and sleeping**: every wall particle starts frozen (held, no cost); the run wakes
   those within reach of the drum (:func:`wake`; a lump by its centre, all its members at
   once). The back and bottom layers are therefore held until the drum cuts into them.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..io.atomic import atomic_write
from .config import ShearerConfig

PACKING_VERSION = 2  # bump when the packing procedure or the numbers of its settling run change (invalidates the cache); 2: the blocked pair sweep changed the summation order
SETTLE_E_MAX = 1.0e7  # Pa: the stiffness used while settling


def cache_dir() -> Path:
    """Where packings are cached: ``$DRUMOPT_CACHE`` or ``~/.cache/drumopt``, then ``packings/``."""
    root = os.environ.get("DRUMOPT_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "drumopt")
    return Path(root) / "packings"


def packing_key(cfg: ShearerConfig, seed: int) -> dict:
    """Everything the packing depends on (its cache key)."""
    lo, hi = cfg.coal_wall_bounds
    c = cfg.coal
    return {"version": PACKING_VERSION, "size": [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]],
            "radius": c.radius, "spread": c.radius_spread, "density": c.density,
            "youngs_modulus": min(c.youngs_modulus, SETTLE_E_MAX), "poisson_ratio": c.poisson_ratio,
            "friction": cfg.run.packing_friction, "seed": int(seed),
            **({"shape": c.shape} if c.shape != "sphere" else {})}  # sphere keys as before: their caches stay valid


class Packing(NamedTuple):
    """A settled wall packing: ``positions`` (n, 3) m — sphere centres, or the lumps' centres of
    mass —, ``radii`` (n,) m — sphere radii, or the lumps' volume-equivalent radii —,
    ``orientations`` (n, 4) unit quaternions (w, x, y, z) of the lumps (shape frame → world;
    None for spheres) and ``info`` (``cached``, ``settle_wall_time_s``, ``n_particles`` (bodies),
    ``solid_fraction``, ``key``)."""

    positions: np.ndarray
    radii: np.ndarray
    orientations: np.ndarray | None
    info: dict


def packing(cfg: ShearerConfig, seed: int, use_cache: bool = True) -> Packing:
    """The settled packing of ``cfg``'s wall (in its box at ``cfg.coal_wall_bounds``) for
    packing seed ``seed``, from the cache when it is there."""
    key = packing_key(cfg, seed)
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:20]
    path = cache_dir() / f"wall-{digest}.npz"
    lo = np.array(cfg.coal_wall_bounds[0])
    if use_cache and path.exists():
        try:
            with np.load(path) as z:
                rel, rad, wall_s = z["rel"], z["radius"], float(z["settle_wall_time_s"])
                quat = z["quat"] if "shape" in key else None
            return Packing(rel + lo, rad, quat, _info(True, wall_s, rel, rad, key))
        except (OSError, KeyError, ValueError):
            pass  # a damaged cache entry: rebuild it
    t0 = time.perf_counter()
    rel, rad, quat = _settle(key)
    wall_s = time.perf_counter() - t0
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        extra = {} if quat is None else {"quat": quat}
        with atomic_write(path) as f:  # a concurrent reader sees the old file or the new one
            np.savez(f, rel=rel, radius=rad, settle_wall_time_s=wall_s, key=json.dumps(key), **extra)
    return Packing(rel + lo, rad, quat, _info(False, wall_s, rel, rad, key))


def bounding_radii(cfg: ShearerConfig, radii: np.ndarray) -> np.ndarray:
    """The radius (m) of the sphere about each body's centre that holds the whole body: a
    sphere's radius, or for lumps of volume-equivalent radii ``radii`` the farthest member
    surface from the centre of mass."""
    if cfg.coal.shape == "sphere":
        return np.asarray(radii)
    from ..clumps import resolve_shape

    sh, _ = resolve_shape(cfg.coal.shape)
    return np.asarray(radii) * sh.bound_radius / sh.r_eq


def _info(cached: bool, wall_s: float, rel: np.ndarray, rad: np.ndarray, key: dict) -> dict:
    vol = float(np.prod(key["size"]))
    return {"cached": cached, "settle_wall_time_s": wall_s, "n_particles": int(rad.size),
            "solid_fraction": float(np.sum(4.0 / 3.0 * np.pi * rad**3) / vol), "key": key}


def _settle(key: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Drop and settle the packing of ``key`` in the box [0, size]; returns (positions, radii,
    orientations or None for spheres)."""
    from ..clumps import resolve_shape
    from ..materials import Interaction, Material
    from ..simulation import Simulation

    lx, ly, lz = key["size"]
    r0, spread = key["radius"], key["spread"]
    shape = key.get("shape", "sphere")
    sh, _ = resolve_shape(shape)
    rmax = r0 * (1.0 + spread) * (sh.bound_radius / sh.r_eq)
    rng = np.random.default_rng([key["seed"], 0xC0A1])
    a = 2.0 * rmax * 1.02  # lattice spacing: no two bodies touch at the start
    nx, ny = max(1, int(lx / a)), max(1, int(ly / a))
    mean_vol = 4.0 / 3.0 * np.pi * r0**3 * (1.0 + spread**2)  # E[r³] for uniform radii, to O(spread²)
    n_want = int(math.ceil(0.66 * lx * ly * lz / mean_vol))  # a little more than fits at φ ≈ 0.6
    nz = int(math.ceil(n_want / (nx * ny)))
    ix, iy, iz = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    pos = np.stack([(ix.ravel() + 0.5) * lx / nx, (iy.ravel() + 0.5) * ly / ny, rmax + iz.ravel() * a], axis=1)
    pos[:, :2] += rng.uniform(-0.5, 0.5, (pos.shape[0], 2)) * np.array([lx / nx - a, ly / ny - a]).clip(0.0)
    rad = r0 * (1.0 + spread * rng.uniform(-1.0, 1.0, pos.shape[0]))
    vel = rng.normal(0.0, 0.05, pos.shape)
    # the settling is not measured, only its end state: a larger step than a run's
    sim = Simulation(gravity=(0.0, 0.0, -9.81), seed=key["seed"], rolling_model="none", dt_fraction=0.35)
    sim.add_material(Material("coal_settle", density=key["density"], youngs_modulus=key["youngs_modulus"],
                              poisson_ratio=key["poisson_ratio"]))
    sim.add_material(Material("box", density=7850.0, youngs_modulus=key["youngs_modulus"], poisson_ratio=0.3))
    it = Interaction(restitution=0.3, sliding_friction=key["friction"], rolling_friction=0.0)
    sim.set_interaction("coal_settle", "coal_settle", it)
    sim.set_interaction("coal_settle", "box", Interaction(restitution=0.3, sliding_friction=0.0, rolling_friction=0.0))
    if shape == "sphere":
        sim.add_spheres(pos, rad, material="coal_settle", velocities=vel)
    else:
        q = rng.normal(size=(pos.shape[0], 4))  # uniform random orientations
        sim.add_clumps(pos, shape, material="coal_settle", orientations=q / np.linalg.norm(q, axis=1)[:, None],
                       scale=rad, velocities=vel)
    for point, normal in (((0, 0, 0), (0, 0, 1)), ((0, 0, 0), (1, 0, 0)), ((lx, 0, 0), (-1, 0, 0)),
                          ((0, 0, 0), (0, 1, 0)), ((0, ly, 0), (0, -1, 0))):
        sim.add_plane(point=point, normal=normal, material="box")
    height = float(pos[:, 2].max())
    fall = math.sqrt(2.0 * height / 9.81)
    sim.run(duration=fall + 0.1)
    # settle until the bed is at rest: mean speed below 5 mm/s, at most 1 s more
    for _ in range(20):
        sim.run(duration=0.05)
        if float(np.sqrt((sim.velocities**2).sum(axis=1)).mean()) < 5e-3:
            break
    p, r = sim.positions, sim.radii
    inside = (p[:, 2] + r <= lz) & np.all(p >= 0.0, axis=1) & (p[:, 0] <= lx) & (p[:, 1] <= ly)
    if shape == "sphere":
        p, r = p[inside], r[inside]
        return p, _shrink_overlaps(p, r, lx, ly), None
    body = sim.particle_clumps
    keep = np.ones(sim.n_clumps, bool)
    np.logical_and.at(keep, body, inside)  # a lump stays when every member is inside
    centre, quat = sim.clump_positions[keep], sim.clump_orientations[keep]
    return centre, _shrink_lumps(centre, rad[keep], quat, sh, lx, ly), quat


def _shrink_lumps(centre: np.ndarray, r_eq: np.ndarray, quat: np.ndarray, sh, lx: float, ly: float,
                  sweeps: int = 8) -> np.ndarray:
    """Volume-equivalent radii (m) of lumps (centres m, radii ``r_eq`` m, orientations ``quat``)
    each scaled about its centre, orientation kept, until no member overlaps a member of another
    lump, the floor or the side planes: touching, stress-free (the lumps' analogue of
    :func:`_shrink_overlaps`)."""
    from ..bonds import find_bond_pairs
    from ..clumps import quat_mul, quat_to_matrix

    k = sh.radii.size
    quat = np.asarray(quat, dtype=np.float64)
    rot = quat_to_matrix(quat_mul(quat, np.broadcast_to(sh.q_frame, quat.shape)))  # principal frame → world
    body_off = np.einsum("nij,kj->nki", rot, sh.offsets / sh.r_eq)  # (n, k, 3) per unit r_eq
    body_rad = sh.radii / sh.r_eq
    owner = np.repeat(np.arange(r_eq.size), k)
    r = r_eq.astype(np.float64).copy()
    for _ in range(sweeps):
        mp = (centre[:, None, :] + r[:, None, None] * body_off).reshape(-1, 3)
        mr = (r[:, None] * body_rad[None, :]).reshape(-1)
        i, j = find_bond_pairs(mp, mr, 0.0, owner)
        ovl = np.clip(mr[i] + mr[j] - np.linalg.norm(mp[i] - mp[j], axis=1), 0.0, None)
        worst = np.zeros(mr.size)
        np.maximum.at(worst, i, 0.5 * ovl)
        np.maximum.at(worst, j, 0.5 * ovl)
        gap_walls = np.min(np.stack([mp[:, 2], mp[:, 0], lx - mp[:, 0], mp[:, 1], ly - mp[:, 1]]), axis=0)
        worst = np.maximum(worst, np.clip(mr - gap_walls, 0.0, None))
        if not np.any(worst > 0.0):
            break
        per_lump = np.zeros(r.size)
        np.maximum.at(per_lump, owner, worst / mr)  # the largest overlap of a lump's members, in their radii
        r *= 1.0 - per_lump * 1.000001
    return r


def _shrink_overlaps(p: np.ndarray, r: np.ndarray, lx: float, ly: float) -> np.ndarray:
    """Radii less half of each particle's largest overlap with a neighbour (and all of its
    overlap with the floor and side planes): touching, stress-free."""
    from ..bonds import find_bond_pairs

    i, j = find_bond_pairs(p, r, 0.0)
    ovl = r[i] + r[j] - np.linalg.norm(p[i] - p[j], axis=1)
    worst = np.zeros(r.size)
    np.maximum.at(worst, i, 0.5 * np.clip(ovl, 0.0, None))
    np.maximum.at(worst, j, 0.5 * np.clip(ovl, 0.0, None))
    gap_walls = np.min(np.stack([p[:, 2], p[:, 0], lx - p[:, 0], p[:, 1], ly - p[:, 1]]), axis=0)
    worst = np.maximum(worst, np.clip(r - gap_walls, 0.0, None))
    return r - worst * 1.000001


def add_bonds(sim, cfg: ShearerConfig) -> int:
    """Glue the wall in ``sim`` (coal spheres only) with the parallel bonds of ``cfg.bonds``
    (bond modulus ``modulus_ratio`` × the coal's E); returns the number of bonds."""
    b = cfg.bonds
    return sim.add_bonds(normal_strength=b.normal_strength, shear_strength=b.shear_strength,
                         compressive_strength=b.compressive_strength,
                         gap=b.gap * float(sim.radii.min()), radius_multiplier=b.radius_multiplier,
                         damping=b.damping, modulus=b.modulus_ratio * cfg.coal.youngs_modulus)


def find_neighbours(positions: np.ndarray, radii: np.ndarray, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i < j) of particles whose surfaces are closer than ``gap`` (m)."""
    from ..bonds import find_bond_pairs

    return find_bond_pairs(positions, radii, gap)


def pocket_mask(cfg: ShearerConfig, positions: np.ndarray, radii: np.ndarray, phase_margin: float = 0.0) -> np.ndarray:
    """Particles reaching into the envelope the cutting circle has swept by t = 0
    (:func:`dem.shearer.metrics.swept_distance`): the coal already cut, removed before the run."""
    from .metrics import swept_distance

    return swept_distance(cfg, positions, 0.0) < cfg.cutting_radius + radii + phase_margin


def gap_fill(cfg: ShearerConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Loose coal in the gap behind the drum at t = 0 (``conveyor.prefill_gap``): along a cut
    under way the gap between the face and the conveyor's near sidewall is full of coal the
    drum has already cut, and new coal spills over it into the conveyor; an empty gap would
    make its filling part of every measurement. Spheres of the coal's radii on a loose cubic
    lattice (spacing 2.05 × the largest radius; for lumps their bounding radius, and the
    radii returned are volume-equivalent), over x from one cutting diameter behind the
    axis to the axis, −gap < y < 0, up to the near sidewall's top. They are not wall coal:
    they are never counted as cut. Returns positions (n, 3) m and radii (n,) m."""
    c, co = cfg.conveyor, cfg.coal
    r_max = float(bounding_radii(cfg, np.array([co.radius * (1.0 + co.radius_spread)]))[0])
    a = 2.05 * r_max
    xc = cfg.drum_center[0]

    def axis(lo: float, hi: float) -> np.ndarray:
        n = int(math.floor((hi - lo - 2.0 * r_max) / a)) + 1
        return lo + r_max + a * np.arange(max(n, 0)) + 0.5 * ((hi - lo - 2.0 * r_max) - a * (max(n, 1) - 1))

    xs = axis(xc - 2.0 * cfg.cutting_radius, xc)
    ys = axis(-c.gap, 0.0)
    zs = axis(0.0, c.sidewall_height)
    if not (xs.size and ys.size and zs.size):
        return np.zeros((0, 3)), np.zeros(0)
    gx, gy, gz = np.meshgrid(xs, ys, zs, indexing="ij")
    pos = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    rad = co.radius * (1.0 + co.radius_spread * rng.uniform(-1.0, 1.0, pos.shape[0]))
    return pos, rad


def wake(cfg: ShearerConfig, positions: np.ndarray, t: float, margin: float) -> np.ndarray:
    """Wall particles within ``cutting radius + margin`` (m) of the drum axis at time ``t``."""
    xc = cfg.drum_center[0] + cfg.haulage_velocity * t
    zc = cfg.drum_center[2]
    return np.hypot(positions[:, 0] - xc, positions[:, 2] - zc) < cfg.cutting_radius + margin
