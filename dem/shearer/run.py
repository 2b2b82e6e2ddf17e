"""Running the shearer scenario: config → DEM run → metrics → a run directory.

:func:`run_scenario` is the one entry point (the CLI ``drumopt dem run`` and the study
runner's ``dem:shearer`` evaluator call it). One run:

1. resolve the config (preset + overrides, validated before any time is spent);
2. build the scene (drum, ranging arm, conveyor; floor as a plane) with the drum turned
   to a start phase drawn from the seed (uniform over one vane pitch, 2π/Z);
3. the coal wall (:mod:`dem.shearer.coal_wall`): a cached settled packing, minus the
   pocket already cut at t = 0 (the drum starts fully engaged: a cut under way), bonded,
   every particle held until the drum comes near; the gap behind the drum full of loose coal;
4. advance in chunks of ``run.sample_interval``: wake the wall particles the drum is about
   to reach, run, sample the metrics (:mod:`dem.shearer.metrics`) and give each cut
   particle that has left the drum's reach its fate;
5. summarise over the steady window (fate-based loading rate with its interval and
   steadiness test) and write ``summary.json``, ``timeseries.csv``, ``final.png`` (and
   ParaView files with ``vtk``).

Same config + same seed ⇒ the same summary (the kernels do not depend on the thread count).
"""
from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import platform
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..io.atomic import write_json, write_text
from ..version import code_version
from . import coal_wall, metrics
from .config import ConfigError, ShearerConfig, resolve
from .geometry import static_extent_x
from .scene import add_scene_to_simulation, build_scene

__all__ = ["run_scenario", "scenario_config", "N_PACKINGS", "SUMMARY_KEYS"]

N_PACKINGS = 4  # distinct wall packings: a run uses packing (seed mod N_PACKINGS)
# Verlet skin over the smallest radius: a cost knob only (the same summary to the last digit
# at 0.25, the engine's default, 0.5 and 1.0); 0.5 halves the list rebuilds for ~25 % more
# listed pairs: a `paper` pushing cut's first 4 s run 11 % faster than at 0.25, the whole 10 s
# ~6 % (benchmarks/skin.py, docs/performance.md)
SKIN_FACTOR = 0.5
# top-level aliases a study may pass for drum values
_ALIASES = {"barrel_ratio": "drum.barrel_ratio", "helical_angle": "drum.helical_angle"}
SUMMARY_KEYS = ("loading_rate", "loading_rate_interval", "steady", "steady_info", "loading_rate_mass",
                "loading_rate_run", "loading_rate_cumulative", "loading_rate_inflow", "fate", "axial_velocity",
                "zone_mass", "section_loading_rate", "section_share", "filling_rate", "scale", "excavated_mass",
                "n_particles", "dt", "simulated_time", "wall_time_s", "config")


MAX_SEED = 2**63 - 1


def _seed(s: Any) -> int:
    """The run's seed: a whole number in [0, 2**63 - 1] (None is 0), else a ConfigError."""
    if s is None:
        return 0
    if isinstance(s, str):
        try:
            s = int(s.strip())
        except ValueError:
            raise ConfigError(f"seed must be a whole number in [0, {MAX_SEED}], got {s!r}") from None
    ok = isinstance(s, (int, float, np.integer, np.floating)) and not isinstance(s, bool) \
        and math.isfinite(s) and float(s).is_integer() and 0 <= s <= MAX_SEED
    if not ok:
        raise ConfigError(f"seed must be a whole number in [0, {MAX_SEED}], got {s!r}")
    return int(s)


def scenario_config(config: Mapping[str, Any] | ShearerConfig, seed: int | None = None
                    ) -> tuple[ShearerConfig, int, dict[str, Any]]:
    """``(resolved config, seed, overrides as given)`` from a :class:`ShearerConfig` or a dict
    ``{"preset": ..., "seed": ..., "loading_mode": ..., "barrel_ratio": ..., dotted keys or
    nested sections ...}`` (the study runner's form; its ``attempt``, the retry number, is
    read by :func:`run_scenario`, not here)."""
    if isinstance(config, ShearerConfig):
        return config, _seed(seed), {}
    if not isinstance(config, Mapping):
        raise ConfigError(f"config must be a mapping or a ShearerConfig, got {type(config).__name__}")
    flat = dict(config)
    flat.pop("attempt", None)
    preset = flat.pop("preset", "smoke")
    s = flat.pop("seed", seed)
    if seed is not None:
        s = seed
    s = _seed(s)
    mode = flat.pop("loading_mode", None)
    overrides = {}
    for k, v in flat.items():
        overrides[_ALIASES.get(k, k)] = v
    cfg = resolve(str(preset), overrides, loading_mode=mode)
    return cfg, s, {**overrides, **({"loading_mode": mode} if mode else {})}


