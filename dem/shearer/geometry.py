"""Shearer geometry: the loading-mode convention, the parametric drum mesh, the static parts.

Coordinates (docs/design.md §3): x = haulage (+x), y = drum axis pointing into the coal (face at
y = 0, end plate at y = B), z up, floor z = 0, conveyor on the −y side. Units: m, rad/s.

Loading mode — the one place it is defined
------------------------------------------
Angles about the drum axis are measured by the right-hand rule about +y from +z:
a point at angle ψ and radius r sits at ``centre + r·(sin ψ, ·, cos ψ)``, so ψ = 0 is the
top of the drum and ψ = 90° the face side (+x, facing the uncut coal). The drum turns with
ω = s·Ω·ŷ (Ω = 2π·rpm/60 > 0, s = :func:`rotation_sign`). The face-side point r·x̂ moves
with ω × r·x̂ = s·Ω·r·(ŷ × x̂) = −s·Ω·r·ẑ, hence

* **ejection** (the face side moves up):   s = −1, ω along −y;
* **pushing**  (the face side moves down): s = +1, ω along +y.

A vane is the helicoid ψ = ψ0 + χ·2π·y/S (lead S; χ = +1 a right-hand, χ = −1 a
left-hand helix). Seen from the ground at a fixed angle ψ*, the vane surface sits at
y(t) = (ψ* − ψ0 − sΩt)·S/(2πχ): it sweeps axially at dy/dt = −s·χ·Ω·S/(2π), and it pushes
the coal in front of it that way (a screw conveyor). Conveying towards the conveyor
(−y) needs s·χ = +1, i.e. χ = s:

* **ejection**: left-hand vanes;  **pushing**: right-hand vanes
  (:func:`vane_hand`; the vanes are right-handed exactly when ω points into the coal).

``tests/dem/test_shearer_geometry.py`` checks this kinematically on the mesh: on every
vane face that the rotation drives into the coal (outward normal n with v·n > 0,
v = ω × r), n points towards −y. See ``docs/loading_modes.md``.

The drum mesh
-------------
Barrel (capped cylinder of diameter Dg over y ∈ [0, B − t_e/2]), Z vanes (thick helicoid
strips from inside the barrel to Dy/2 over y ∈ [0, B − t_e/2], normal thickness t, lead
S = πDy·tanα), end plate (disc of diameter Dy and thickness t_e at y ∈ [B − t_e, B]),
picks (tapered square bits) on the vane tips and the end-plate rim. Each component is a
closed, outward-oriented shell; vane roots and ends are buried in the barrel and end
plate, so no two components share a face. At radius r a vane occupies, at fixed y, the
angular band ψ0 + χ2πy/S ± t/(2 S r)·√((2πr)² + S²) (half its axial thickness t/cos β(r)
turned into angle; tan β(r) = S/(2πr)), which is exactly normal thickness t on the
cylinder of radius r. Adjacent vanes, S/Z apart axially, are therefore (S/Z)·cos β(r) − t
apart normal to their faces; the gap is smallest at the barrel (config.DrumConfig
.vane_clearance), where validation requires it to be positive.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..geometry.mesh import MeshTopology, box_mesh, cylinder_mesh
from .config import LOADING_MODES, ShearerConfig

__all__ = [
    "AXIS",
    "rotation_sign",
    "vane_hand",
    "hand_sign",
    "angular_velocity",
    "haulage_velocity",
    "radial",
    "DrumMesh",
    "drum_mesh",
    "ranging_arm_mesh",
    "conveyor_mesh",
    "floor_mesh",
    "coal_wall_mesh",
    "static_extent_x",
]

AXIS = np.array([0.0, 1.0, 0.0])  # the drum axis, pointing into the coal


# --------------------------------------------------------------------------- loading mode


def _check_mode(loading_mode: str) -> str:
    if loading_mode not in LOADING_MODES:
        raise ValueError(f"loading_mode must be one of {', '.join(LOADING_MODES)}, got {loading_mode!r}")
    return loading_mode


def rotation_sign(loading_mode: str) -> int:
    """Sign s of the drum's angular velocity ω = s·Ω·ŷ: −1 for ejection (the face side,
    +x, moves up), +1 for pushing (it moves down)."""
    return -1 if _check_mode(loading_mode) == "ejection" else +1


def vane_hand(loading_mode: str) -> str:
    """Hand of the helical vanes that convey towards the conveyor (−y) for this mode:
    ``"left"`` for ejection, ``"right"`` for pushing (χ = s, see the module docstring)."""
    return "right" if rotation_sign(loading_mode) > 0 else "left"


def hand_sign(hand: str) -> int:
    """χ = +1 for a right-hand helix, −1 for a left-hand one (ψ = ψ0 + χ·2π·y/S)."""
    if hand not in ("left", "right"):
        raise ValueError(f"hand must be 'left' or 'right', got {hand!r}")
    return 1 if hand == "right" else -1


def angular_velocity(cfg: ShearerConfig) -> np.ndarray:
    """The drum's angular velocity vector (rad/s): rotation_sign · 2π·rpm/60 · ŷ."""
    return rotation_sign(cfg.loading_mode) * cfg.drum.omega * AXIS


