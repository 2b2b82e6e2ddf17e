"""The :class:`Simulation`: a state (particles, walls, contact histories) plus the
pieces that act on it (contact law, rolling style, walls, integrator). Thin Python
orchestration over the numba kernels of :mod:`dem.engine`."""
from __future__ import annotations

import math
import numbers
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np

from . import engine
from . import neighbour
from . import stability
from .clumps import DEFAULT_SCALE, place_clumps, quat_mul, quat_to_matrix, resolve_shape
from .contact import ROLLING_MODELS
from .geometry.mesh import MeshTopology
from .materials import Interaction, Material, MaterialTable, rayleigh_time
from . import bonds as bondlib
from .state import (Bonds, ClumpArrays, ParticleArrays, append_clumps, append_particles, empty_bonds, empty_clumps,
                    empty_pair_list, empty_particles, empty_wall_slots, grow_wall_slots)
from .walls import Cylinder, Mesh, Motion, Plane, kernel_ids, pack_walls, unit3, vec3
from .walls import mesh as mesh_style


SMALL_SYSTEM = neighbour.MIN_PARALLEL_FREE  # free particles below which a run uses one thread (2000)


class SimulationError(RuntimeError):
    """A run became unstable; the message names the likely cause and the knob to turn."""


def _array(value, shape_tail: tuple[int, ...], n: int | None, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if n is not None and a.ndim == len(shape_tail) and a.shape == shape_tail and n != 1:
        a = np.broadcast_to(a, (n, *shape_tail))
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail or (n is not None and a.shape[0] != n):
        want = f"({n if n is not None else 'n'}{''.join(', ' + str(s) for s in shape_tail)})"
        raise ValueError(f"{name} must have shape {want} (got {a.shape})")
    bad = ~np.isfinite(a)
    if bad.any():
        idx = int(np.argwhere(bad)[0][0])
        raise ValueError(f"{name} contains NaN or infinite values (first at row {idx})")
    return np.ascontiguousarray(a)


def _is_real(x) -> bool:
    """A real number (a bool is not one)."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _checked_skin(value) -> float:
    """The Verlet skin ``value`` as a float (m), or a clear error: it must be real, finite, > 0."""
    if not (_is_real(value) and math.isfinite(value) and value > 0):
        raise ValueError(f"skin must be a positive length in m (got {value!r})")
    return float(value)


def _is_count(x) -> bool:
    """A non-negative whole number (int, or a float with no fraction; a bool is not one)."""
    return _is_real(x) and math.isfinite(x) and x >= 0 and float(x).is_integer()


def _rows(value, n=1):
    """A 1-d value as ``n`` equal rows (one vector for all clumps)."""
    a = np.asarray(value, dtype=np.float64)
    return np.broadcast_to(a, (n, a.shape[0])) if a.ndim == 1 else a


class Simulation:
    """A DEM simulation of spheres, rigid multi-sphere clumps and rigid walls (SI units throughout).

    Particles are spheres: free ones (:meth:`add_spheres`) and the member spheres of clumps
    (:meth:`add_clumps`); the per-particle properties (``positions``, ``velocities``, …)
    cover both, members included, and the ``clump_*`` properties describe the clumps.

    Parameters: ``gravity`` (m/s²); ``dt`` (s) or ``None`` for ``dt_fraction`` × the
    Rayleigh time of the smallest particle; ``rolling_model`` one of ``"epsd2"``
    (default), ``"cdt"``, ``"edem"`` (EDEM's standard rolling friction), ``"none"``
    (:mod:`dem.contact`, ``docs/rolling.md``); ``skin`` Verlet skin (m, default ¼ of the smallest
    radius); ``overlap_limit`` the overlap/radius at which a run is stopped as unstable;
    ``seed`` for anything random the simulation does. A run is stopped as unstable, checked
    every step, when a particle overlaps beyond ``overlap_limit``, moves faster than
    ``max_speed`` (m/s; default 10 × the fastest speed the set-up can explain: initial
    particle speeds, wall surface speeds, free fall over the system size, at least 1 m/s), or
    leaves ``domain`` ((lo, hi) corners, m; default the initial extent of particles and
    meshes grown by ten times its size).
    """

    def __init__(self, gravity=(0.0, 0.0, -9.81), dt: float | None = None, dt_fraction: float = 0.2,
                 rolling_model: str = "epsd2", seed: int = 0, skin: float | None = None,
                 overlap_limit: float = 0.3, max_speed: float | None = None, domain=None) -> None:
        self.gravity = vec3(gravity, "gravity")
        if dt is not None and not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive time step in s (got {dt!r})")
        if not (0.0 < dt_fraction <= 1.0):
            raise ValueError(f"dt_fraction must lie in (0, 1] (got {dt_fraction!r})")
        if rolling_model not in ROLLING_MODELS:
            raise ValueError(f"rolling_model must be one of {sorted(ROLLING_MODELS)} (got {rolling_model!r})")
        if not (0.0 < overlap_limit < 1.0):
            raise ValueError(f"overlap_limit must lie in (0, 1) (got {overlap_limit!r})")
        self._dt_user = dt
        self.dt_fraction = float(dt_fraction)
        self.rolling_model = rolling_model
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self._skin_user = None if skin is None else _checked_skin(skin)
        self.overlap_limit = float(overlap_limit)
        if max_speed is not None and not (math.isfinite(max_speed) and max_speed > 0):
            raise ValueError(f"max_speed must be a positive speed in m/s (got {max_speed!r})")
        self._max_speed_user = max_speed
        if domain is not None:
            lo, hi = vec3(domain[0], "domain[0]"), vec3(domain[1], "domain[1]")
            if not np.all(lo < hi):
                raise ValueError(f"domain must be (lo, hi) with lo < hi in every axis (got {domain!r})")
            domain = (lo, hi)
        self._domain_user = domain
        self._limits: np.ndarray | None = None
        self.materials = MaterialTable()
        self.walls: list[Plane | Cylinder | Mesh] = []
        self._p: ParticleArrays = empty_particles()
        self._c: ClumpArrays = empty_clumps()
        self._pl = empty_pair_list()
        self._act = None  # ActiveSet of the current frozen flags, made with the pair list
        self._bonds: Bonds = empty_bonds(0)
        self._bond_dt: float | None = None  # time-step limit of the bonds (s)
        self._slots = (empty_wall_slots(0, engine.MAX_WALL_CONTACTS), empty_wall_slots(0, engine.MAX_WALL_CONTACTS))
        self._wall_arrays = None
        self._table = None
        self._dt: float | None = None
        self._time = 0.0
        self._steps = 0
        self._need_forces = True
        self._need_rebuild = True
        # per output directory: [(time s, [(file, part)])], so each directory's series.pvd
        # lists its own frames
        self._vtk_frames: dict[str, list[tuple[float, list[tuple[str, int]]]]] = {}
        self.n_rebuilds = 0  # neighbour-list rebuilds so far (diagnostic)

    # ------------------------------------------------------------------ set-up
    def add_material(self, material: Material) -> None:
        """Register a material (replacing one of the same name)."""
        self.materials.add(material)
        self._invalidate()

    def set_interaction(self, a: str, b: str, interaction: Interaction) -> None:
        """Set the pair coefficients between materials ``a`` and ``b``."""
        self.materials.set_interaction(a, b, interaction)
        self._invalidate()

    def add_spheres(self, positions, radii, material: str = "coal", velocities=None,
                    angular_velocities=None) -> np.ndarray:
        """Add spheres at ``positions`` (n,3 m) with ``radii`` (n or scalar, m); returns their ids."""
        pos = _array(positions, (3,), None, "positions")
        n = pos.shape[0]
        rad = np.asarray(radii, dtype=np.float64)
        rad = np.broadcast_to(rad, (n,)).copy() if rad.ndim == 0 else rad
        if rad.shape != (n,):
            raise ValueError(f"radii must be a scalar or have shape ({n},) (got {rad.shape})")
        if not np.all(np.isfinite(rad)) or np.any(rad <= 0):
            bad = int(np.flatnonzero(~(np.isfinite(rad) & (rad > 0)))[0])
            raise ValueError(f"radii must be positive and finite in m (sphere {bad}: {rad[bad]!r})")
        mat = self.materials[material]
        vel = np.zeros((n, 3)) if velocities is None else _array(velocities, (3,), n, "velocities")
        omg = np.zeros((n, 3)) if angular_velocities is None else _array(angular_velocities, (3,), n,
                                                                            "angular_velocities")
        mass = mat.density * 4.0 / 3.0 * np.pi * rad**3
        inertia = 0.4 * mass * rad**2
        return self._append_particles(pos, vel, omg, rad, mass, 1.0 / inertia, material, np.full(n, -1, np.int64))

    def _append_particles(self, pos, vel, omg, rad, mass, inv_inertia, material, clump) -> np.ndarray:
        n = pos.shape[0]
        first = self.n_particles
        self._p = append_particles(self._p, pos, vel, omg, rad, mass, inv_inertia,
                                   np.full(n, self.materials.index(material), np.int64), clump)
        self._slots = tuple(grow_wall_slots(s, n, engine.MAX_WALL_CONTACTS) for s in self._slots)
        bp = self._bonds.ptr
        self._bonds = self._bonds._replace(ptr=np.concatenate([bp, np.full(n, bp[-1], np.int64)]))
        self._invalidate()
        return np.arange(first, first + n)

    def add_clumps(self, positions, shape="pyramid", material: str = "coal", orientations=None, scale=None,
                   velocities=None, angular_velocities=None) -> np.ndarray:
        """Add rigid multi-sphere clumps; returns their clump ids (0, 1, … in order of addition).

        ``positions`` (n,3 m): the clumps' centres of mass. ``shape``: one of
        ``dem.clumps.SHAPES`` (``"sphere"``, ``"pyramid"``, ``"straight"``, ``"square"``; see
        :mod:`dem.clumps`) or a list of ``(offset (3,) m, radius m)`` member spheres (re-centred
        on their centre of mass). ``scale`` (m, scalar or (n,)): the volume-equivalent radius of
        each clump; default 15 mm for a named shape, and a user shape as given. ``orientations``
        (n,4 or 4,): unit quaternions (w, x, y, z) turning the shape frame into the world
        (normalised here; default identity). ``velocities`` (m/s) of the centres and world
        ``angular_velocities`` (rad/s), (n,3) or (3,).

        The member spheres become particles (ids after the existing ones, each clump's
        contiguous) that touch walls and other particles but never each other. Mass and
        inertia are those of the union of the members (overlaps counted once; accuracy in
        :mod:`dem.clumps`). A member's ``masses`` entry is its clump's mass (the contact law's
        effective mass, as in EDEM/LIGGGHTS); gravity acts once on each clump.
        """
        sh, named = resolve_shape(shape)
        pos = _array(_rows(positions), (3,), None, "positions")
        n = pos.shape[0]
        if scale is None:
            scale = DEFAULT_SCALE if named else sh.r_eq
        sc = np.asarray(scale, dtype=np.float64)
        sc = np.broadcast_to(sc, (n,)).copy() if sc.ndim == 0 else sc
        if sc.shape != (n,) or not np.all(np.isfinite(sc)) or np.any(sc <= 0):
            raise ValueError(f"scale must be a positive, finite volume-equivalent radius in m, a scalar or one per "
                             f"clump ({n},) (got {scale!r})")
        if orientations is None:
            quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        else:
            try:
                quat = _array(_rows(orientations, n), (4,), n, "orientations")
            except ValueError as e:
                raise ValueError(f"{e}: orientations are unit quaternions (w, x, y, z), one per clump or one "
                                 f"for all") from None
            norm = np.linalg.norm(quat, axis=1)
            if np.any(norm < 1e-12):
                raise ValueError(f"orientations must be unit quaternions (w, x, y, z); clump "
                                 f"{int(np.argmin(norm))} has norm 0")
            quat = quat / norm[:, None]
        vel = np.zeros((n, 3)) if velocities is None else _array(_rows(velocities, n), (3,), n, "velocities")
        omg = (np.zeros((n, 3)) if angular_velocities is None
               else _array(_rows(angular_velocities, n), (3,), n, "angular_velocities"))
        c0, k = self.n_clumps, sh.radii.shape[0]
        members, clumps = place_clumps(sh, pos, quat, vel, omg, sc, self.materials[material].density,
                                       self.n_particles)
        self._append_particles(members["pos"], members["vel"], members["omega"], members["radius"],
                               members["mass"], np.zeros(n * k), material, np.repeat(np.arange(c0, c0 + n), k))
        self._c = append_clumps(self._c, clumps)
        return np.arange(c0, c0 + n)

    def add_bonds(self, ids=None, *, normal_strength: float, shear_strength: float, gap: float | None = None,
                  radius_multiplier: float = 1.0, normal_stiffness: float | None = None,
                  shear_stiffness: float | None = None, damping: float = 0.0,
                  modulus: float | None = None, compressive_strength: float | None = None) -> int:
        """Glue with parallel bonds (:mod:`dem.bonds`) every pair among ``ids`` (default: all
        particles) whose surfaces are closer than ``gap`` (m; default 0.1 × the smallest radius,
        at most the Verlet skin); returns the number of new bonds.

        ``normal_strength`` σc (tension), ``shear_strength`` τc and ``compressive_strength`` σcc
        (Pa; default 10 σc, the ratio of uniaxial compressive to tensile strength typical of coal
        and rock); bond radius λ·min(R1, R2) with
        λ = ``radius_multiplier``; stiffness per unit area (N/m³): ``normal_stiffness`` kn,
        default Ē/(R1 + R2) with the bond modulus Ē = ``modulus`` (Pa; default the mean Young's
        modulus of the two materials: PFC's convention), ``shear_stiffness`` ks, default
        kn/(2(1 + ν)); ``damping`` ratio ζ of critical (default 0). Pairs already bonded are
        left as they are.
        """
        n = self.n_particles
        if n == 0:
            raise ValueError("no particles to bond: call add_spheres first")
        if compressive_strength is None:
            compressive_strength = 10.0 * normal_strength
        for name, v in (("normal_strength", normal_strength), ("shear_strength", shear_strength),
                        ("compressive_strength", compressive_strength)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive stress in Pa (got {v!r})")
        if not (math.isfinite(radius_multiplier) and 0 < radius_multiplier <= 1.0):
            raise ValueError(f"radius_multiplier must lie in (0, 1] (got {radius_multiplier!r})")
        if not (0.0 <= damping <= 1.0):
            raise ValueError(f"damping must lie in [0, 1] (ratio of critical; got {damping!r})")
        for name, v in (("normal_stiffness", normal_stiffness), ("shear_stiffness", shear_stiffness)):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive stiffness per unit area in N/m³ (got {v!r})")
        if modulus is not None:
            if not (math.isfinite(modulus) and modulus > 0):
                raise ValueError(f"modulus must be a positive bond modulus in Pa (got {modulus!r})")
            if normal_stiffness is not None:
                raise ValueError("give either modulus (Pa) or normal_stiffness (N/m³), not both")
        sel = np.arange(n) if ids is None else np.unique(np.asarray(ids, dtype=np.int64))
        if sel.size and (sel[0] < 0 or sel[-1] >= n):
            raise ValueError(f"ids must be particle ids in [0, {n - 1}]")
        p = self._p
        rmin = float(p.radius[sel].min()) if sel.size else 0.0
        gap = 0.1 * rmin if gap is None else float(gap)
        if not (math.isfinite(gap) and 0 <= gap <= self.skin):
            raise ValueError(f"gap must lie in [0, skin = {self.skin:.4g} m] so that bonded pairs stay in the "
                             f"neighbour list (got {gap!r})")
        i, j = bondlib.find_bond_pairs(p.pos[sel], p.radius[sel], gap, p.clump[sel])
        names = self.materials.names
        youngs = np.array([self.materials[m].youngs_modulus for m in names])
        poisson = np.array([self.materials[m].poisson_ratio for m in names])
        self._bonds, added = bondlib.with_new_bonds(
            self._bonds, p.radius, p.mtype, sel[i], sel[j], youngs, poisson, normal_strength=normal_strength,
            shear_strength=shear_strength, compressive_strength=compressive_strength,
            radius_multiplier=radius_multiplier, normal_stiffness=normal_stiffness, shear_stiffness=shear_stiffness,
            damping=damping, modulus=modulus)
        self._bond_dt = None
        self._need_rebuild = True
        if self._dt_user is None and self._steps == 0:
            self._dt = None
        return added

    @property
    def n_bonds(self) -> int:
        """Number of intact bonds."""
        return int(np.count_nonzero(self._bonds.broken == bondlib.BROKEN_INTACT))

    @property
    def bonds(self) -> dict[str, np.ndarray]:
        """Every bond ever made: ``i``, ``j``, ``broken`` (0 intact, 1 by stress, 2 drifted apart),
        ``normal_force`` (N, > 0 compressive), ``shear_force`` (3, N on i), ``twist`` (N m),
        ``bending`` (3, N m on i), ``radius`` (m)."""
        b = self._bonds
        return {"i": b.i.copy(), "j": b.j.copy(), "broken": b.broken.copy(), "normal_force": b.state[:, 0].copy(),
                "shear_force": b.state[:, 1:4].copy(), "twist": b.state[:, 4].copy(),
                "bending": b.state[:, 5:8].copy(), "radius": b.params[:, bondlib.B_RADIUS].copy()}

    def bonds_per_particle(self, intact: bool = True) -> np.ndarray:
        """Number of (intact, or all ever made) bonds of each particle."""
        b = self._bonds
        keep = (b.broken == bondlib.BROKEN_INTACT) if intact else np.ones(b.i.size, bool)
        return (np.bincount(b.i[keep], minlength=self.n_particles)
                + np.bincount(b.j[keep], minlength=self.n_particles))

    @property
    def bond_time_step(self) -> float:
        """Oscillation period (s) of the stiffest bonded mode (inf without bonds); ``dt`` takes
        dt_fraction of it (Gershgorin's bound: :func:`dem.stability.bond_time_step`)."""
        if self._bond_dt is None:
            self._bond_dt = stability.bond_time_step(self._p, self._bonds, self._c)
        return self._bond_dt

    def whole_bodies(self, ids) -> np.ndarray:
        """``ids`` (particle ids) with every member of each clump that any of them belongs to
        added: the particles of the bodies they name, sorted."""
        ids = np.unique(np.asarray(ids, dtype=np.int64))
        p = self._p
        cl = np.unique(p.clump[ids][p.clump[ids] >= 0]) if ids.size else np.zeros(0, np.int64)
        if cl.size == 0:
            return ids
        return np.union1d(ids, np.flatnonzero(np.isin(p.clump, cl)))

    def freeze(self, ids) -> None:
        """Hold particles ``ids`` fixed (at rest, not integrated, no forces computed: nearly free).
        A clump member holds its whole clump (:meth:`whole_bodies`): the clump stops (its
        velocity and angular momentum are zeroed) and is not integrated until released."""
        ids = self.whole_bodies(ids)
        p, c = self._p, self._c
        p.frozen[ids] = 1
        for a in (p.vel, p.omega, p.force, p.torque):
            a[ids] = 0.0
        cl = np.unique(p.clump[ids][p.clump[ids] >= 0])
        for a in (c.vel, c.angmom, c.omega, c.force, c.torque):
            a[cl] = 0.0
        # the kernels no longer visit them: clear what they would otherwise have left behind
        for s in self._slots:
            s.count[ids] = 0
        work = getattr(self, "_work", None)
        if work is not None and work[0].shape[0] == self.n_particles:
            work[0][ids] = 0.0  # danger
            work[1][ids] = 0.0  # displacement²
        self._need_rebuild = True

    def unfreeze(self, ids) -> None:
        """Release held particles ``ids`` (whole clumps, as :meth:`freeze`; they start at rest,
        and their forces are computed from the next step on: the first half kick of that step
        still sees their held force, zero)."""
        ids = self.whole_bodies(ids)
        if np.any(self._p.frozen[ids]):
            self._p.frozen[ids] = 0
            self._need_rebuild = True

    @property
    def frozen(self) -> np.ndarray:
        """Boolean mask of the held particles."""
        return self._p.frozen.astype(bool)

    def add_plane(self, point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), material: str = "steel",
                  velocity=None, angular_velocity=None, center=None, name: str = "") -> int:
        """Add an infinite plane through ``point`` whose ``normal`` points into the domain
        (``name`` labels it in diagnostics)."""
        self.materials.index(material)
        pt = vec3(point, "point")
        wall = Plane(pt, unit3(normal, "normal"), self.materials.index(material),
                     Motion.make(pt if center is None else center, velocity, angular_velocity), str(name))
        return self._add_wall(wall)

    def add_cylinder(self, radius: float, point=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), inside: bool = True,
                     bounds: tuple[float, float] | None = None, material: str = "steel",
                     velocity=None, angular_velocity=None, center=None, name: str = "") -> int:
        """Add a cylinder (m) about ``axis`` through ``point``; particles ``inside`` or outside it.
        ``bounds`` limits its axial extent (m, measured from ``point``); ``name`` labels it."""
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"cylinder radius must be positive in m (got {radius!r})")
        lo, hi = (-np.inf, np.inf) if bounds is None else (float(bounds[0]), float(bounds[1]))
        if not lo < hi:
            raise ValueError(f"cylinder bounds must satisfy lo < hi (got {bounds!r})")
        pt = vec3(point, "point")
        wall = Cylinder(pt, unit3(axis, "axis"), float(radius), bool(inside), (lo, hi),
                        self.materials.index(material), Motion.make(pt if center is None else center,
                                                                    velocity, angular_velocity), str(name))
        return self._add_wall(wall)

    def add_mesh(self, vertices, triangles=None, material: str = "steel", angular_velocity=None,
                 center=None, velocity=None, name: str | None = None) -> int:
        """Add a rigid triangle mesh: ``vertices`` (n,3 m) and ``triangles`` (m,3 int), or the path
        of an STL file (ASCII or binary) as ``vertices``. Motion: the centre moves with
        ``velocity`` (m/s); the mesh rotates with ``angular_velocity`` (rad/s) about it."""
        if isinstance(vertices, (str, os.PathLike)):
            from .io.stl import read_stl

            path = Path(vertices)
            vertices, triangles = read_stl(path)
            name = name or path.name
        if triangles is None:
            raise ValueError("add_mesh needs triangles (or an STL path as the first argument)")
        name = name or f"mesh{sum(isinstance(w, Mesh) for w in self.walls)}"
        topo = MeshTopology(vertices, triangles, name=name)
        wall = Mesh(topo, self.materials.index(material), Motion.make(center, velocity, angular_velocity), name)
        return self._add_wall(wall)

    def _add_wall(self, wall) -> int:
        old = kernel_ids(self.walls)
        self.walls.append(wall)
        self._wall_arrays = None
        self._limits = None
        # a new wall shifts the kernels' ids of the walls of later kinds (planes, cylinders,
        # meshes): renumber the contacts in the slots, so every wall keeps its contact history
        remap = np.empty(old.size, np.int64)
        remap[old] = kernel_ids(self.walls)[:-1]
        n, k = self.n_particles, engine.MAX_WALL_CONTACTS
        for s in self._slots:
            used = ((np.arange(k * n) // max(n, 1)) < np.tile(s.count, k)) & (s.obj >= 0) & (s.obj < old.size)
            s.obj[used] = remap[s.obj[used]]
        self._need_forces = True
        return len(self.walls) - 1

    def _invalidate(self) -> None:
        self._limits = None
        self._table = None
        self._need_forces = True
        self._need_rebuild = True
        self._wall_arrays = None
        if self._dt_user is None and self._steps == 0:
            self._dt = None

    # ------------------------------------------------------------------ derived
    @property
    def n_particles(self) -> int:
        return int(self._p.pos.shape[0])

    @property
    def skin(self) -> float:
        """Verlet skin (m)."""
        if self._skin_user is not None:
            return float(self._skin_user)
        return 0.25 * float(self._p.radius.min()) if self.n_particles else 0.0

    @skin.setter
    def skin(self, value: float) -> None:
        """Set the Verlet skin (m, > 0). A cost knob only: every pair within contact reach is
        listed whatever its value (a larger skin rebuilds less often and lists more pairs that
        do not touch, which add nothing); the list is rebuilt before the next step."""
        self._skin_user = _checked_skin(value)
        self._need_rebuild = True
        self._wall_arrays = None  # the walls' search margins include the skin

    @property
    def rayleigh_time(self) -> float:
        """Smallest Rayleigh time over the particles (s)."""
        if self.n_particles == 0:
            raise ValueError("no particles: the Rayleigh time is undefined")
        names = self.materials.names
        best = math.inf
        for k in np.unique(self._p.mtype):
            rmin = float(self._p.radius[self._p.mtype == k].min())
            best = min(best, rayleigh_time(rmin, self.materials[names[int(k)]]))
        return best

    @property
    def dt(self) -> float:
        """The time step (s): given, or dt_fraction × the smaller of the Rayleigh time and the
        bonds' stable step (:attr:`bond_time_step`)."""
        if self._dt is None:
            self._dt = (float(self._dt_user) if self._dt_user is not None
                        else self.dt_fraction * min(self.rayleigh_time, self.bond_time_step))
        return self._dt

    @property
    def time(self) -> float:
        return self._time

    @property
    def steps(self) -> int:
        return self._steps

    @property
    def positions(self) -> np.ndarray:
        return self._p.pos.copy()

    @property
    def velocities(self) -> np.ndarray:
        return self._p.vel.copy()

    @property
    def angular_velocities(self) -> np.ndarray:
        return self._p.omega.copy()

    @property
    def radii(self) -> np.ndarray:
        return self._p.radius.copy()

    @property
    def masses(self) -> np.ndarray:
        """Mass of each particle (kg); a clump member's is its clump's (its contact mass)."""
        return self._p.mass.copy()

    @property
    def forces(self) -> np.ndarray:
        """Total force on each particle at the last step (N); for a clump member only the contact
        forces on it (gravity acts on the clump: see :attr:`clump_forces`)."""
        return self._p.force.copy()

    @property
    def torques(self) -> np.ndarray:
        return self._p.torque.copy()

    @property
    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy (J) of the free spheres and the clumps."""
        p, c = self._p, self._c
        free = p.clump < 0
        ke = (0.5 * np.sum(p.mass[free] * np.sum(p.vel[free] ** 2, axis=1))
              + 0.5 * np.sum(np.sum(p.omega[free] ** 2, axis=1) / p.inv_inertia[free]))
        if c.mass.shape[0]:
            ke += 0.5 * np.sum(c.mass * np.sum(c.vel**2, axis=1)) + 0.5 * np.sum(c.omega * c.angmom)
        return float(ke)

    def _free_ids(self, ids, what: str) -> np.ndarray:
        ids = np.arange(self.n_particles) if ids is None else np.asarray(ids)
        if np.any(self._p.clump[ids] >= 0):
            raise ValueError(f"{what}: particles {ids[self._p.clump[ids] >= 0][:5].tolist()}… are clump members, "
                             f"moved by their clumps; pass ids of free spheres and use set_clump_{what} for clumps")
        return ids

    def set_velocities(self, velocities, ids=None) -> None:
        """Overwrite velocities (m/s) of all particles or of ``ids`` (free spheres only)."""
        ids = self._free_ids(ids, "velocities")
        self._p.vel[ids] = _array(velocities, (3,), len(ids), "velocities")

    def set_positions(self, positions, ids=None) -> None:
        """Move particles (m) of all or of ``ids`` (not clump members: see
        :meth:`set_clump_positions`); the neighbour list is rebuilt before the next step."""
        ids = np.arange(self.n_particles) if ids is None else np.asarray(ids, dtype=np.int64)
        if np.any(self._p.clump[ids] >= 0):
            raise ValueError("set_positions cannot move clump members one by one: use set_clump_positions")
        self._p.pos[ids] = _array(positions, (3,), len(ids), "positions")
        self._need_rebuild = True

    def set_clump_positions(self, positions, ids=None) -> None:
        """Move the centres of mass (m) of all clumps or of ``ids``, orientations kept; the members
        move with them and the neighbour list is rebuilt before the next step."""
        ids = np.atleast_1d(self._clump_ids(ids))
        c, p = self._c, self._p
        new = _array(positions, (3,), len(ids), "positions")
        for k, x in zip(ids, new):
            m = c.members[c.ptr[k]:c.ptr[k + 1]]
            p.pos[m] += x - c.pos[k]
            c.pos[k] = x
        self._need_rebuild = True

    @property
    def stability_limits(self) -> dict[str, Any]:
        """What every step checks (set at the first step; read here, they are fixed now):
        ``overlap_limit`` (of the smaller radius), ``max_speed`` (m/s) and ``domain``
        ``(lo, hi)`` (m, each (3,))."""
        if self._limits is None:
            self._limits = self._stability_limits()
        lim = self._limits
        return {"overlap_limit": float(lim[0]), "max_speed": float(lim[1]),
                "domain": (lim[2:5].copy(), lim[5:8].copy())}

    @property
    def danger(self) -> np.ndarray:
        """Each particle's stability measure at the last step (above 1 stopped the run): the
        largest of overlap/overlap_limit, (speed/max_speed)² and 2 outside the domain."""
        ovl = getattr(self, "_ovl", None)
        return np.zeros(self.n_particles) if ovl is None else ovl.copy()

    def set_angular_velocities(self, angular_velocities, ids=None) -> None:
        ids = self._free_ids(ids, "angular_velocities")
        self._p.omega[ids] = _array(angular_velocities, (3,), len(ids), "angular_velocities")

    # ------------------------------------------------------------------ clumps
    @property
    def n_clumps(self) -> int:
        return int(self._c.mass.shape[0])

    @property
    def clump_positions(self) -> np.ndarray:
        """Centres of mass of the clumps (n_clumps, 3; m)."""
        return self._c.pos.copy()

    @property
    def clump_orientations(self) -> np.ndarray:
        """Orientations of the clumps (n_clumps, 4): unit quaternions (w, x, y, z) turning each
        clump's shape frame (the frame its shape was given in) into the world."""
        c = self._c
        conj = c.q_frame * np.array([1.0, -1.0, -1.0, -1.0])
        q = quat_mul(c.quat, conj)
        return q / np.linalg.norm(q, axis=1)[:, None] if len(q) else q

    @property
    def clump_velocities(self) -> np.ndarray:
        """Velocities of the clumps' centres of mass (m/s)."""
        return self._c.vel.copy()

    @property
    def clump_angular_velocities(self) -> np.ndarray:
        """World angular velocities of the clumps (rad/s)."""
        return self._c.omega.copy()

    @property
    def clump_angular_momenta(self) -> np.ndarray:
        """World angular momenta of the clumps about their centres (kg m²/s)."""
        return self._c.angmom.copy()

    @property
    def clump_masses(self) -> np.ndarray:
        return self._c.mass.copy()

    @property
    def clump_inertia(self) -> np.ndarray:
        """Principal moments of inertia of the clumps (n_clumps, 3; kg m²)."""
        return self._c.inertia.copy()

    @property
    def clump_forces(self) -> np.ndarray:
        """Total force on each clump at the last step, gravity included (N)."""
        return self._c.force.copy()

    @property
    def clump_torques(self) -> np.ndarray:
        """Total torque on each clump about its centre of mass at the last step (N m)."""
        return self._c.torque.copy()

    @property
    def particle_clumps(self) -> np.ndarray:
        """Clump id of each particle (−1 for a free sphere)."""
        return self._p.clump.copy()

    def _clump_ids(self, ids) -> np.ndarray:
        return np.arange(self.n_clumps) if ids is None else np.asarray(ids)

    def set_clump_velocities(self, velocities, ids=None) -> None:
        """Overwrite the centre velocities (m/s) of all clumps or of ``ids``; the members follow at
        the next step."""
        ids = self._clump_ids(ids)
        self._c.vel[ids] = _array(velocities, (3,), len(ids), "velocities")
        self._member_velocities(ids)

    def _member_velocities(self, ids) -> None:
        """v_i = V + ω × r_i for the members of clumps ``ids``."""
        c, p = self._c, self._p
        for k in np.atleast_1d(ids):
            m = c.members[c.ptr[k]:c.ptr[k + 1]]
            r = c.offset[c.ptr[k]:c.ptr[k + 1]] @ quat_to_matrix(c.quat[k]).T
            p.vel[m] = c.vel[k] + np.cross(c.omega[k], r)
            p.omega[m] = c.omega[k]

    def set_clump_angular_velocities(self, angular_velocities, ids=None) -> None:
        """Overwrite the world angular velocities (rad/s) of all clumps or of ``ids``."""
        ids = self._clump_ids(ids)
        c = self._c
        omg = _array(angular_velocities, (3,), len(ids), "angular_velocities")
        rot = quat_to_matrix(c.quat[ids])
        c.angmom[ids] = np.einsum("nij,nj->ni", rot, c.inertia[ids] * np.einsum("nji,nj->ni", rot, omg))
        c.omega[ids] = omg
        self._member_velocities(ids)

    def contacts(self) -> dict[str, np.ndarray]:
        """Particle–particle contacts of the last step (bonded pairs excluded): ``i``, ``j``,
        ``overlap`` (m), ``force`` (N on i)."""
        pl, p = self._pl, self._p
        bonded = np.zeros(pl.cols.size, bool)
        has = pl.bond >= 0
        bonded[has] = self._bonds.broken[pl.bond[has]] == bondlib.BROKEN_INTACT
        touch = pl.touch.astype(bool) & ~bonded
        rows = np.repeat(pl.rows, np.diff(pl.row_ptr))
        i, j = rows[touch], pl.cols[touch]
        d = np.linalg.norm(p.pos[i] - p.pos[j], axis=1)
        ovl = p.radius[i] + p.radius[j] - d
        keep = ovl > 0
        return {"i": i[keep], "j": j[keep], "overlap": ovl[keep], "force": pl.fpair[touch][keep]}

    @property
    def n_contacts(self) -> int:
        """Number of particle–particle contacts at the last step."""
        return int(self.contacts()["i"].size)

    def wall_contacts(self) -> np.ndarray:
        """Number of wall contacts of each particle at the last step."""
        return self._slots[0].count.copy()

    # ------------------------------------------------------------------ running
    def _prepare(self) -> None:
        if self.n_particles == 0:
            raise ValueError("no particles to simulate: call add_spheres or add_clumps first")
        if self._table is None:
            used = {(int(a), int(b)) for a in np.unique(self._p.mtype)
                    for b in list(np.unique(self._p.mtype)) + [w.material for w in self.walls]}
            self._table = np.ascontiguousarray(self.materials.pair_tables(used))
        if self._wall_arrays is None:
            self._wall_arrays = pack_walls(self.walls, margin=1.05 * float(self._p.radius.max()) + self.skin)
            self._check_walls()
        if self._limits is None:
            self._limits = self._stability_limits()
        if self._need_rebuild:
            p, b = self._p, self._bonds
            self._act = neighbour.active_set(p.pos, p.radius, p.frozen, b.ptr, b.j, b.broken, self.skin,
                                             self._max_cells())
            self._pl, _ = engine.rebuild(p, self._pl, b, self._act, self.skin, self._max_cells())
            self._need_rebuild = False

    def _stability_limits(self) -> np.ndarray:
        """[overlap limit, max speed (m/s), domain lo (3), domain hi (3), 1/max speed²] for the kernels."""
        return stability.stability_limits(self._p, self.walls, self._time, self.gravity, self.overlap_limit,
                                          self._domain_user, self._max_speed_user)

    @property
    def max_speed(self) -> float:
        """Speed (m/s) above which a run is stopped as unstable."""
        if self._limits is None:
            self._limits = self._stability_limits()
        return float(self._limits[1])

    def _max_cells(self) -> int:
        return max(64 * self.n_particles, 1_000_000)

    def _check_walls(self) -> None:
        """Particles that start behind a plane or a cylinder wall are a clear error."""
        stability.check_start_walls(self._p, self.walls, self._time, self.overlap_limit)

    def run(self, steps: int | None = None, duration: float | None = None, progress: bool = False,
            callback: Callable[["Simulation"], object] | None = None, every: int | None = None) -> "Simulation":
        """Advance by ``steps`` time steps or by ``duration`` (s), continuing from the last call.

        ``callback(sim)`` is called every ``every`` steps and at the end (only at the end
        without ``every``); ``progress``
        shows a bar in simulated time. Raises :class:`SimulationError` when the run
        becomes unstable, leaving the state of the last good check readable.
        """
        if (steps is None) == (duration is None):
            raise ValueError("give exactly one of steps or duration")
        if steps is not None and not _is_count(steps):
            raise ValueError(f"steps must be a non-negative whole number of time steps (got {steps!r})")
        if duration is not None and not (_is_real(duration) and math.isfinite(duration) and duration >= 0):
            raise ValueError(f"duration must be a non-negative, finite time in s (got {duration!r})")
        if every is not None and not (_is_count(every) and every >= 1):
            raise ValueError(f"every must be a positive whole number of time steps (got {every!r})")
        if callback is not None and not callable(callback):
            raise TypeError(f"callback must be callable as callback(sim) (got {callback!r})")
        self._prepare()
        dt = self.dt
        if duration is not None:
            steps = int(round(duration / dt))
        steps = int(steps)
        chunk = int(every) if every is not None else (max(1, min(steps, 2000)) if progress else max(steps, 1))
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=steps, unit="step", desc="DEM", leave=False)
        done = 0
        try:
            if self._need_forces:
                self._advance(0)
                self._check_start_overlaps()
            while done < steps:
                k = min(chunk, steps - done)
                self._advance(k)
                done += k
                if bar is not None:
                    bar.update(k)
                    bar.set_postfix(t=f"{self._time:.4g}s")
                if callback is not None and every is not None:
                    callback(self)
            if callback is not None and every is None:
                callback(self)  # without ``every``: once, at the end
        finally:
            if bar is not None:
                bar.close()
        return self

    def _check_start_overlaps(self) -> None:
        """Particles that start deeply overlapping each other or a wall are a clear error."""
        ovl = self._ovl * self.overlap_limit  # danger → overlap/radius (speeds are still the initial ones)
        bad = ~(ovl <= self.overlap_limit)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            self._need_forces = True  # check again next time
            raise ValueError(
                f"particle {i} at {self._p.pos[i].tolist()} starts overlapping a neighbour or a wall by "
                f"{ovl[i]:.3g} × its radius (allowed up to overlap_limit = {self.overlap_limit}); "
                f"{int(bad.sum())} particles in all — move them apart before running")

    def _work_buffers(self) -> tuple[np.ndarray, ...]:
        """Per-particle work arrays of the kernels, reused across calls (so run(steps=1) is cheap)."""
        n = self.n_particles
        rows = mesh_style.scratch_rows(n) if any(isinstance(w, Mesh) for w in self.walls) else 1
        work = getattr(self, "_work", None)
        if work is None or work[0].shape[0] != n or work[3].shape[0] != rows:
            work = (np.zeros(n), np.zeros(n), np.zeros((n, 7)), np.empty((rows, 8)))
            self._work = work
        return work

    def _advance(self, k: int) -> None:
        a, b = self._slots
        ovl, disp2, fsum, scratch = self._work_buffers()
        # a parallel region costs a few µs and far more when the cores are shared: small
        # systems (counted in free particles: the kernels skip the frozen ones) run on one
        # thread (same numbers: the kernels do not depend on threads)
        threads = numba.get_num_threads()
        if self._act.active.shape[0] < SMALL_SYSTEM:
            numba.set_num_threads(1)
        try:
            status, done, t, pl, a, b, rebuilds = engine.advance(
                k, self._p, self._pl, self._act, self._bonds, self._c, self._wall_arrays, a, b, self._table, self.gravity,
                ROLLING_MODELS[self.rolling_model], self.dt, self._time, self.skin, self._max_cells(),
                self._limits, self._need_forces, ovl, disp2, fsum, scratch)
        finally:
            numba.set_num_threads(threads)
        self._pl = pl
        self._slots = (a, b)
        self._ovl = ovl  # a work buffer: valid until the next call
        self.n_rebuilds += rebuilds
        self._need_forces = False
        self._steps += done
        self._time = t
        if status != engine.STATUS_OK:
            raise SimulationError(self._instability_message(ovl))

    def overlap_diagnosis(self, i: int, overlap: float = 0.0) -> dict:
        """What particle ``i`` touches and whether an impact can explain its overlap.

        Returns ``overlap`` (largest overlap over its radius: with its neighbours, or ``overlap``
        if that is larger, e.g. the overlap check's value, which includes walls), ``speed`` (m/s), ``walls`` (names of
        the walls it touches), ``held`` / ``bonded`` / ``free`` (numbers of touching held, intactly
        bonded and other neighbours), ``approach_speed`` (m/s: its speed plus the fastest surface
        speed of a wall it touches), ``impact_overlap`` (overlap over radius that a head-on Hertz
        impact at that speed on a rigid wall would reach, δ = (15 m v² / (16 E* √R))^(2/5)),
        ``step_overlap`` (how far, over its radius, it approaches in one time step) and ``kind``:
        ``"jam"`` when the impact overlap is less than half the overlap and one step less than a
        tenth of it — the particle is being driven slowly into its neighbours or walls, not
        bouncing — else ``"impact"`` (a time step too large for the stiffness or speed)."""
        return stability.overlap_diagnosis(self._p, self._bonds, self._slots[0], self.walls, self.materials,
                                           self._time, self.dt, i, overlap)

    def _instability_message(self, danger: np.ndarray) -> str:
        return stability.instability_message(self._p, self._limits, danger, self.overlap_diagnosis, self._time,
                                             self._steps, self.dt, self.dt_fraction)

    # ------------------------------------------------------------------ output
    def write_vtk(self, directory: str | os.PathLike, fields: dict[str, np.ndarray] | None = None) -> Path:
        """Write the current frame for ParaView (particles .vtu as part 0, mesh wall k as
        part k + 1) and update ``series.pvd`` in ``directory`` (the frames written there);
        returns the .pvd path. ``fields``: extra per-particle
        arrays (n or n×3) to write, e.g. an excavated flag."""
        from .io import vtk

        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        frames = self._vtk_frames.setdefault(str(d.resolve()), [])
        frame = len(frames)
        p = self._p
        files = []
        name = f"particles_{frame:05d}.vtu"
        vtk.write_particles(d / name, p.pos, p.radius, {
            "velocity": p.vel, "angular_velocity": p.omega,
            "material": p.mtype.astype(np.float64), "id": np.arange(self.n_particles, dtype=np.float64),
            "bonds": self.bonds_per_particle().astype(np.float64), "clump": p.clump.astype(np.float64),
            **{k: np.asarray(v, dtype=np.float64) for k, v in (fields or {}).items()}})
        files.append((name, 0))
        for k, w in enumerate(self.walls):
            if isinstance(w, Mesh):  # each mesh its own part: wall index + 1
                mname = f"mesh{k}_{frame:05d}.vtu"
                vtk.write_mesh(d / mname, w.vertices_at(self._time), w.topology.tri_vertices)
                files.append((mname, k + 1))
        frames.append((self._time, files))
        entries = [(t, f, part) for t, fs in frames for f, part in fs]
        vtk.write_pvd(d / "series.pvd", entries)
        return d / "series.pvd"
