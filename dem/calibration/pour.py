"""Loose poured bulk density of a named coal (pour test), for the filling rate.

The filling rate of the source study's Eq. 3, η = (M / ρ_bulk) / V_c, needs the bulk density
ρ_bulk of the loose coal; :func:`bulk_density` measures it for a named coal (:mod:`dem.coals`;
default the shearer's, ``coal-calibrated``) — its particle (spheres with its radius spread, or
clumps), its rolling law and its friction pairs (``CoalModel.apply``, as the repose test) —
the same way for every seed:

1. **Cloud.** ``n_particles`` particles at random, non-overlapping positions (random
   sequential addition; clumps in random orientations, kept apart by their bounding spheres)
   in a column over the floor of a square steel box of side ``box_side``, taking
   ``cloud_fraction`` (0.35) of the column's volume (counted with the bounding spheres: for
   spheres the solid fraction), all at rest. 0.35 is near the densest random cloud (random
   sequential addition jams at 0.38), so the particles fall least: the fall sets the
   packing — a cloud of 0.15 (2.3 times as tall) gives φ 0.542 instead of 0.518 (4000
   spheres of the shearer's coal, seed 0), one of 0.25 gives 0.525.
   Default side: ten particle diameters or, when more, the side whose settled bed (solid
   fraction 0.6) is as tall as wide — 0.455 m (15 diameters) for 4000 spheres of 15 mm.
2. **Pour.** The cloud falls under gravity onto the floor (a steel plane, z = 0) between four
   steel side walls (planes) and settles until the mean kinetic energy per particle is below
   ``ke_threshold`` (1 µJ, a mean speed of ~1 cm/s), checked every 0.05 s once the top of the
   cloud has had time to fall to the floor (+0.3 s); at most ``max_settle_time`` (5 s) after
   that. Whether it came to rest is reported (``settled``). The threshold is ten times the
   repose test's 0.1 µJ on purpose: EDEM's rolling law keeps a resting bed chattering
   (``docs/rolling.md``), here at 0.25–1.5 µJ per particle, and under that chatter the bed
   creeps denser without end (φ 0.516 → 0.537 in the 4.5 s after it came to rest, 4000
   spheres at E = 1e8 Pa, about linearly), which a loose poured bed does not (a bed of
   2000 spheres of ``table1-epsd2``, EPSD2 rolling, falls to 0.016 µJ per particle and its φ
   stays put to 1e-4 for 2.5 s); so the bed is measured when the pour has come to rest, not
   after waiting for the chatter to die down.
3. **Measure.** The free surface is the lowest of the highest particle tops over columns two
   diameters wide across the interior; the measurement volume is the box ``margin`` (2)
   diameters (d = 2 ``radius``) inside the side walls, above the floor and below that
   surface. Its solid fraction φ is the particles' volume inside it over its volume,
   computed **exactly** for spheres (:func:`sphere_box_volume`: the area of a disc cut by a
   rectangle in closed form, integrated over height by tanh–sinh quadrature between the
   heights where the cut changes shape — exact to ~1e-13 relative), and for clumps from the
   union of their member spheres (a clump wholly inside counts its union volume; one cut by
   the box is integrated on columns r/100 apart, exact along each column —
   :func:`clump_volume_in_box`). The contact overlaps (~1e-3 R at E = 1e8 Pa) are counted
   twice; their volume is ~1e-5 of a particle's. ρ_bulk = φ ρ_particle.
4. **Uncertainty.** The measurement volume is cut into nearly cubic sub-volumes at least
   ``sub_volume_diameters`` (3) diameters wide; the standard error of φ is their standard
   deviation over √(their number) (``solid_fraction_sem``). A fresh seed is a fresh packing,
   so :func:`run_bulk_density` reports the seeds' standard deviation and standard error too.

The contact stiffness is reduced to ``youngs_modulus`` (default 1e8 Pa, the shearer runs'), so
the bed is measured at the stiffness the shearer uses it at.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np
import pandas as pd
from numba import njit

from ..coals import CoalModel, load_coal
from ..materials import COAL, Material
from ..simulation import Simulation
from ..version import code_version
from ._common import check_range, figure, out_dir, write_json
from .repose import DEFAULT_COAL, DEFAULT_YOUNGS_MODULUS, _particle_bound, _settle

DEFAULT_PARTICLES = 4000
DEFAULT_RADIUS = 0.015  # m, volume-equivalent radius (the shearer's coal)
ASSUMED_BULK_DENSITY = 850.0  # kg/m³: what the shearer's filling rate assumed before this test
MIN_BOX_DIAMETERS = 6.0  # the smallest box side allowed, in particle diameters (default 10)
SUB_VOLUME_DIAMETERS = 3.0  # sub-volumes for the standard error are at least this wide (diameters)
CHECK_EVERY = 0.05  # s of simulated time between kinetic-energy checks


# --------------------------------------------------------------------------- exact geometry
@njit(cache=True)
def _chord_primitive(x, r):
    """∫ sqrt(r² − x²) dx, for −r <= x <= r."""
    s = math.sqrt(max(r * r - x * x, 0.0))
    return 0.5 * (x * s + r * r * math.asin(min(max(x / r, -1.0), 1.0)))


@njit(cache=True)
def _strip(u, v, r):
    """∫_u^v sqrt(r² − x²) dx for −r <= u, v <= r (0 unless v > u)."""
    if v <= u:
        return 0.0
    return _chord_primitive(v, r) - _chord_primitive(u, r)


@njit(cache=True)
def _disc_lower_left(X, Y, r):
    """Area of the disc x² + y² < r² with x < X and y < Y."""
    if r <= 0.0:
        return 0.0
    xc = min(max(X, -r), r)
    if Y >= r:
        return 2.0 * _strip(-r, xc, r)
    if Y <= -r:
        return 0.0
    yb = math.sqrt(max(r * r - Y * Y, 0.0))  # the line y = Y meets the circle at x = ±yb
    v = min(xc, yb)
    inner = _strip(-yb, v, r) + Y * (v + yb) if v > -yb else 0.0  # |x| < yb: chord from −s to Y
    if Y < 0.0:
        return inner
    # |x| > yb: the whole chord (−s, s) lies below Y
    return 2.0 * _strip(-r, min(xc, -yb), r) + inner + 2.0 * _strip(yb, xc, r)


@njit(cache=True)
def disc_rectangle_area(r, x0, x1, y0, y1):
    """Area of the disc of radius ``r`` about the origin inside [x0, x1] × [y0, y1] (closed form)."""
    if r <= 0.0 or x1 <= x0 or y1 <= y0:
        return 0.0
    return (_disc_lower_left(x1, y1, r) - _disc_lower_left(x0, y1, r) - _disc_lower_left(x1, y0, r)
            + _disc_lower_left(x0, y0, r))


def _tanh_sinh(h: float = 1.0 / 16.0, t_max: float = 3.5):
    """Tanh–sinh nodes on [0, 1]: the distances ``d`` of the node pairs from the ends and their
    weights ``w`` (for an interval of length 1; the pair at t = 0 is the midpoint, weighted once)."""
    t = np.arange(0.0, t_max + 1e-12, h)
    u = 0.5 * math.pi * np.sinh(t)
    d = 1.0 / (1.0 + np.exp(2.0 * u))  # (1 − tanh u) / 2, without cancellation
    w = 0.5 * h * 0.5 * math.pi * np.cosh(t) / np.cosh(u) ** 2
    keep = d > 0.0
    return d[keep].copy(), w[keep].copy()


_TS_D, _TS_W = _tanh_sinh()


@njit(cache=True)
def _section(z, cx, cy, cz, rad, x0, x1, y0, y1):
    """Area of the sphere's horizontal section at height z inside the rectangle."""
    rr = rad * rad - (z - cz) * (z - cz)
    if rr <= 0.0:
        return 0.0
    return disc_rectangle_area(math.sqrt(rr), x0 - cx, x1 - cx, y0 - cy, y1 - cy)