def _build(cfg: ShearerConfig, seed: int, attempt: int = 0):
    """The Simulation with scene and wall, and the wall's bookkeeping. ``attempt`` > 0 (a retry
    of a failed run) draws another drum start phase, so that a retry is not the same
    deterministic run again; the phase is recorded in the summary."""
    from ..coals import load_coal
    from ..materials import Material
    from ..simulation import Simulation

    rng = np.random.default_rng([seed, 0x5EA] + ([attempt] if attempt else []))
    phase = float(rng.uniform(0.0, 2.0 * math.pi / cfg.drum.n_vanes))
    scene = build_scene(cfg)
    c = cfg.coal
    coal = load_coal(c.model)
    sim = Simulation(gravity=(0.0, 0.0, -9.81), dt_fraction=cfg.run.dt_fraction, rolling_model=coal.rolling_model,
                     seed=seed)
    sim.add_material(Material("coal", density=c.density, youngs_modulus=c.youngs_modulus, poisson_ratio=c.poisson_ratio))
    coal.apply(sim)
    pk = coal_wall.packing(cfg, seed % N_PACKINGS)
    keep = ~coal_wall.pocket_mask(cfg, pk.positions, coal_wall.bounding_radii(cfg, pk.radii))
    _add_coal(sim, cfg, pk.positions[keep], pk.radii[keep],
              None if pk.orientations is None else pk.orientations[keep])
    pinfo = pk.info
    n_bonds = coal_wall.add_bonds(sim, cfg)
    sim.freeze(np.arange(sim.n_particles))
    n_wall = sim.n_particles
    if cfg.conveyor.prefill_gap:
        gpos, grad = coal_wall.gap_fill(cfg, rng)
        if grad.size:
            quat = None
            if c.shape != "sphere":
                q = rng.normal(size=(grad.size, 4))  # random orientations
                quat = q / np.linalg.norm(q, axis=1)[:, None]
            _add_coal(sim, cfg, gpos, grad, quat)
    add_scene_to_simulation(sim, scene, floor="plane", drum_phase=phase)
    # the seam goes on beyond the web depth (a plane at the back of the wall, y = depth) and
    # the roof caps the face three particle diameters above the wall (a plane any lower
    # would trap particles between it and the pick tips)
    lo, hi = cfg.coal_wall_bounds
    sim.add_plane(point=(0.0, hi[1], 0.0), normal=(0.0, -1.0, 0.0), material="coal", name="seam back")
    roof = hi[2] + 6.0 * float(pk.radii[keep].max())
    sim.add_plane(point=(0.0, 0.0, roof), normal=(0.0, 0.0, -1.0), material="steel", name="roof")
    sim.skin = SKIN_FACTOR * float(sim.radii.min())
    info = {"coal": {"model": coal.name, "shape": coal.shape, "rolling_model": coal.rolling_model,
                     "coal_coal": dataclasses.asdict(coal.coal_coal), "coal_steel": dataclasses.asdict(coal.coal_steel),
                     "repose_angle_deg": coal.calibration.get("angle_deg")},
            "drum_start_phase_deg": math.degrees(phase), "attempt": attempt, "packing": {k: v for k, v in pinfo.items() if k != "key"},
            "packing_seed": seed % N_PACKINGS, "n_bonds": n_bonds, "pocket_removed": int((~keep).sum()),
            "n_bodies_wall": int(keep.sum()),
            "n_wall": n_wall, "n_gap_fill": sim.n_particles - n_wall}
    return sim, info


def _add_coal(sim, cfg: ShearerConfig, positions: np.ndarray, radii: np.ndarray, orientations: np.ndarray | None
              ) -> None:
    """Coal bodies of ``cfg.coal.shape``: spheres (``positions``, ``radii`` m), or lumps with
    centres ``positions``, volume-equivalent radii ``radii`` and ``orientations``."""
    if cfg.coal.shape == "sphere":
        sim.add_spheres(positions, radii, material="coal")
    else:
        sim.add_clumps(positions, cfg.coal.shape, material="coal", orientations=orientations, scale=radii)