def haulage_velocity(cfg: ShearerConfig) -> np.ndarray:
    """The drum's haulage velocity vector (m/s), along +x."""
    return np.array([cfg.haulage_velocity, 0.0, 0.0])


def radial(psi: np.ndarray | float) -> np.ndarray:
    """Unit radial vector(s) (…, 3) at angle ψ (rad) about +y from +z: (sin ψ, 0, cos ψ)."""
    psi = np.asarray(psi, dtype=np.float64)
    return np.stack([np.sin(psi), np.zeros_like(psi), np.cos(psi)], axis=-1)


# --------------------------------------------------------------------------- helpers


def _block_surface(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed boundary of a structured block of points ``P`` (ni, nj, nk, 3), nk == 2 or
    ni == 2 (every point on the boundary). Returns (vertices, triangles, face label per
    triangle: 0/1 = i first/last, 2/3 = j, 4/5 = k), oriented outward."""
    ni, nj, nk = P.shape[:3]
    idx = np.arange(ni * nj * nk).reshape(ni, nj, nk)
    tris, labels = [], []

    def quads(a, b, c, d, label, flip):
        q = np.stack([a.ravel(), b.ravel(), c.ravel(), d.ravel()], axis=1)
        t = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
        if flip:
            t = t[:, ::-1]
        tris.append(t)
        labels.append(np.full(t.shape[0], label))

    for end, flip in ((0, True), (-1, False)):
        s = idx[end]  # (nj, nk): normal ∂j × ∂k = +∂i
        quads(s[:-1, :-1], s[1:, :-1], s[1:, 1:], s[:-1, 1:], 0 if end == 0 else 1, flip)
        s = idx[:, end, :]  # (ni, nk): quads in (k, i) order, normal ∂k × ∂i = +∂j
        quads(s[:-1, :-1], s[:-1, 1:], s[1:, 1:], s[1:, :-1], 2 if end == 0 else 3, flip)
        s = idx[:, :, end]  # (ni, nj): normal ∂i × ∂j = +∂k
        quads(s[:-1, :-1], s[1:, :-1], s[1:, 1:], s[:-1, 1:], 4 if end == 0 else 5, flip)
    v = P.reshape(-1, 3)
    t = np.concatenate(tris)
    lab = np.concatenate(labels)
    p = v[t]
    if np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() < 0:  # inward: flip all
        t = t[:, ::-1]
    return v, t, lab


def _merge(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    vs, ts, off = [], [], 0
    for v, t in parts:
        vs.append(v)
        ts.append(t + off)
        off += v.shape[0]
    return np.concatenate(vs), np.concatenate(ts)


def _vane_half_width(cfg: ShearerConfig, r: np.ndarray) -> np.ndarray:
    """Half the angular width (rad) of a vane at radius r (clamped to the barrel radius
    inside the barrel): t·√((2πr)² + S²)/(2·S·r)."""
    d = cfg.drum
    S = d.lead
    rr = np.maximum(r, 0.5 * d.barrel_diameter)
    return d.vane_thickness * np.hypot(2 * np.pi * rr, S) / (2.0 * S * rr)


def _pick_block(base: np.ndarray, e_r: np.ndarray, e_t: np.ndarray, r_root: float, r_tip: float,
                size: float, tip_ratio: float) -> np.ndarray:
    """(2, 2, 2, 3) points of a tapered square pick along ``e_r`` from ``base`` (on the axis)."""
    P = np.empty((2, 2, 2, 3))
    for i, (r, w) in enumerate(((r_root, size), (r_tip, size * tip_ratio))):
        for j in range(2):
            for k in range(2):
                P[i, j, k] = base + r * e_r + (j - 0.5) * w * e_t + (k - 0.5) * w * AXIS
    return P


# --------------------------------------------------------------------------- drum


@dataclass(frozen=True)
class DrumMesh:
    """The drum as one rigid triangle mesh (m), with labels per triangle.

    ``component[i]`` indexes ``component_names`` ("barrel", "vane0"…, "end_plate",
    "pick"); ``helicoid[i]`` marks the triangles of the vanes' two helicoidal faces.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    component: np.ndarray
    component_names: tuple[str, ...]
    helicoid: np.ndarray
    center: np.ndarray
    axis: np.ndarray = field(default_factory=lambda: AXIS.copy())

    def select(self, name: str) -> np.ndarray:
        """Boolean mask of the triangles of component ``name`` (e.g. "vane0", "pick")."""
        return self.component == self.component_names.index(name)

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])