@njit(cache=True)
def _sphere_box(cx, cy, cz, rad, lo, hi, ts_d, ts_w):
    """Volume of the sphere (centre, radius) inside the box [lo, hi]: the section area over z,
    by tanh–sinh quadrature on the pieces between the heights where the section's shape changes
    (the circle meeting an edge line of the rectangle or a corner)."""
    za = max(lo[2], cz - rad)
    zb = min(hi[2], cz + rad)
    if zb <= za:
        return 0.0
    dx0, dx1, dy0, dy1 = lo[0] - cx, hi[0] - cx, lo[1] - cy, hi[1] - cy
    if dx0 >= rad or dx1 <= -rad or dy0 >= rad or dy1 <= -rad:
        return 0.0
    if dx0 <= -rad and dx1 >= rad and dy0 <= -rad and dy1 >= rad:
        # no side cut: the sphere between two planes (caps in closed form)
        a, b = za - cz, zb - cz
        return math.pi * (rad * rad * (b - a) - (b * b * b - a * a * a) / 3.0)
    dist = np.empty(8)
    dist[0], dist[1], dist[2], dist[3] = abs(dx0), abs(dx1), abs(dy0), abs(dy1)
    dist[4] = math.hypot(dx0, dy0)
    dist[5] = math.hypot(dx0, dy1)
    dist[6] = math.hypot(dx1, dy0)
    dist[7] = math.hypot(dx1, dy1)
    brk = np.empty(18)
    nb = 0
    brk[nb] = za
    nb += 1
    brk[nb] = zb
    nb += 1
    for k in range(8):
        if dist[k] < rad:
            hz = math.sqrt(rad * rad - dist[k] * dist[k])
            for zz in (cz - hz, cz + hz):
                if za < zz < zb:
                    brk[nb] = zz
                    nb += 1
    pts = np.sort(brk[:nb])
    total = 0.0
    for j in range(nb - 1):
        a, b = pts[j], pts[j + 1]
        L = b - a
        if L <= 0.0:
            continue
        s = ts_w[0] * _section(0.5 * (a + b), cx, cy, cz, rad, lo[0], hi[0], lo[1], hi[1])
        for k in range(1, ts_d.shape[0]):
            s += ts_w[k] * (_section(a + L * ts_d[k], cx, cy, cz, rad, lo[0], hi[0], lo[1], hi[1])
                            + _section(b - L * ts_d[k], cx, cy, cz, rad, lo[0], hi[0], lo[1], hi[1]))
        total += L * s
    return total