class _Bodies:
    """The coal as bodies, in per-particle arrays: a sphere is itself, and each member of a lump
    stands for its lump — the lump's centre of mass and velocity, its volume-equivalent radius
    and its intact bonds (all its members'), and a 1/k share of its mass (so masses sum to the
    lump's). The loading metrics read this view, so that every member of a lump has the lump's
    zone and fate and a count of members is k counts of lumps (ratios are the lumps' ratios)."""

    def __init__(self, sim, density: float) -> None:
        self.clump = sim.particle_clumps
        self.member = np.flatnonzero(self.clump >= 0)
        self.owner = self.clump[self.member]
        self.radius = sim.radii
        self.mass = sim.masses
        if self.member.size:
            k = np.bincount(self.owner, minlength=sim.n_clumps)
            self.mass[self.member] = sim.clump_masses[self.owner] / k[self.owner]
            r_eq = (3.0 * sim.clump_masses / (4.0 * math.pi * density)) ** (1.0 / 3.0)
            self.radius[self.member] = r_eq[self.owner]

    def positions(self, sim) -> np.ndarray:
        p = sim.positions
        if self.member.size:
            p[self.member] = sim.clump_positions[self.owner]
        return p

    def velocities(self, sim) -> np.ndarray:
        v = sim.velocities
        if self.member.size:
            v[self.member] = sim.clump_velocities[self.owner]
        return v

    def bonds(self, sim, intact: bool = True) -> np.ndarray:
        b = sim.bonds_per_particle(intact=intact)
        if self.member.size:
            b[self.member] = np.bincount(self.owner, b[self.member], minlength=sim.n_clumps)[self.owner]
        return b


def _park_pitch(sim) -> float:
    """Parking slots' spacing (m): 2.2 × the largest body's bounding radius (a sphere's radius;
    a clump's farthest member surface from its centre)."""
    r = sim.radii
    clump = sim.particle_clumps
    if (clump >= 0).any():
        members = clump >= 0
        lever = np.linalg.norm(sim.positions[members] - sim.clump_positions[clump[members]], axis=1)
        r = np.concatenate([r[~members], lever + r[members]])
    return 2.2 * float(r.max())