def drum_mesh(cfg: ShearerConfig, center: tuple[float, float, float] | np.ndarray | None = None) -> DrumMesh:
    """The drum mesh at t = 0 in the world frame: axis along y through ``center`` (default
    ``cfg.drum_center``; its y is the drum's mid-width), face end at y = center_y − B/2."""
    d, p, m = cfg.drum, cfg.picks, cfg.mesh
    c = np.asarray(cfg.drum_center if center is None else center, dtype=np.float64)
    origin = c - 0.5 * d.width * AXIS  # on the axis, at the face end
    Ry, Rg, S, B, te = 0.5 * d.vane_diameter, 0.5 * d.barrel_diameter, d.lead, d.width, d.end_plate_thickness
    chi = hand_sign(vane_hand(cfg.loading_mode))
    y_end = B - 0.5 * te  # vanes and barrel end inside the end plate
    names: list[str] = []
    pieces: list[tuple[np.ndarray, np.ndarray]] = []
    comp: list[np.ndarray] = []
    heli: list[np.ndarray] = []

    def add(name: str, v: np.ndarray, t: np.ndarray, helicoid: np.ndarray | None = None) -> None:
        if name not in names:
            names.append(name)
        pieces.append((v + origin, t))
        comp.append(np.full(t.shape[0], names.index(name)))
        heli.append(np.zeros(t.shape[0], bool) if helicoid is None else helicoid)

    # barrel
    nb = m.barrel_segments
    n_axial = max(1, math.ceil(y_end / (4.0 * 2 * math.pi * Rg / nb)))
    v, t = cylinder_mesh((0.0, 0.5 * y_end, 0.0), AXIS, Rg, y_end, n_segments=nb, capped=True, n_axial=n_axial)
    add("barrel", v, t)

    # vanes: block (u along y, rings in r, two faces σ = ∓1)
    nu = max(4, math.ceil(y_end / S * m.segments_per_turn))
    y = np.linspace(0.0, y_end, nu + 1)
    r_root = 0.9 * Rg * math.cos(math.pi / nb)  # buried inside the faceted barrel
    r = np.concatenate([[r_root], np.linspace(Rg, Ry, m.vane_radial_divisions + 1)])
    hw = _vane_half_width(cfg, r)
    for k in range(d.n_vanes):
        psi0 = 2.0 * math.pi * k / d.n_vanes
        psi = (psi0 + chi * 2.0 * math.pi * y / S)[:, None, None] + np.array([-1.0, 1.0])[None, None, :] * hw[None, :, None]
        P = r[None, :, None, None] * radial(psi)  # (nu+1, nr, 2, 3)
        P[..., 1] = y[:, None, None]
        v, t, lab = _block_surface(P)
        add(f"vane{k}", v, t, helicoid=lab >= 4)

    # end plate
    v, t = cylinder_mesh((0.0, B - 0.5 * te, 0.0), AXIS, Ry, te, n_segments=m.end_plate_segments, capped=True)
    add("end_plate", v, t)

    # picks: radial tapered bits, roots buried in the vane tip / end plate rim
    root = Ry - min(0.5 * d.vane_height, p.size)
    w_tip = p.size * p.tip_ratio
    tip = math.sqrt((Ry + p.protrusion) ** 2 - 0.5 * w_tip**2)  # tip corners on the cutting circle
    if p.per_vane > 0:
        ya, yb = 0.6 * p.size, B - te - 0.6 * p.size
        dy = (yb - ya) / p.per_vane
        for k in range(d.n_vanes):
            psi0 = 2.0 * math.pi * k / d.n_vanes
            for j in range(p.per_vane):
                yj = ya + (j + (k + 0.5) / d.n_vanes) * dy  # staggered from vane to vane
                ps = psi0 + chi * 2.0 * math.pi * yj / S
                e_r = radial(ps)
                e_t = np.array([math.cos(ps), 0.0, -math.sin(ps)])
                v, t, _ = _block_surface(_pick_block(yj * AXIS, e_r, e_t, root, tip, p.size, p.tip_ratio))
                add("pick", v, t)
    for j in range(p.end_plate):
        ps = 2.0 * math.pi * (j + 0.5) / p.end_plate
        e_r = radial(ps)
        e_t = np.array([math.cos(ps), 0.0, -math.sin(ps)])
        base = (B - 0.5 * te) * AXIS
        v, t, _ = _block_surface(_pick_block(base, e_r, e_t, root, tip, p.size, p.tip_ratio))
        add("pick", v, t)

    v, t = _merge(pieces)
    topo = MeshTopology(v, t, name="drum")  # validates: no degenerate triangles
    return DrumMesh(topo.vertices, topo.triangles, np.concatenate(comp), tuple(names), np.concatenate(heli), c)