@njit(cache=True)
def _spheres_box(pos, rad, lo, hi, ts_d, ts_w):
    total = 0.0
    for i in range(pos.shape[0]):
        r = rad[i]
        x, y, z = pos[i, 0], pos[i, 1], pos[i, 2]
        if (x - r >= lo[0] and x + r <= hi[0] and y - r >= lo[1] and y + r <= hi[1]
                and z - r >= lo[2] and z + r <= hi[2]):
            total += 4.0 / 3.0 * math.pi * r * r * r
        elif not (x + r <= lo[0] or x - r >= hi[0] or y + r <= lo[1] or y - r >= hi[1]
                  or z + r <= lo[2] or z - r >= hi[2]):
            total += _sphere_box(x, y, z, r, lo, hi, ts_d, ts_w)
    return total


def _box(lo, hi):
    lo = np.asarray(lo, dtype=np.float64).reshape(3)
    hi = np.asarray(hi, dtype=np.float64).reshape(3)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
        raise ValueError(f"the box must be (lo, hi) corners with lo < hi in every axis (got {lo!r}, {hi!r})")
    return lo, hi


def sphere_box_volume(centre, radius: float, lo, hi) -> float:
    """Volume (m³) of the sphere of ``radius`` about ``centre`` inside the axis-aligned box
    [``lo``, ``hi``] (exact geometry; the height integral by tanh–sinh quadrature, ~1e-13
    relative)."""
    lo, hi = _box(lo, hi)
    c = np.asarray(centre, dtype=np.float64).reshape(3)
    r = check_range("radius", radius, 0.0, math.inf)
    return float(_spheres_box(c.reshape(1, 3), np.array([r]), lo, hi, _TS_D, _TS_W))


def solid_volume_in_box(positions, radii, lo, hi) -> float:
    """Summed volume (m³) of the spheres (``positions`` (n,3), ``radii`` (n,) or scalar, m)
    inside the box [``lo``, ``hi``]; overlaps between spheres are counted once per sphere."""
    lo, hi = _box(lo, hi)
    pos = np.ascontiguousarray(np.asarray(positions, dtype=np.float64).reshape(-1, 3))
    rad = np.ascontiguousarray(np.broadcast_to(np.asarray(radii, dtype=np.float64), (pos.shape[0],)))
    return float(_spheres_box(pos, rad, lo, hi, _TS_D, _TS_W))


@njit(cache=True)
def _union_box(centres, radii, lo, hi, h):
    """Volume of the union of the spheres inside the box: columns parallel to z at spacing h over
    the xy bounds (midpoint rule), the merged chords clipped to [lo_z, hi_z] exact in z."""
    k = radii.shape[0]
    xa, xb = np.inf, -np.inf
    ya, yb = np.inf, -np.inf
    for m in range(k):
        xa = min(xa, centres[m, 0] - radii[m])
        xb = max(xb, centres[m, 0] + radii[m])
        ya = min(ya, centres[m, 1] - radii[m])
        yb = max(yb, centres[m, 1] + radii[m])
    xa, xb = max(xa, lo[0]), min(xb, hi[0])
    ya, yb = max(ya, lo[1]), min(yb, hi[1])
    if xb <= xa or yb <= ya:
        return 0.0
    nx = max(1, int(math.ceil((xb - xa) / h)))
    ny = max(1, int(math.ceil((yb - ya) / h)))
    hx, hy = (xb - xa) / nx, (yb - ya) / ny
    za = np.empty(k)
    zb = np.empty(k)
    total = 0.0
    for i in range(nx):
        x = xa + (i + 0.5) * hx
        for j in range(ny):
            y = ya + (j + 0.5) * hy
            n = 0
            for m in range(k):
                q = radii[m] * radii[m] - (x - centres[m, 0]) ** 2 - (y - centres[m, 1]) ** 2
                if q > 0.0:
                    s = math.sqrt(q)
                    a, b = max(centres[m, 2] - s, lo[2]), min(centres[m, 2] + s, hi[2])
                    if b > a:
                        za[n], zb[n] = a, b
                        n += 1
            if n == 0:
                continue
            order = np.argsort(za[:n])
            cur_a, cur_b = za[order[0]], zb[order[0]]
            length = 0.0
            for t in range(1, n):
                a, b = za[order[t]], zb[order[t]]
                if a > cur_b:
                    length += cur_b - cur_a
                    cur_a, cur_b = a, b
                elif b > cur_b:
                    cur_b = b
            length += cur_b - cur_a
            total += length * hx * hy
    return total


