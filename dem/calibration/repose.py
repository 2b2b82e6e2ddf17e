"""Angle of repose of a heap of a named coal (lifted-cylinder test).

The coal (:mod:`dem.coals`; default the shearer's, ``coal-calibrated``) gives the particle
(spheres with its radius spread, or clumps), the rolling law and the friction pairs.
Procedure, the same for every seed:

1. **Fill.** ``particles`` particles (volume-equivalent radius 15 mm; clumps in random
   orientations; a ±1 mm jitter from ``seed``) on a loose lattice inside a steel cylinder of
   radius ``cylinder_radius`` standing on a steel plate (z = 0); they fall and settle until the
   mean kinetic energy per particle is below 1 µJ (at most 4 s). Default radius: the settled
   column is about as tall as it is wide, R = (N V / (0.5 · 2π))^⅓, 0.208 m for 2000. (The engine's
   cylinder is a one-sided wall; with a column twice as tall, the lumps piling up outside rose
   above the rising rim and met the wall from behind.)
2. **Lift.** The settled column (positions and orientations; contact histories start afresh)
   goes into a fresh simulation whose cylinder rises at ``lift_speed`` (0.1 m/s) until its
   lower rim is a lump's size above the highest lump; the lumps flow out onto the plate.
3. **Settle** until the mean kinetic energy per lump is below 0.1 µJ (at least 0.5 s, at most 4 s).
4. **Measure** with :func:`measure_repose_angle`: the heap axis is the median x, y of the lumps;
   the plate around it is cut into ``sectors`` (8) azimuthal sectors and radial bins one
   member-sphere diameter wide; in each bin the member sphere reaching highest gives a profile
   point (its distance ρ from the axis, the height of its top). In each sector a straight line
   is fitted by least squares to the profile points on the flank — at or beyond the sector's
   crest (its highest profile point; the innermost bins hold few spheres and often dip) — whose
   heights lie between 20 % and 80 % of the heap height H (the top of the highest sphere)
   **above the first layer of lumps**, b + [0.2, 0.8](H − b) with b = 2 × 15 mm: the lumps
   run out in a flat skirt one lump thick, which a small heap's 20 % line would otherwise
   take into its slope. The sector's angle is atan(−slope), the heap's the mean over the
   sectors (their standard deviation is reported too), and the angle of repose the mean over
   the seeds ± their standard deviation.

The contact stiffness is reduced to ``youngs_modulus`` (default 1e8 Pa, the shearer runs'
reduced stiffness, so the heap is calibrated at the stiffness it is used at; reported). The
runs use ``threads`` numba threads (default 1: on a 2-core machine shared with other jobs, two
threads ran ~9× slower per step than one). The source study's experiment measured 37.8°.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numba
import numpy as np
import pandas as pd

from ..clumps import named_shape
from ..coals import CoalModel, load_coal
from ..shearer.config import CoalConfig
from ..simulation import Simulation
from . import _common
from ._common import check_range, figure, out_dir, write_json

SEED_EXPERIMENT_DEG = 37.8
DEFAULT_YOUNGS_MODULUS = 1e8  # Pa: the shearer runs' reduced stiffness (ShearerConfig.coal.youngs_modulus)
DEFAULT_COAL = CoalConfig.model  # the shearer's coal: the one the calibration must hold for
DEFAULT_PARTICLES = 2000
SCALE = 0.015  # m, volume-equivalent radius of a lump
BASE_LAYER = 2 * SCALE  # m: the tops of a single layer of lumps on the plate (the run-out skirt)


def measure_repose_angle(positions, radii, plate_z: float = 0.0, centre=None, bin_width: float | None = None,
                         sectors: int = 8, band=(0.2, 0.8), base_layer: float = 0.0) -> dict:
    """Angle of a heap of spheres (``positions`` (n,3) m, ``radii`` (n,) m) on a plate at
    ``plate_z``, as described in the module docstring.

    ``centre`` (x, y) of the heap axis (default the median of the spheres' x and y);
    ``bin_width`` of the radial bins (default 2 × the median radius); ``band`` the fraction of
    the heap height whose profile points are fitted, measured above ``base_layer`` (m): the
    fitted heights are base_layer + band × (H − base_layer), H the heap height (a heap of lumps
    runs out in a skirt one lump thick, which is not part of its slope). Returns ``angle_deg`` (mean over sectors),
    ``sector_angles_deg``, ``sector_std_deg``, ``pooled_angle_deg`` (one fit to all sectors'
    points), ``height`` (m), ``centre``, and the profile points ``rho``, ``top``, ``sector``,
    ``used`` with the pooled line ``pooled_intercept``, ``pooled_slope``.
    """
    pos = np.asarray(positions, dtype=float).reshape(-1, 3)
    rad = np.broadcast_to(np.asarray(radii, dtype=float), (pos.shape[0],))
    if pos.shape[0] < 3:
        raise ValueError(f"positions must hold at least 3 spheres (got {pos.shape[0]})")
    sectors = check_range("sectors", sectors, 1, 360, integer=True)
    lo_f, hi_f = float(band[0]), float(band[1])
    if not (0.0 <= lo_f < hi_f <= 1.0):
        raise ValueError(f"band must be (lo, hi) with 0 <= lo < hi <= 1 (got {band!r})")
    c = np.median(pos[:, :2], axis=0) if centre is None else np.asarray(centre, dtype=float)
    w = 2.0 * float(np.median(rad)) if bin_width is None else check_range("bin_width", bin_width, 1e-9, 1e3)
    top = pos[:, 2] + rad - plate_z
    height = float(top.max())
    dx, dy = pos[:, 0] - c[0], pos[:, 1] - c[1]
    rho = np.hypot(dx, dy)
    sec = np.minimum((np.mod(np.arctan2(dy, dx), 2 * np.pi) / (2 * np.pi) * sectors).astype(int), sectors - 1)
    rbin = np.floor(rho / w).astype(int)
    # highest sphere per (sector, radial bin): sort by key then by top, take the last of each key
    key = sec.astype(np.int64) * (int(rbin.max()) + 1) + rbin
    order = np.lexsort((top, key))
    last = np.r_[key[order][1:] != key[order][:-1], True]
    pick = order[last]
    p_rho, p_top, p_sec = rho[pick], top[pick], sec[pick]
    base = check_range("base_layer", base_layer, 0.0, height)
    used = (p_top >= base + lo_f * (height - base)) & (p_top <= base + hi_f * (height - base))
    # only the flank: profile points at or beyond the sector's crest (its highest point) — the
    # innermost bins hold few spheres and often dip
    for s in range(sectors):
        m = p_sec == s
        if m.any():
            crest = p_rho[m][np.argmax(p_top[m])]
            used &= ~(m & (p_rho < crest))
    angles = np.full(sectors, np.nan)
    for s in range(sectors):
        m = used & (p_sec == s)
        if m.sum() >= 3 and np.ptp(p_rho[m]) > 0:
            slope = np.polyfit(p_rho[m], p_top[m], 1)[0]
            angles[s] = math.degrees(math.atan(-slope))
    if used.sum() >= 2 and np.ptp(p_rho[used]) > 0:
        slope, icpt = np.polyfit(p_rho[used], p_top[used], 1)
    else:
        slope, icpt = math.nan, math.nan
    ok = np.isfinite(angles)
    return {
        "angle_deg": float(angles[ok].mean()) if ok.any() else math.nan,
        "sector_angles_deg": angles, "sector_std_deg": float(angles[ok].std(ddof=1)) if ok.sum() > 1 else math.nan,
        "pooled_angle_deg": math.degrees(math.atan(-slope)) if np.isfinite(slope) else math.nan,
        "pooled_slope": float(slope), "pooled_intercept": float(icpt), "height": height, "centre": c,
        "rho": p_rho, "top": p_top, "sector": p_sec, "used": used, "bin_width": w,
        "band_m": (base + lo_f * (height - base), base + hi_f * (height - base)),
    }


def default_cylinder_radius(particles: int, scale: float = SCALE) -> float:
    """Radius (m) whose settled column (solid fraction 0.5) of ``particles`` of volume-equivalent
    radius ``scale`` (m) is as tall as it is wide."""
    v = particles * 4.0 / 3.0 * math.pi * scale**3 / 0.5
    return (v / (2.0 * math.pi)) ** (1.0 / 3.0)


def _settle(sim, n, ke_per_lump, t_min, t_max, chunk=0.05) -> float:
    t0 = sim.time
    while True:
        sim.run(duration=chunk)
        t = sim.time - t0
        if (t >= t_min and sim.kinetic_energy / n < ke_per_lump) or t >= t_max:
            return t


def _particle_bound(coal: CoalModel, scale: float) -> float:
    """Radius (m) of the sphere about its centre that holds one particle of ``coal``."""
    if coal.shape == "sphere":
        return scale * (1.0 + coal.radius_spread)
    shape = named_shape(coal.shape)
    return scale / shape.r_eq * shape.bound_radius


def build_heap(particles: int = 500, seed: int = 0, youngs_modulus: float = DEFAULT_YOUNGS_MODULUS,
               lift_speed: float = 0.1, cylinder_radius: float | None = None, dt_fraction: float = 0.2,
               coal: CoalModel | str = DEFAULT_COAL, scale: float = SCALE) -> dict:
    """Steps 1–3 of the module docstring for ``particles`` particles of ``coal`` (a
    :class:`dem.coals.CoalModel` or a stored name; its shape, size spread, rolling law and
    coefficients) of volume-equivalent radius ``scale`` (m); returns the final member positions
    and radii and the phase times."""
    coal = load_coal(coal) if isinstance(coal, str) else coal
    rng = np.random.default_rng(seed)
    bound = _particle_bound(coal, scale)
    rc = default_cylinder_radius(particles, scale) if cylinder_radius is None else cylinder_radius
    a = 2.0 * bound + 0.002
    inner = rc - bound - 0.001
    if inner < 0:
        raise ValueError(f"cylinder_radius must exceed a particle's size, {bound + 0.001:.3g} m (got {rc!r})")
    g = np.arange(-inner, inner + 1e-12, a)
    layer = np.array([(x, y) for x in g for y in g if x * x + y * y <= inner * inner])
    if layer.size == 0:
        layer = np.zeros((1, 2))
    n_layers = -(-particles // len(layer))
    z = bound + 0.001 + a * np.arange(n_layers)
    pts = np.column_stack([np.tile(layer, (n_layers, 1)), np.repeat(z, len(layer))])[:particles]
    pts += rng.uniform(-0.001, 0.001, pts.shape)
    q = rng.normal(size=(particles, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    radii = scale * rng.uniform(1.0 - coal.radius_spread, 1.0 + coal.radius_spread, particles)

    def new_sim(positions, orientations):
        sim = Simulation(seed=seed, dt_fraction=dt_fraction, rolling_model=coal.rolling_model)
        sim.add_material(_common.coal(youngs_modulus))
        coal.apply(sim)
        if coal.shape == "sphere":
            sim.add_spheres(positions, radii)
        else:
            sim.add_clumps(positions, coal.shape, orientations=orientations, scale=scale)
        sim.add_plane(material="steel")
        return sim

    t0 = time.perf_counter()
    sim = new_sim(pts, q)
    sim.add_cylinder(rc, bounds=(0.0, float(pts[:, 2].max()) + 2 * bound), material="steel")
    t_fill = _settle(sim, particles, 1e-6, 0.3, 4.0)
    if coal.shape == "sphere":
        pos, quat = sim.positions, None
    else:
        pos, quat = sim.clump_positions, sim.clump_orientations
    # the settled column in a fresh simulation whose cylinder rises
    sim2 = new_sim(pos, quat)
    top = float((sim.positions[:, 2] + sim.radii).max())
    sim2.add_cylinder(rc, bounds=(0.0, top + 2 * bound), material="steel", velocity=(0.0, 0.0, lift_speed))
    t_lift = (top + 2 * bound) / lift_speed
    sim2.run(duration=t_lift)
    t_settle = _settle(sim2, particles, 1e-7, 0.5, 4.0)
    return {"positions": sim2.positions, "radii": sim2.radii, "column_height": top, "cylinder_radius": rc,
            "fill_s": t_fill, "lift_s": t_lift, "settle_s": t_settle, "dt": sim2.dt,
            "steps": sim.steps + sim2.steps, "final_ke_per_lump": sim2.kinetic_energy / particles,
            "wall_time_s": time.perf_counter() - t0}


def run_repose(particles: int = DEFAULT_PARTICLES, seeds: int = 3, youngs_modulus: float = DEFAULT_YOUNGS_MODULUS,
               lift_speed: float = 0.1, cylinder_radius: float | None = None, sectors: int = 8,
               dt_fraction: float = 0.2, threads: int = 1, seed: int = 0, out=None,
               coal: CoalModel | str = DEFAULT_COAL, scale: float = SCALE) -> dict:
    """The heap test of ``coal`` (a :class:`dem.coals.CoalModel` or a stored name) for seeds
    ``seed`` … ``seed + seeds − 1``; returns ``{"table", "summary", "heaps"}`` and, with ``out``,
    writes ``repose.csv`` (per seed), ``repose.json`` and ``repose.png``. The summary's
    ``angle_sem_deg`` is the standard error of the mean angle: the seeds' sd over √seeds, or
    for one seed the sectors' sd over √sectors."""
    particles = check_range("particles", particles, 20, 20000, integer=True)
    seeds = check_range("seeds", seeds, 1, 100, integer=True)
    seed = check_range("seed", seed, 0, 2**32 - 1, integer=True)
    coal = load_coal(coal) if isinstance(coal, str) else coal
    scale = check_range("scale", scale, 1e-3, 0.2)
    mat = _common.coal(youngs_modulus)
    lift_speed = check_range("lift_speed", lift_speed, 1e-3, 2.0)
    if cylinder_radius is not None:
        cylinder_radius = check_range("cylinder_radius", cylinder_radius, 0.03, 5.0)
    dt_fraction = check_range("dt_fraction", dt_fraction, 0.005, 0.3)
    sectors = check_range("sectors", sectors, 1, 360, integer=True)
    threads = check_range("threads", threads, 1, numba.config.NUMBA_NUM_THREADS, integer=True)
    t0 = time.perf_counter()
    rows, heaps = [], []
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        for k in range(seeds):
            heaps.append(build_heap(particles, seed + k, mat.youngs_modulus, lift_speed, cylinder_radius,
                                    dt_fraction, coal, scale))
    finally:
        numba.set_num_threads(before)
    for k, h in enumerate(heaps):
        s = seed + k
        m = measure_repose_angle(h["positions"], h["radii"], sectors=sectors, base_layer=2.0 * scale)
        h.update(measure=m, seed=s)
        rows.append({"seed": s, "angle_deg": m["angle_deg"], "sector_std_deg": m["sector_std_deg"],
                     "pooled_angle_deg": m["pooled_angle_deg"], "heap_height_m": m["height"],
                     "column_height_m": h["column_height"], "cylinder_radius_m": h["cylinder_radius"],
                     "fill_s": h["fill_s"], "lift_s": h["lift_s"], "settle_s": h["settle_s"],
                     "final_ke_per_lump_J": h["final_ke_per_lump"], "steps": h["steps"],
                     "wall_time_s": h["wall_time_s"]})
    table = pd.DataFrame(rows)
    ang = table["angle_deg"].to_numpy()
    sd = float(np.nanstd(ang, ddof=1)) if seeds > 1 else 0.0
    sem = sd / math.sqrt(seeds) if seeds > 1 else float(table["sector_std_deg"].iloc[0]) / math.sqrt(sectors)
    summary = {
        "test": "repose (lifted cylinder)", "particles": particles, "coal": coal.name, "shape": coal.shape,
        "scale_m": scale, "radius_spread": coal.radius_spread if coal.shape == "sphere" else 0.0,
        "rolling_model": coal.rolling_model, "coal_coal": dataclasses.asdict(coal.coal_coal),
        "coal_steel": dataclasses.asdict(coal.coal_steel),
        "seeds": [int(s) for s in table["seed"]],
        "angle_deg": float(np.nanmean(ang)), "angle_std_deg": sd, "angle_sem_deg": sem,
        "angles_deg": ang.tolist(), "seed_experiment_deg": SEED_EXPERIMENT_DEG,
        "youngs_modulus_coal_Pa": mat.youngs_modulus, "dt_fraction_of_rayleigh": dt_fraction,
        "dt_s": heaps[0]["dt"], "threads": threads, "lift_speed_m_s": lift_speed, "cylinder_radius_m": heaps[0]["cylinder_radius"],
        "measurement": f"{sectors} sectors, highest sphere per radial bin, line fit between 20% and 80% of the "
                       f"heap height above one particle layer ({2.0 * scale:g} m)",
        "wall_time_s": time.perf_counter() - t0,
    }
    d = out_dir(out)
    if d is not None:
        table.to_csv(d / "repose.csv", index=False, float_format="%.6g")
        write_json(d / "repose.json", summary)
        _plot(d / "repose.png", heaps, summary)
    return {"table": table, "summary": summary, "heaps": heaps}


def _plot(path, heaps, summary) -> None:
    fig = figure(10.0, 4.2)
    ax, bx = fig.subplots(1, 2, width_ratios=(2.2, 1))
    h = heaps[0]
    m = h["measure"]
    pos, rad = h["positions"], h["radii"]
    rho_all = np.hypot(pos[:, 0] - m["centre"][0], pos[:, 1] - m["centre"][1])
    mm = 1e3
    ax.plot(rho_all * mm, (pos[:, 2] + rad) * mm, ".", ms=2, color="0.8", label="all member spheres (tops)")
    u = m["used"]
    ax.plot(m["rho"][~u] * mm, m["top"][~u] * mm, ".", ms=4, color="tab:blue", alpha=0.5,
            label="highest per bin and sector")
    ax.plot(m["rho"][u] * mm, m["top"][u] * mm, "o", ms=3, color="tab:blue", label="… fitted (20–80 % of the height above one lump layer)")
    rr = np.linspace(m["rho"][u].min() * 0.8, m["rho"][u].max() * 1.1, 50)
    ax.plot(rr * mm, (m["pooled_intercept"] + m["pooled_slope"] * rr) * mm, "r-",
            label=f"pooled fit {m['pooled_angle_deg']:.1f}°; sector mean {m['angle_deg']:.1f}°")
    for b in m["band_m"]:
        ax.axhline(b * mm, color="0.5", ls=":", lw=0.8)
    ax.set_xlabel("distance from the heap axis ρ (mm)")
    ax.set_ylabel("height above the plate (mm)")
    ax.set_xlim(0, float(rho_all.max()) * mm * 1.02)
    ax.set_ylim(0, m["height"] * mm * 1.6)
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(f"Heap profile, seed {h['seed']}: {summary['particles']} × {summary['shape']} "
                 f"({summary['coal']}, {summary['rolling_model']} rolling), "
                 f"E = {summary['youngs_modulus_coal_Pa']:.3g} Pa", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    seeds = summary["seeds"]
    bx.bar(range(len(seeds)), summary["angles_deg"], color="tab:blue", width=0.6)
    bx.axhline(summary["angle_deg"], color="tab:blue", lw=1,
               label=f"ours {summary['angle_deg']:.1f}° ± {summary['angle_std_deg']:.1f}°")
    bx.axhline(summary["seed_experiment_deg"], color="k", ls="--", lw=1,
               label=f"source study's experiment {summary['seed_experiment_deg']}°")
    bx.set_xticks(range(len(seeds)), [str(s) for s in seeds])
    bx.set_xlabel("seed")
    bx.set_ylabel("angle of repose (°)")
    bx.set_ylim(0, max(50.0, max(summary["angles_deg"]) + 5))
    bx.legend(fontsize=7, loc="lower right")
    fig.savefig(path, dpi=120)