# --------------------------------------------------------------------------- static parts


def static_extent_x(cfg: ShearerConfig) -> tuple[float, float]:
    """x range (m) of the conveyor and floor: from behind the drum and arm to past the wall."""
    xc = cfg.drum_center[0]
    lo = min(xc - cfg.cutting_radius, xc - cfg.ranging_arm.length) - cfg.floor.margin
    hi = cfg.coal_wall_bounds[1][0] + cfg.floor.margin
    return lo, hi


def ranging_arm_mesh(cfg: ShearerConfig) -> tuple[np.ndarray, np.ndarray]:
    """Box beside the drum's face end (y < 0), centred on the axis height, from
    ``ranging_arm.length`` behind the axis to half its height ahead of it (m)."""
    a = cfg.ranging_arm
    xc, _, zc = cfg.drum_center
    return box_mesh((xc - a.length, -a.clearance - a.thickness, zc - 0.5 * a.height),
                    (xc + 0.5 * a.height, -a.clearance, zc + 0.5 * a.height))


def cowl_mesh(cfg: ShearerConfig) -> tuple[np.ndarray, np.ndarray]:
    """The cowl (``cfg.cowl``): a plate of thickness ``cowl.thickness`` on the cylinder
    ``cowl.clearance`` outside the pick-tip circle, behind the drum between the edges of
    :attr:`ShearerConfig.cowl_edges`, over the drum width (y from 0 to B); closed, normals outward (m)."""
    c = cfg.cowl
    xc, _, zc = cfg.drum_center
    lo, hi = cfg.cowl_edges
    n = max(4, math.ceil((hi - lo) / (2.0 * math.pi / cfg.mesh.barrel_segments)))
    psi = np.linspace(lo, hi, n + 1)
    r_in = cfg.cutting_radius + c.clearance
    radii = np.array([r_in, r_in + c.thickness])
    ys = np.array([0.0, cfg.drum.width])
    P = np.empty((n + 1, 2, 2, 3))
    P[..., 0] = xc + radii[None, None, :] * np.sin(psi)[:, None, None]
    P[..., 1] = ys[None, :, None]
    P[..., 2] = zc + radii[None, None, :] * np.cos(psi)[:, None, None]
    v, t, _ = _block_surface(P)
    return v, t


def conveyor_mesh(cfg: ShearerConfig) -> tuple[np.ndarray, np.ndarray]:
    """Armoured face conveyor along x: near sidewall (outer face at y = −gap), pan (its top,
    the groove floor, at pan_height) and far sidewall (outer face at y = −gap − width)."""
    c = cfg.conveyor
    x0, x1 = static_extent_x(cfg)
    y_near, y_far, ts = -c.gap, -c.gap - c.width, c.sidewall_thickness
    return _merge([
        box_mesh((x0, y_near - ts, 0.0), (x1, y_near, c.sidewall_height)),
        box_mesh((x0, y_far + ts, c.pan_height - c.pan_thickness), (x1, y_near - ts, c.pan_height)),
        box_mesh((x0, y_far, 0.0), (x1, y_far + ts, c.far_sidewall_height)),
    ])


def floor_mesh(cfg: ShearerConfig) -> tuple[np.ndarray, np.ndarray]:
    """Floor z = 0 (normal +z) under everything, tiled at about ``mesh.floor_tile``."""
    x0, x1 = static_extent_x(cfg)
    y0 = -cfg.conveyor.gap - cfg.conveyor.width - cfg.floor.margin
    y1 = cfg.coal_wall.depth + cfg.floor.margin
    nx = max(1, math.ceil((x1 - x0) / cfg.mesh.floor_tile))
    ny = max(1, math.ceil((y1 - y0) / cfg.mesh.floor_tile))
    xs, ys = np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    v = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    idx = np.arange(X.size).reshape(nx + 1, ny + 1)
    a, b, cc, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    t = np.concatenate([np.stack([a, b, cc], 1), np.stack([a, cc, d], 1)])  # ccw in (x, y): normal +z
    return v, t


def coal_wall_mesh(cfg: ShearerConfig) -> tuple[np.ndarray, np.ndarray]:
    """The coal wall's bounding box (for viewing only; the bonded wall is particles)."""
    lo, hi = cfg.coal_wall_bounds
    return box_mesh(lo, hi)