def clump_volume_in_box(positions, radii, clump, clump_volume, lo, hi, resolution: int = 100) -> float:
    """Volume (m³) of clumps inside the box [``lo``, ``hi``]: member spheres ``positions``
    (n,3), ``radii`` (n,), their clump ids ``clump`` (n,) and the union volume of each clump
    ``clump_volume`` (scalar or per clump, m³). A clump wholly inside counts its union volume,
    one wholly outside nothing; one cut by the box is integrated on columns ``r_min /
    resolution`` apart (exact along each column)."""
    lo, hi = _box(lo, hi)
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    rad = np.broadcast_to(np.asarray(radii, dtype=np.float64), (pos.shape[0],))
    cid = np.asarray(clump, dtype=np.int64).reshape(-1)
    resolution = check_range("resolution", resolution, 4, 10000, integer=True)
    if cid.shape[0] != pos.shape[0] or np.any(cid < 0):
        raise ValueError("clump must give a clump id >= 0 for every member sphere")
    ids, start = np.unique(cid, return_index=True)
    vol = np.broadcast_to(np.asarray(clump_volume, dtype=np.float64), (int(ids.max()) + 1,))
    order = np.argsort(cid, kind="stable")
    bounds = np.r_[np.searchsorted(cid[order], ids), pos.shape[0]]
    total = 0.0
    for j, c in enumerate(ids):
        m = order[bounds[j]:bounds[j + 1]]
        p, r = pos[m], rad[m]
        if np.all(p - r[:, None] >= lo) and np.all(p + r[:, None] <= hi):
            total += float(vol[c])
        elif np.any(np.all(p + r[:, None] > lo, axis=1) & np.all(p - r[:, None] < hi, axis=1)):
            total += float(_union_box(np.ascontiguousarray(p), np.ascontiguousarray(r), lo, hi,
                                      float(r.min()) / resolution))
    return total


def measure_solid_fraction(positions, radii, lo, hi, clump=None, clump_volume=None,
                           sub_volume: float | None = None) -> dict:
    """Solid fraction of the particles in the box [``lo``, ``hi``] (m) and its standard error
    over sub-volumes.

    Spheres: ``positions`` (n,3) and ``radii`` (n,) (exact, :func:`solid_volume_in_box`);
    clumps: also ``clump`` (member → clump id) and ``clump_volume`` (:func:`clump_volume_in_box`).
    The box is cut into n_x × n_y × n_z equal sub-volumes, n_a = max(1, ⌊extent_a /
    ``sub_volume``⌋) (m; default 3 × the median diameter). Returns
    ``solid_fraction``, ``sub_fractions`` (n_x, n_y, n_z), ``solid_fraction_sem`` (their
    standard deviation over √their number; NaN for one), ``volume`` (m³), ``solid_volume`` (m³),
    ``splits``, ``lo``, ``hi``.
    """
    lo, hi = _box(lo, hi)
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    rad = np.broadcast_to(np.asarray(radii, dtype=np.float64), (pos.shape[0],))
    if (clump is None) != (clump_volume is None):
        raise ValueError("give both clump and clump_volume, or neither")
    w = SUB_VOLUME_DIAMETERS * 2.0 * float(np.median(rad)) if sub_volume is None else \
        check_range("sub_volume", sub_volume, 1e-9, 1e3)
    ext = hi - lo
    splits = tuple(int(max(1, math.floor(e / w + 1e-9))) for e in ext)

    def volume_in(a, b):
        if clump is None:
            return solid_volume_in_box(pos, rad, a, b)
        return clump_volume_in_box(pos, rad, clump, clump_volume, a, b)

    edges = [np.linspace(lo[k], hi[k], splits[k] + 1) for k in range(3)]
    sub = np.empty(splits)
    solid = 0.0
    for i in range(splits[0]):
        for j in range(splits[1]):
            for k in range(splits[2]):
                a = np.array([edges[0][i], edges[1][j], edges[2][k]])
                b = np.array([edges[0][i + 1], edges[1][j + 1], edges[2][k + 1]])
                v = volume_in(a, b)
                solid += v
                sub[i, j, k] = v / float(np.prod(b - a))
    volume = float(np.prod(ext))
    n_sub = sub.size
    return {"solid_fraction": solid / volume, "sub_fractions": sub,
            "solid_fraction_sem": float(sub.std(ddof=1) / math.sqrt(n_sub)) if n_sub > 1 else math.nan,
            "volume": volume, "solid_volume": solid, "splits": splits, "lo": lo, "hi": hi}