def _park(sim, ids: np.ndarray, first: int, x0: float, y0: float, pitch: float, rows: int = 1) -> int:
    """Hold the bodies of particles ``ids`` (spheres, or whole lumps) and park them below the
    floor, out of everyone's way: one body per slot ``first``, ``first + 1``, … of a grid
    ``pitch`` (m, more than a body's diameter) apart, 64 along x from ``x0``, ``rows`` along y
    from ``y0``, then layer under layer down from z = −0.05 m. Returns the slots used."""
    ids = sim.whole_bodies(ids)
    clump = sim.particle_clumps[ids]
    spheres, lumps = ids[clump < 0], np.unique(clump[clump >= 0])
    k = first + np.arange(spheres.size + lumps.size)
    pos = np.stack([x0 + (k % 64) * pitch, y0 + ((k // 64) % rows) * pitch, -0.05 - (k // (64 * rows)) * pitch],
                   axis=1)
    sim.freeze(ids)
    if spheres.size:
        sim.set_positions(pos[:spheres.size], spheres)
    if lumps.size:
        sim.set_clump_positions(pos[spheres.size:], lumps)
    return int(k.size)


class _Crusher:
    """Coal wedged between a pick and a fixed wall (floor, back of the seam) or the held
    (not yet woken) wall is crushed in reality; a kinematic drum would drive such a particle
    ever deeper, and the run would stop on the overlap check. A particle that fails that check
    (only the overlap, not its speed or the domain) *while touching a wall or a held particle*,
    or as a kinematic jam in a force chain of free particles (its overlap is far beyond what an
    impact at its approach speed could make: :meth:`dem.Simulation.overlap_diagnosis`), is taken
    out as crushed fines: frozen and parked below the floor, its bonds dropped, its mass
    reported as ``crushed_mass`` and each event in ``events`` (what it touched:
    :meth:`dem.Simulation.overlap_diagnosis`). A particle that leaves the domain (10 m beyond
    the scene) at a finite speed below the speed limit has been thrown off the scene: it is
    parked the same way and gets the fate *other* (``escaped``). Any other instability, or more
    than ``limit`` particles taken out (``run.crush_limit`` of the scene's particles, 1 % by default,
    at least 20), still stops the run. A lump is taken out whole when any of its members is.
    """

    def __init__(self, sim, cfg: ShearerConfig, limit: int, pitch: float | None = None) -> None:
        self.ids: list[int] = []
        self.escaped: list[int] = []  # left the domain (thrown far off the scene): fate "other"
        self.events: list[dict[str, Any]] = []
        self.limit = limit
        self.slots = 0
        self.pitch = _park_pitch(sim) if pitch is None else pitch
        self.x0 = cfg.coal_wall_bounds[0][0]
        self.y = 0.5 * cfg.coal_wall.depth

    def advance(self, sim, target_steps: int) -> None:
        from ..simulation import SimulationError

        while sim.steps < target_steps:
            try:
                sim.run(steps=target_steps - sim.steps)
            except SimulationError:
                bad = np.flatnonzero(~(sim.danger <= 1.0))
                pos, vel = sim.positions[bad], sim.velocities[bad]
                lim = sim.stability_limits
                body = sim.whole_bodies(bad)  # a lump is taken out whole
                ok = (bad.size > 0 and np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))
                      and np.all(np.linalg.norm(vel, axis=1) <= lim["max_speed"])
                      and len(self.ids) + body.size <= self.limit)
                if not ok:
                    raise
                lo, hi = lim["domain"]
                outside = np.any((pos < lo) | (pos > hi), axis=1)
                squeezed = bad[~outside]
                danger = sim.danger
                found = [sim.overlap_diagnosis(int(i), float(danger[i] * lim["overlap_limit"])) for i in squeezed]
                if not all(g["walls"] or g["held"] or g["kind"] == "jam" for g in found):
                    raise
                self.events.extend(dict(g, time=sim.time) for g in found)
                self.escaped.extend(int(i) for i in sim.whole_bodies(bad[outside]))
                self.slots += _park(sim, body, self.slots, self.x0, self.y, self.pitch)
                self.ids.extend(int(i) for i in body)

    @property
    def mask(self) -> np.ndarray:
        """Every particle taken out of the run (crushed or escaped), by index."""
        return np.asarray(self.ids, dtype=np.int64)

    @property
    def crushed(self) -> np.ndarray:
        """The crushed particles, by index."""
        esc = set(self.escaped)
        return np.asarray([i for i in self.ids if i not in esc], dtype=np.int64)


_EVENT_FIELDS = ("time", "particle", "overlap", "speed", "approach_speed", "impact_overlap", "step_overlap")


def _crush_report(crusher: _Crusher) -> dict[str, Any]:
    """How many particles were crushed against what (walls by name, held particles, or in a
    force chain of free particles only), of which kind (:meth:`dem.Simulation.overlap_diagnosis`:
    ``jam`` — driven slowly in, beyond what an impact explains — or ``impact``), and each event
    (time s, particle, overlap/radius, speed and approach speed m/s, the impact's and one step's
    overlap/radius, kind, walls, touching held / bonded / free neighbours)."""
    ev = crusher.events
    walls: dict[str, int] = {}
    for g in ev:
        for w in g["walls"]:
            walls[w] = walls.get(w, 0) + 1
    events = [{**{k: float(f"{g[k]:.4g}") if k != "particle" else int(g[k]) for k in _EVENT_FIELDS},
               "kind": g["kind"], "walls": list(g["walls"]), "held": int(g["held"]), "bonded": int(g["bonded"]),
               "free": int(g["free"])} for g in ev]
    return {"n": len(ev), "against_held": sum(1 for g in ev if g["held"]),
            "in_free_chains": sum(1 for g in ev if not g["held"] and not g["walls"]), "against_walls": walls,
            "kinds": {k: sum(1 for g in ev if g["kind"] == k) for k in ("jam", "impact")},
            "limit": crusher.limit, "first_time": min((g["time"] for g in ev), default=None),
            "escaped": len(crusher.escaped), "events": events}


class _Chain:
    """The conveyor's chain carries the coal in its groove off the scene. The pan and the
    sidewalls are static, so without it the loaded coal piles up under the drum's face end (at
    full scale over the near sidewall and up to the ranging arm within 10 s), which no face
    conveyor lets happen. With ``conveyor.carries_away`` every particle whose centre lies in the
    groove (between the sidewalls' inner faces, below the near sidewall's top) at a sample is
    taken out of the run — frozen and parked below the floor under the conveyor — and stays
    classified in the conveyor zone, so the loading metrics count it as loaded. Coal flying over
    the groove higher up is left alone until it comes down into it. The groove is thus clear at
    every sample: the idealisation of a chain that clears it faster than the drum fills it
    (a real face conveyor also carries coal from upstream past the drum)."""

    def __init__(self, sim, cfg: ShearerConfig, zones: metrics.Zones, pitch: float | None = None) -> None:
        self.enabled = bool(cfg.conveyor.carries_away)
        self.ids: list[int] = []
        self.slots = 0
        self.y = zones.conveyor_y
        self.top = cfg.conveyor.sidewall_height
        self.pitch = _park_pitch(sim) if pitch is None else pitch
        self.x0 = cfg.coal_wall_bounds[0][0]

    def advance(self, sim, bodies: _Bodies, exclude: np.ndarray) -> None:
        """Take out the free bodies whose centres are in the groove (not those of ``exclude``)."""
        if not self.enabled:
            return
        pos = bodies.positions(sim)
        inside = (pos[:, 1] >= self.y[0]) & (pos[:, 1] <= self.y[1]) & (pos[:, 2] < self.top) & ~sim.frozen
        inside[exclude] = False
        new = np.flatnonzero(inside)
        if new.size == 0:
            return
        new = sim.whole_bodies(new)
        self.slots += _park(sim, new, self.slots, self.x0, self.y[0] + self.pitch, self.pitch, rows=8)
        self.ids.extend(int(i) for i in new)

    @property
    def mask(self) -> np.ndarray:
        """The particles carried away, by index."""
        return np.asarray(self.ids, dtype=np.int64)


class _Fates:
    """Each particle's fate (:func:`dem.shearer.metrics.update_fates`) and the sample time it was
    given, s; crushed particles get CRUSHED at the sample after their crushing. Only the wall's
    particles (the first ``n_wall``) are tracked: the gap's loose fill is not cut coal."""

    def __init__(self, cfg: ShearerConfig, n: int, n_wall: int, reach_margin: float) -> None:
        self.n_wall = n_wall
        self.wall = np.arange(n) < n_wall
        self.fate = np.full(n, metrics.FATE_NONE, dtype=np.int8)
        self.time = np.full(n, np.nan)
        self.margin = reach_margin
        self.rest_speed = cfg.metrics.rest_speed

    def update(self, sim, bodies: _Bodies, cfg: ShearerConfig, codes: np.ndarray, exc: np.ndarray,
               crusher: _Crusher) -> None:
        t = sim.time
        crushed = crusher.crushed
        crushed = crushed[crushed < self.n_wall]
        new = crushed[self.fate[crushed] != metrics.CRUSHED]
        self.time[new[self.fate[new] == metrics.FATE_NONE]] = t
        self.fate[new] = metrics.CRUSHED
        esc = np.asarray(crusher.escaped, dtype=np.int64)
        esc = esc[(esc < self.n_wall)]
        esc = esc[self.fate[esc] == metrics.FATE_NONE]
        self.fate[esc], self.time[esc] = metrics.OTHER, t
        pos = bodies.positions(sim)
        speed = np.linalg.norm(bodies.velocities(sim), axis=1)
        reach = metrics.within_reach(cfg, pos, t, self.margin)
        metrics.update_fates(self.fate, self.time, codes, reach, speed, t, exc, self.rest_speed)


def _sample(sim, bodies: _Bodies, cfg: ShearerConfig, zones: metrics.Zones, origin: np.ndarray, bonds0: np.ndarray,
            wall_s: float, crusher: _Crusher, fates: _Fates, chain: _Chain
            ) -> tuple[dict[str, float], np.ndarray, np.ndarray]:
    t = sim.time
    pos, vel, rad, mass = bodies.positions(sim), bodies.velocities(sim), bodies.radius, bodies.mass
    exc = metrics.excavated(origin, pos, rad, bodies.bonds(sim), bonds0)
    exc[crusher.mask] = False
    crushed = crusher.crushed
    exc[fates.n_wall:] = False  # the gap's loose fill is not excavated coal
    codes = metrics.classify(zones, pos, t)
    codes[chain.mask] = metrics.CONVEYOR  # carried off by the chain: loaded
    fates.update(sim, bodies, cfg, codes, exc, crusher)
    cut = metrics.in_swept_envelope(cfg, origin, t, rad)
    fated = cut & (fates.fate != metrics.FATE_NONE)
    zm = metrics.zone_masses(codes, mass, exc)
    fill = metrics.filling_rate(pos, t, cfg, mass)
    row = {"time": t, "excavated_mass": float(mass[exc].sum()), "n_excavated": int(exc.sum()),
           **{f"mass_{k}": v for k, v in zm.items()},
           "loading_rate_cumulative": metrics.loading_rate(codes, mass, exc),
           "n_cut": int((cut & (exc | (fates.fate != metrics.FATE_NONE))).sum()), "n_fated": int(fated.sum()),
           "n_fated_conveyor": int((fated & (fates.fate == metrics.CONVEYOR)).sum()),
           "axial_velocity": metrics.axial_velocity(pos, vel, t, cfg),
           **{f"filling_{k}": v for k, v in fill.items()},
           "n_active": int((~sim.frozen).sum()), "n_bonds": sim.n_bonds, "n_crushed": int(crushed.size),
           "crushed_mass": float(mass[crushed].sum()), "n_escaped": len(crusher.escaped),
           "n_carried_away": len(chain.ids), "wall_time_s": wall_s}
    return row, exc, codes


def run_scenario(config: Mapping[str, Any] | ShearerConfig, *, seed: int | None = None,
                 attempt: int | None = None, out: str | os.PathLike | None = None, progress: bool = False,
                 vtk: bool = False, vtk_every: int = 5) -> dict[str, Any]:
    """Run the shearer scenario of ``config`` (see :func:`scenario_config`) and return its summary.

    With ``out`` the run directory gets ``summary.json``, ``timeseries.csv``, ``final.png``
    and, with ``vtk``, ParaView files every ``vtk_every`` samples. ``progress`` shows a bar
    (simulated time, particles excavated, current loading rate, ETA). ``attempt`` (or the
    config's ``attempt`` key: the study runner's retry number) > 0 draws another drum start
    phase, recorded in the summary, so that a retry does not repeat a deterministic failure.
    Raises
    :class:`~dem.shearer.config.ConfigError` on bad config before any time is spent and
    :class:`dem.simulation.SimulationError` when the run becomes unstable (the timeseries so
    far is written first).
    """
    t_start = time.perf_counter()
    if attempt is None:
        attempt = config.get("attempt", 0) if isinstance(config, Mapping) else 0
    try:
        attempt = int(attempt or 0)
    except (TypeError, ValueError):
        raise ConfigError(f"attempt must be a non-negative integer, got {attempt!r}") from None
    if attempt < 0:
        raise ConfigError(f"attempt must be a non-negative integer, got {attempt}")
    cfg, seed, overrides = scenario_config(config, seed)
    out_dir = Path(out) if out is not None else None
    sim, build_info = _build(cfg, seed, attempt)
    zones = metrics.Zones.from_config(cfg)
    bodies = _Bodies(sim, cfg.coal.density)
    origin = bodies.positions(sim)
    bonds0 = bodies.bonds(sim, intact=False)
    r_max = float(bodies.radius.max())
    pitch = _park_pitch(sim)  # parking slots: one body each
    margin = cfg.run.activation_margin * 2.0 * r_max
    interval = cfg.run.sample_interval
    n_samples = max(1, int(round(cfg.run.duration / interval)))
    rows: list[dict[str, float]] = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=round(n_samples * interval, 6), unit="s sim", desc=f"{cfg.preset} {cfg.loading_mode}",
                   bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s [{elapsed}<{remaining}{postfix}]")
    t_build = time.perf_counter() - t_start
    t_run0 = time.perf_counter()
    startup_s = None
    error = None
    crusher = _Crusher(sim, cfg, limit=max(20, math.floor(cfg.run.crush_limit * sim.n_particles + 1e-9)), pitch=pitch)
    fates = _Fates(cfg, sim.n_particles, build_info["n_wall"], reach_margin=2.0 * r_max)
    chain = _Chain(sim, cfg, zones, pitch)
    try:
        row, exc, codes = _sample(sim, bodies, cfg, zones, origin, bonds0, 0.0, crusher, fates, chain)
        rows.append(row)
        for k in range(n_samples):
            t_next = (k + 1) * interval
            frozen = sim.frozen
            near = coal_wall.wake(cfg, origin, t_next, margin) & frozen
            near[crusher.mask] = False  # crushed fines stay parked
            near[chain.mask] = False  # so does the coal the chain carried away
            if near.any():
                sim.unfreeze(np.flatnonzero(near))
            t0 = time.perf_counter()
            crusher.advance(sim, max(sim.steps + 1, int(round(t_next / sim.dt))))
            if startup_s is None:
                startup_s = time.perf_counter() - t0  # includes the one-off compilation
            row, exc, codes = _sample(sim, bodies, cfg, zones, origin, bonds0, time.perf_counter() - t_run0,
                                      crusher, fates, chain)
            chain.advance(sim, bodies, crusher.mask)
            rows.append(row)
            if vtk and out_dir is not None and (k + 1) % vtk_every == 0:
                _write_vtk(sim, out_dir, exc, codes, origin, cfg)
            if bar is not None:
                bar.n = min(round(t_next, 9), bar.total)  # not += interval: the float sum overshoots
                bar.set_postfix_str(f"cut {row['n_cut']}, loaded {row['n_fated_conveyor']}/{row['n_fated']}")
    except Exception as exc_:
        error = exc_
        raise
    finally:
        if bar is not None:
            bar.close()
        if out_dir is not None and rows:
            out_dir.mkdir(parents=True, exist_ok=True)
            _write_csv(out_dir / "timeseries.csv", rows)
            if error is not None:
                _write_json(out_dir / "error.json", {"error": f"{type(error).__name__}: {error}",
                                                     "time": sim.time, "seed": seed})
                try:  # what was measured up to the stop, marked as such
                    part = _summary(cfg, seed, overrides, sim, bodies, rows, exc, codes, origin, build_info, fates,
                                    {"wall_time_s": time.perf_counter() - t_start, "build_s": t_build,
                                     "first_chunk_s": startup_s or 0.0, "run_s": time.perf_counter() - t_run0})
                    part.update(status="stopped", error=f"{type(error).__name__}: {error}",
                                crush_events=_crush_report(crusher))
                    _write_json(out_dir / "summary.json", part)
                except Exception:  # noqa: BLE001 - never mask the run's own error
                    pass
    wall = time.perf_counter() - t_start
    summary = _summary(cfg, seed, overrides, sim, bodies, rows, exc, codes, origin, build_info, fates,
                       {"wall_time_s": wall, "build_s": t_build, "first_chunk_s": startup_s or 0.0,
                        "run_s": time.perf_counter() - t_run0})
    summary.update(status="finished", crush_events=_crush_report(crusher))
    if out_dir is not None:
        _write_json(out_dir / "summary.json", summary)
        _render(sim, cfg, exc, codes, out_dir / "final.png")
        if vtk:
            _write_vtk(sim, out_dir, exc, codes, origin, cfg)
    return summary


def _summary(cfg, seed, overrides, sim, bodies, rows, exc, codes, origin, build_info, fates, timing
             ) -> dict[str, Any]:
    from .config import PRESET_SCOPE

    mass = bodies.mass
    times = np.array([r["time"] for r in rows])
    interval = cfg.run.sample_interval
    scale = metrics.scale_numbers(cfg)
    end = min(cfg.metrics.steady_window_end, sim.time)
    fate, ftime = fates.fate, fates.time
    counted = (metrics.in_swept_envelope(cfg, origin, sim.time, bodies.radius) | (fate == metrics.CRUSHED)) & fates.wall
    rate_args = (end, scale["vane_passage_s"], interval)
    st = metrics.steady_fate_rate(fate, ftime, counted, None, cfg.metrics.steady_window_start, *rate_args)
    window = tuple(st["window"])
    st_mass = metrics.steady_fate_rate(fate, ftime, counted, mass, cfg.metrics.steady_window_start, *rate_args)
    in_window = counted & (ftime > window[0] + 0.5 * interval) & (ftime <= window[1] + 0.5 * interval)
    run_all = metrics.fate_totals(fate, counted)
    n_run = sum(v for k, v in run_all.items() if k != "none")
    inflow, _ = metrics.inflow_loading_rate(times, np.array([r["mass_conveyor"] for r in rows]),
                                            np.array([r["excavated_mass"] for r in rows]), window)
    av = metrics.time_average(times, np.array([r["axial_velocity"] for r in rows]), window)
    fill = {h: metrics.time_average(times, np.array([r[f"filling_{h}"] for r in rows]), window)
            for h in ("input", "conveying", "front", "rear")}
    sec_rate, sec_share = metrics.section_share(origin[:, 1], fate, in_window, None, cfg.coal_wall.depth,
                                                cfg.zones.n_sections)
    unfated = counted & (fate == metrics.FATE_NONE)
    reach = metrics.within_reach(cfg, bodies.positions(sim), sim.time, fates.margin)
    loosened = exc & ~counted
    ver = code_version()
    last = rows[-1]

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        return None if isinstance(x, float) and not math.isfinite(x) else x

    def both(sel):
        return {"count": metrics.fate_totals(fate, sel), "mass": metrics.fate_totals(fate, sel, mass)}

    return clean({
        "preset": cfg.preset, "loading_mode": cfg.loading_mode, "barrel_ratio": cfg.drum.barrel_ratio,
        "helical_angle": cfg.drum.helical_angle, "seed": seed, "overrides": overrides,
        "loading_rate": st["value"], "loading_rate_interval": st["interval"], "steady": bool(st["steady"]),
        "steady_info": {k: v for k, v in st.items() if k not in ("value", "interval", "steady")},
        "loading_rate_mass": st_mass["value"], "loading_rate_mass_interval": st_mass["interval"],
        "loading_rate_run": 100.0 * run_all["conveyor"] / n_run if n_run > 0 else math.nan,
        "loading_rate_cumulative": last["loading_rate_cumulative"],
        "loading_rate_inflow": inflow,
        "fate": {"run": both(counted), "window": both(in_window),
                 "n_cut": int(counted.sum()), "n_cut_removed": int((counted & (exc | (fate != metrics.FATE_NONE))).sum()),
                 "in_reach_at_end": {"count": int((unfated & reach).sum()), "mass": float(mass[unfated & reach].sum())},
                 "unsettled_at_end": {"count": int((unfated & ~reach).sum()),
                                      "mass": float(mass[unfated & ~reach].sum())},
                 "loosened": {"count": int(loosened.sum()), "mass": float(mass[loosened].sum()),
                              "conveyor_count": int((loosened & (fate == metrics.CONVEYOR)).sum())}},
        "axial_velocity": av,
        "zone_mass": {k: last[f"mass_{k}"] for k in metrics.ZONE_NAMES},
        "section_loading_rate": sec_rate, "section_share": sec_share,
        "filling_rate": fill, "bulk_density": cfg.bulk_density,
        "scale": {**scale, "scope": PRESET_SCOPE.get(cfg.preset, "")},
        "excavated_mass": last["excavated_mass"], "n_excavated": last["n_excavated"],
        "crushed_mass": last["crushed_mass"], "n_crushed": last["n_crushed"], "n_escaped": last["n_escaped"],
        "n_carried_away": last["n_carried_away"],
        "n_particles": sim.n_particles, "n_bonds_initial": build_info["n_bonds"], "n_bonds_intact": sim.n_bonds,
        "dt": sim.dt, "rayleigh_time": sim.rayleigh_time, "bond_time_step": sim.bond_time_step,
        "youngs_modulus": cfg.coal.youngs_modulus, "steps": sim.steps,
        "simulated_time": sim.time, **timing,
        "build": build_info,
        "config": cfg.to_dict(),
        "versions": {"drumopt": ver, "numpy": np.__version__, "python": platform.python_version()},
    })


def _write_json(path: Path, data: dict) -> None:
    write_json(path, data, default=float)


def _write_csv(path: Path, rows: list[dict[str, float]]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    write_text(path, buf.getvalue())


def _write_vtk(sim, out_dir: Path, exc, codes, origin, cfg) -> None:
    n = cfg.zones.n_sections
    section = np.clip(np.floor(origin[:, 1] / (cfg.coal_wall.depth / n)), 0, n - 1)
    sim.write_vtk(out_dir / "vtk", fields={"excavated": exc.astype(float), "zone": codes.astype(float),
                                           "origin_section": section})


_ZONE_COLOURS = {metrics.CONVEYOR: "tab:green", metrics.GAP: "tab:orange", metrics.DRUM_TRACK: "tab:red",
                 metrics.OTHER: "tab:blue"}


def _render(sim, cfg: ShearerConfig, exc: np.ndarray, codes: np.ndarray, path: Path) -> None:
    """Side (x–z) and top (x–y) views of the final state: excavated particles by zone, the
    intact wall grey, the drum's cutting circle and the conveyor's sidewalls outlined."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos = sim.positions
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    c = metrics.drum_center_at(cfg, sim.time)
    for ax, (a, b), name in ((axes[0], (0, 2), "side (x–z)"), (axes[1], (0, 1), "top (x–y)")):
        ax.scatter(pos[~exc, a], pos[~exc, b], s=2, c="0.75", label="wall (not excavated)")
        for code, col in _ZONE_COLOURS.items():
            m = exc & (codes == code)
            ax.scatter(pos[m, a], pos[m, b], s=4, c=col, label=f"{metrics.ZONE_NAMES[code]} ({int(m.sum())})")
        if b == 2:
            ax.add_patch(plt.Circle((c[0], c[2]), cfg.cutting_radius, fill=False, ls="--", color="k"))
            ax.add_patch(plt.Circle((c[0], c[2]), 0.5 * cfg.drum.barrel_diameter, fill=False, color="k"))
        else:
            for y in (-cfg.conveyor.gap, -cfg.conveyor.gap - cfg.conveyor.width, 0.0, cfg.drum.width):
                ax.axhline(y, color="k", lw=0.6)
        # the scene's extent (a few far-flung particles must not shrink the picture)
        x0, x1 = static_extent_x(cfg)
        ax.set_xlim(x0, x1)
        if b == 2:
            ax.set_ylim(-0.02, cfg.coal_wall.height + 0.05)
        else:
            ax.set_ylim(-cfg.conveyor.gap - cfg.conveyor.width - 0.05, cfg.coal_wall.depth + 0.05)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)" if b == 2 else "y (m)")
        ax.set_title(name)
    axes[1].legend(loc="upper left", fontsize=7, markerscale=3, bbox_to_anchor=(1.0, 1.0))
    fig.suptitle(f"{cfg.preset}, {cfg.loading_mode}, Dg/Dy = {cfg.drum.barrel_ratio:g}, "
                 f"α = {cfg.drum.helical_angle:g}°, t = {sim.time:.3g} s")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