# --------------------------------------------------------------------------- the pour
@dataclass
class PourResult:
    """One pour (:func:`bulk_density`). Units SI: kg/m³, m, m³, s, J."""

    coal: str
    shape: str
    rolling_model: str
    seed: int
    n_particles: int
    bulk_density: float  # kg/m³ = solid_fraction × particle_density
    bulk_density_sem: float  # kg/m³, standard error over the sub-volumes
    solid_fraction: float
    solid_fraction_sem: float  # standard error over the sub-volumes
    particle_density: float
    measured_volume: float  # m³
    measure_lo: tuple
    measure_hi: tuple
    sub_fractions: list  # solid fraction per sub-volume (flattened x, y, z order)
    splits: tuple  # sub-volumes per axis
    box_side: float
    bed_height: float  # the free surface: the lowest of the column tops (m)
    cloud_height: float  # top of the initial cloud (m)
    radius: float
    radius_spread: float
    youngs_modulus: float
    margin_diameters: float
    cloud_fraction: float
    settled: bool  # mean kinetic energy per particle fell below ke_threshold
    ke_threshold: float
    final_ke_per_particle: float
    simulated_time: float
    dt: float
    steps: int
    wall_time_s: float
    method: str
    positions: np.ndarray = field(repr=False, default=None)  # member sphere centres at the end
    radii: np.ndarray = field(repr=False, default=None)

    def to_dict(self) -> dict:
        """The scalar record (no positions or radii)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("positions", "radii")}
        d["measure_lo"], d["measure_hi"] = list(self.measure_lo), list(self.measure_hi)
        return d


METHOD = ("solid fraction in an interior box (margin from the side walls, the floor and the free surface): "
          "exact sphere-box intersection volumes (closed-form disc-rectangle section, tanh-sinh over height)")
METHOD_CLUMPS = ("solid fraction in an interior box: clump union volumes, clumps cut by the box integrated on "
                 "columns r/100 apart (exact along each column)")


def default_box_side(n_particles: int, radius: float = DEFAULT_RADIUS) -> float:
    """Ten particle diameters, or more: the side whose bed of ``n_particles`` (solid fraction 0.6)
    is as tall as wide (m)."""
    v = n_particles * 4.0 / 3.0 * math.pi * radius**3 / 0.6
    return max(10.0 * 2.0 * radius, v ** (1.0 / 3.0))


@njit(cache=True)
def _rsa_accept(cand, bound_radii, pos, placed, head, nxt, origin, cell, dims, gap):
    """Random sequential addition: try the candidate centres ``cand`` in order for the next
    unplaced particles (``placed`` of them so far), keeping those that overlap no placed one
    (bounding spheres, ``gap`` apart); cells of size ``cell`` from ``origin`` (linked lists
    ``head``/``nxt``). Returns the new number placed."""
    n = bound_radii.shape[0]
    for c in range(cand.shape[0]):
        if placed == n:
            break
        r = bound_radii[placed]
        ix = int((cand[c, 0] - origin[0]) / cell)
        iy = int((cand[c, 1] - origin[1]) / cell)
        iz = int((cand[c, 2] - origin[2]) / cell)
        ok = True
        for a in range(max(ix - 1, 0), min(ix + 2, dims[0])):
            for b in range(max(iy - 1, 0), min(iy + 2, dims[1])):
                for e in range(max(iz - 1, 0), min(iz + 2, dims[2])):
                    j = head[(a * dims[1] + b) * dims[2] + e]
                    while j >= 0:
                        lim = r + bound_radii[j] + gap
                        d2 = ((cand[c, 0] - pos[j, 0]) ** 2 + (cand[c, 1] - pos[j, 1]) ** 2
                              + (cand[c, 2] - pos[j, 2]) ** 2)
                        if d2 < lim * lim:
                            ok = False
                            break
                        j = nxt[j]
                    if not ok:
                        break
                if not ok:
                    break
            if not ok:
                break
        if ok:
            pos[placed] = cand[c]
            k = (ix * dims[1] + iy) * dims[2] + iz
            nxt[placed] = head[k]
            head[k] = placed
            placed += 1
    return placed


def _cloud(rng, n, bound_radii, half, cloud_fraction, gap):
    """Random sequential addition of ``n`` spheres of ``bound_radii``, their centres in the
    column |x|, |y| <= ``half`` − r_max − ``gap`` above the floor, as tall as makes the spheres
    take ``cloud_fraction`` of the column's volume (random sequential addition jams at 0.38);
    returns positions."""
    rmax = float(bound_radii.max())
    inner = half - rmax - gap
    v = float(np.sum(4.0 / 3.0 * math.pi * bound_radii**3))
    height = v / (cloud_fraction * (2.0 * inner) ** 2)
    z0 = rmax + gap
    cell = 2.0 * rmax + gap
    origin = np.array([-inner, -inner, z0])
    dims = np.array([int(2.0 * inner / cell) + 1, int(2.0 * inner / cell) + 1, int(height / cell) + 1], np.int64)
    head = np.full(int(np.prod(dims)), -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    pos = np.zeros((n, 3))
    placed = 0
    for _ in range(1000):
        cand = np.column_stack([rng.uniform(-inner, inner, (4 * n, 2)), z0 + rng.uniform(0.0, height, 4 * n)])
        placed = _rsa_accept(cand, bound_radii, pos, placed, head, nxt, origin, cell, dims, gap)
        if placed == n:
            return pos
    raise RuntimeError("could not place the random cloud; lower cloud_fraction")  # pragma: no cover


def _free_surface(pos, rad, lo_xy, hi_xy, width):
    """The lowest of the highest particle tops over columns about ``width`` wide covering
    [lo_xy, hi_xy] (NaN if a column is empty)."""
    n = [max(1, int(round((hi_xy[k] - lo_xy[k]) / width))) for k in range(2)]
    top = pos[:, 2] + rad
    ix = np.floor((pos[:, 0] - lo_xy[0]) / (hi_xy[0] - lo_xy[0]) * n[0]).astype(int)
    iy = np.floor((pos[:, 1] - lo_xy[1]) / (hi_xy[1] - lo_xy[1]) * n[1]).astype(int)
    ok = (ix >= 0) & (ix < n[0]) & (iy >= 0) & (iy < n[1])
    best = np.full(n[0] * n[1], -np.inf)
    np.maximum.at(best, ix[ok] * n[1] + iy[ok], top[ok])
    return float(best.min()) if np.all(np.isfinite(best)) else math.nan


def bulk_density(coal: CoalModel | str = DEFAULT_COAL, n_particles: int = DEFAULT_PARTICLES,
                 radius: float = DEFAULT_RADIUS, radius_spread: float | None = None,
                 density: float = COAL.density, youngs_modulus: float = DEFAULT_YOUNGS_MODULUS, seed: int = 0,
                 box_side: float | None = None, margin: float = 2.0, cloud_fraction: float = 0.35,
                 ke_threshold: float = 1e-6, max_settle_time: float = 5.0, dt_fraction: float = 0.2,
                 sub_volume_diameters: float = SUB_VOLUME_DIAMETERS, threads: int = 1) -> PourResult:
    """Loose poured bulk density of ``coal`` (a :class:`dem.coals.CoalModel` or a stored name):
    steps 1–3 of the module docstring for one ``seed``.

    ``n_particles`` particles of volume-equivalent ``radius`` (m) — spheres with radii uniform in
    radius × (1 ± ``radius_spread``) (default: the coal's spread), or the coal's clumps — of
    particle ``density`` (kg/m³) and Young's modulus ``youngs_modulus`` (Pa); ``box_side`` (m,
    default :func:`default_box_side`, at least 6 diameters); ``margin`` the distance of the
    measurement volume from the walls, the floor and the free surface, in diameters (at least
    1; default 2); ``cloud_fraction`` of the initial cloud; ``ke_threshold`` J per particle and
    ``max_settle_time`` s of the stopping criterion; ``sub_volume_diameters`` the least width of
    the sub-volumes of the standard error; ``threads`` numba threads. Every option is
    checked before any work (a ValueError names it and its range).
    """
    n_particles = check_range("n_particles", n_particles, 20, 50000, integer=True)
    radius = check_range("radius", radius, 1e-3, 0.2)
    if radius_spread is not None:
        radius_spread = check_range("radius_spread", radius_spread, 0.0, 0.45)
    density = check_range("density", density, 100.0, 20000.0)
    youngs_modulus = check_range("youngs_modulus", youngs_modulus, 1e5, 1e12)
    seed = check_range("seed", seed, 0, 2**32 - 1, integer=True)
    margin = check_range("margin", margin, 1.0, 10.0)
    cloud_fraction = check_range("cloud_fraction", cloud_fraction, 0.01, 0.36)
    ke_threshold = check_range("ke_threshold", ke_threshold, 1e-12, 1.0)
    max_settle_time = check_range("max_settle_time", max_settle_time, 0.1, 60.0)
    dt_fraction = check_range("dt_fraction", dt_fraction, 0.005, 0.3)
    sub_volume_diameters = check_range("sub_volume_diameters", sub_volume_diameters, 1.0, 100.0)
    threads = check_range("threads", threads, 1, numba.config.NUMBA_NUM_THREADS, integer=True)
    coal = load_coal(coal) if isinstance(coal, str) else coal
    if not isinstance(coal, CoalModel):
        raise ValueError(f"coal must be a dem.coals.CoalModel or the name of a stored coal (got {coal!r})")
    spread = (coal.radius_spread if radius_spread is None else radius_spread) if coal.shape == "sphere" else 0.0
    d = 2.0 * radius
    side_default = default_box_side(n_particles, radius)
    if box_side is None:
        box_side = side_default
    box_side = check_range("box_side", box_side, MIN_BOX_DIAMETERS * d, 1000.0 * d)
    # will the bed be tall enough for a measurement volume? (at the densest random packing, 0.64;
    # the surface's roughness counted as one diameter)
    v_particle = 4.0 / 3.0 * math.pi * radius**3 * (1.0 + spread**2)  # mean of r³ over the uniform spread
    h_max = n_particles * v_particle / (0.64 * box_side**2)
    need = (2.0 * margin + 2.0) * d
    if h_max < need:
        n_need = int(math.ceil(need * 0.64 * box_side**2 / v_particle))
        raise ValueError(f"n_particles must be at least {n_need} for box_side {box_side:.3g} m and margin {margin:g} "
                         f"diameters (got {n_particles}: the bed would be at most {h_max:.3g} m high, the measurement "
                         f"volume needs {need:.3g} m)")

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    if coal.shape == "sphere":
        radii = radius * rng.uniform(1.0 - spread, 1.0 + spread, n_particles)
        bounds = radii
    else:
        bounds = np.full(n_particles, _particle_bound(coal, radius))
    half = 0.5 * box_side
    pts = _cloud(rng, n_particles, bounds, half, cloud_fraction, gap=0.02 * radius)
    sim = Simulation(seed=seed, dt_fraction=dt_fraction, rolling_model=coal.rolling_model)
    sim.add_material(Material("coal", density=density, youngs_modulus=youngs_modulus,
                              poisson_ratio=COAL.poisson_ratio))
    coal.apply(sim)
    if coal.shape == "sphere":
        sim.add_spheres(pts, radii)
    else:
        q = rng.normal(size=(n_particles, 4))
        sim.add_clumps(pts, coal.shape, orientations=q / np.linalg.norm(q, axis=1)[:, None], scale=radius)
    sim.add_plane(material="steel", name="floor")
    for k, sgn in ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)):
        p, nrm = np.zeros(3), np.zeros(3)
        p[k], nrm[k] = -sgn * half, sgn
        sim.add_plane(point=p, normal=nrm, material="steel", name=f"wall {'xy'[k]}{'-' if sgn > 0 else '+'}")
    cloud_top = float((pts[:, 2] + bounds).max())
    t_fall = math.sqrt(2.0 * cloud_top / 9.81) + 0.3
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        t_sim = _settle(sim, n_particles, ke_threshold, t_fall, t_fall + max_settle_time, chunk=CHECK_EVERY)
    finally:
        numba.set_num_threads(before)
    ke = sim.kinetic_energy / n_particles
    pos, rad = sim.positions, sim.radii

    lo_xy, hi_xy = np.full(2, -half + margin * d), np.full(2, half - margin * d)
    surface = _free_surface(pos, rad, lo_xy, hi_xy, 2.0 * d)
    lo = np.array([lo_xy[0], lo_xy[1], margin * d])
    hi = np.array([hi_xy[0], hi_xy[1], surface - margin * d])
    if not (hi[2] - lo[2] >= d):
        raise ValueError(f"the settled bed is too shallow to measure (surface {surface:.3g} m, measurement volume "
                         f"{margin:g} diameters from floor and surface): use more n_particles or a smaller box_side")
    if coal.shape == "sphere":
        m = measure_solid_fraction(pos, rad, lo, hi, sub_volume=sub_volume_diameters * d)
        method = METHOD
    else:
        m = measure_solid_fraction(pos, rad, lo, hi, clump=sim.particle_clumps,
                                   clump_volume=4.0 / 3.0 * math.pi * radius**3, sub_volume=sub_volume_diameters * d)
        method = METHOD_CLUMPS
    phi, sem = m["solid_fraction"], m["solid_fraction_sem"]
    return PourResult(
        coal=coal.name, shape=coal.shape, rolling_model=coal.rolling_model, seed=seed, n_particles=n_particles,
        bulk_density=phi * density, bulk_density_sem=sem * density, solid_fraction=phi, solid_fraction_sem=sem,
        particle_density=density, measured_volume=m["volume"], measure_lo=tuple(map(float, lo)),
        measure_hi=tuple(map(float, hi)), sub_fractions=m["sub_fractions"].ravel().tolist(), splits=m["splits"],
        box_side=box_side, bed_height=surface, cloud_height=cloud_top, radius=radius, radius_spread=spread,
        youngs_modulus=youngs_modulus, margin_diameters=margin, cloud_fraction=cloud_fraction,
        settled=bool(ke < ke_threshold), ke_threshold=ke_threshold, final_ke_per_particle=ke, simulated_time=t_sim,
        dt=sim.dt, steps=sim.steps, wall_time_s=time.perf_counter() - t0, method=method, positions=pos, radii=rad)




def run_bulk_density(seeds: int = 3, seed: int = 0, out=None, coal: CoalModel | str = DEFAULT_COAL,
                     **kwargs) -> dict:
    """:func:`bulk_density` for seeds ``seed`` … ``seed + seeds − 1`` (``kwargs`` passed on);
    returns ``{"table", "summary", "results"}`` and, with ``out``, writes ``bulk_density.csv``
    (per seed), ``bulk_density.json`` and ``bulk_density.png``. The summary's
    ``bulk_density_std_kg_m3`` is the seeds' standard deviation and ``bulk_density_sem_kg_m3``
    its standard error (over √seeds; for one seed the sub-volumes' standard error)."""
    seeds = check_range("seeds", seeds, 1, 100, integer=True)
    seed = check_range("seed", seed, 0, 2**32 - 1 - seeds, integer=True)
    coal = load_coal(coal) if isinstance(coal, str) else coal
    t0 = time.perf_counter()
    results = [bulk_density(coal, seed=seed + k, **kwargs) for k in range(seeds)]
    table = pd.DataFrame([{k: v for k, v in r.to_dict().items() if k not in ("sub_fractions", "measure_lo",
                                                                            "measure_hi", "splits", "method")}
                          for r in results])
    rho = table["bulk_density"].to_numpy()
    phi = table["solid_fraction"].to_numpy()
    sd = float(rho.std(ddof=1)) if seeds > 1 else 0.0
    sem = sd / math.sqrt(seeds) if seeds > 1 else float(results[0].bulk_density_sem)
    r0 = results[0]
    summary = {
        "test": "bulk density (poured box)", "coal": coal.name, "shape": coal.shape,
        "rolling_model": coal.rolling_model, "coal_coal": dataclasses.asdict(coal.coal_coal),
        "coal_steel": dataclasses.asdict(coal.coal_steel), "particles": r0.n_particles, "radius_m": r0.radius,
        "radius_spread": r0.radius_spread, "particle_density_kg_m3": r0.particle_density,
        "youngs_modulus_coal_Pa": r0.youngs_modulus, "seeds": [r.seed for r in results],
        "bulk_density_kg_m3": float(rho.mean()), "bulk_density_std_kg_m3": sd, "bulk_density_sem_kg_m3": sem,
        "bulk_densities_kg_m3": rho.tolist(), "solid_fraction": float(phi.mean()),
        "solid_fraction_std": float(phi.std(ddof=1)) if seeds > 1 else 0.0,
        "solid_fractions": phi.tolist(), "sub_volume_sem_solid_fraction": [r.solid_fraction_sem for r in results],
        "sub_volume_splits": list(r0.splits), "sub_fractions": [r.sub_fractions for r in results],
        "box_side_m": r0.box_side, "margin_diameters": r0.margin_diameters, "cloud_fraction": r0.cloud_fraction,
        "measured_volume_m3": [r.measured_volume for r in results], "settled": [r.settled for r in results],
        "assumed_bulk_density_kg_m3": ASSUMED_BULK_DENSITY, "measurement": r0.method,
        "dt_s": r0.dt, "code_version": code_version(), "wall_time_s": time.perf_counter() - t0,
    }
    d = out_dir(out)
    if d is not None:
        table.to_csv(d / "bulk_density.csv", index=False, float_format="%.6g")
        write_json(d / "bulk_density.json", summary)
        _plot(d / "bulk_density.png", results, summary)
    return {"table": table, "summary": summary, "results": results}


def _plot(path, results, summary) -> None:
    fig = figure(10.0, 4.2)
    ax, bx = fig.subplots(1, 2, width_ratios=(1.4, 1))
    r = results[0]
    pos = r.positions
    slab = np.abs(pos[:, 1]) < 2.0 * r.radius
    mm = 1e3
    ax.scatter(pos[slab, 0] * mm, pos[slab, 2] * mm, s=4, color="0.55", label="particle centres, |y| < d")
    lo, hi = r.measure_lo, r.measure_hi
    ax.plot(np.array([lo[0], hi[0], hi[0], lo[0], lo[0]]) * mm, np.array([lo[2], lo[2], hi[2], hi[2], lo[2]]) * mm,
            "r-", label=f"measurement volume: phi = {r.solid_fraction:.4f}")
    ax.axhline(r.bed_height * mm, color="tab:blue", ls=":", lw=1, label="free surface (lowest column top)")
    h = 0.5 * r.box_side * mm
    ax.plot([-h, -h, h, h], [r.bed_height * mm * 1.3, 0, 0, r.bed_height * mm * 1.3], "k-", lw=1.5)
    ax.set_ylim(-20.0, r.bed_height * mm * 1.5)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_title(f"Poured bed, seed {r.seed}: {r.n_particles} x {r.shape} ({r.coal}, {r.rolling_model} rolling)",
                 fontsize=9)
    ax.legend(fontsize=7, loc="upper center")
    seeds = summary["seeds"]
    bx.errorbar(range(len(seeds)), summary["bulk_densities_kg_m3"],
                yerr=np.array(summary["sub_volume_sem_solid_fraction"]) * summary["particle_density_kg_m3"],
                fmt="o", color="tab:blue", capsize=3, label="per seed (sub-volume standard error)")
    bx.axhline(summary["bulk_density_kg_m3"], color="tab:blue", lw=1,
               label=f"mean {summary['bulk_density_kg_m3']:.0f} +- {summary['bulk_density_std_kg_m3']:.0f} kg/m3")
    bx.axhline(ASSUMED_BULK_DENSITY, color="k", ls="--", lw=1, label=f"assumed until now {ASSUMED_BULK_DENSITY:g}")
    bx.set_xticks(range(len(seeds)), [str(s) for s in seeds])
    bx.set_xlabel("seed")
    bx.set_ylabel("loose bulk density (kg/m3)")
    rho = summary["bulk_densities_kg_m3"]
    bx.set_ylim(min(rho) - 40.0, max(max(rho), ASSUMED_BULK_DENSITY) + 25.0)
    bx.legend(fontsize=7, loc="center right")
    fig.savefig(path, dpi=120)
