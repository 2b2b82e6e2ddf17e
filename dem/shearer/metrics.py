"""Loading metrics of the shearer scenario (DESIGN §4) as pure numpy functions.

Every function takes plain arrays (positions (n, 3) m, velocities (n, 3) m/s, masses (n,)
kg, times (k,) s) and a resolved :class:`~dem.shearer.config.ShearerConfig` where geometry
is needed; none runs the DEM. Coordinates as in :mod:`dem.shearer.geometry`: x haulage,
y the drum axis into the coal (face y = 0, end plate y = B), z up (floor z = 0), conveyor
on the −y side. The drum centre at time t is ``cfg.drum_center + haulage_velocity·t·x̂``.

Zones (:class:`Zones`, :func:`classify`; all bounds inclusive unless stated, any x):

* ``conveyor`` — the groove: y between the inner faces of the far and near sidewalls,
  −gap − width + t_s ≤ y ≤ −gap − t_s, and z ≤ ``zones.conveyor_height``.
* ``gap`` — between the face and the near sidewall's outer face, −gap < y < 0 (open),
  and z ≤ ``zones.conveyor_height`` (the same top as the conveyor zone: coal higher up
  is in flight, not lying in the gap).
* ``drum_track`` — the cut slot behind the drum (the seed's "goaf"): 0 ≤ y ≤ B,
  x ≤ x_c(t) (at or behind the drum axis) and z ≤ the cutting height (top of the
  pick-tip circle, z_c + R_c). Coal still inside the drum behind its axis counts here.
* ``other`` — everything else (in flight, on a sidewall top, ahead of the drum, …).

The first three are disjoint in y, so the order of the tests does not matter.

Excavated particles (DESIGN §3.3, :func:`excavated`): lost all their bonds (having had at
least one at creation) or moved more than one diameter from where they were created.
Mass-based figures use ``masses``; passing ``masses=None`` counts particles instead (the
seed's definition; equal to the mass figure for a monodisperse wall).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .config import ShearerConfig

__all__ = [
    "CONVEYOR",
    "GAP",
    "DRUM_TRACK",
    "OTHER",
    "ZONE_NAMES",
    "Zones",
    "classify",
    "excavated",
    "zone_masses",
    "loading_rate",
    "loading_rate_count",
    "steady_loading_rate",
    "drum_center_at",
    "in_blade_envelope",
    "axial_velocity",
    "time_average",
    "section_loading_rate",
    "envelope_volumes",
    "filling_rate",
]

CONVEYOR, GAP, DRUM_TRACK, OTHER = 0, 1, 2, 3
ZONE_NAMES = ("conveyor", "gap", "drum_track", "other")


# --------------------------------------------------------------------------- zones


@dataclass(frozen=True)
class Zones:
    """Zone bounds (m) and the drum's haulage (x_c(t) = x0 + v·t, m and m/s)."""

    conveyor_y: tuple[float, float]  # inner faces of the far and near sidewalls
    conveyor_height: float
    gap_y: tuple[float, float]  # open interval (−gap, 0)
    gap_height: float
    track_y: tuple[float, float]  # (0, B)
    track_height: float  # cutting height: top of the pick-tip circle
    drum_x0: float  # drum axis x at t = 0
    haulage_velocity: float  # m/s along +x

    @classmethod
    def from_config(cls, cfg: ShearerConfig) -> "Zones":
        c = cfg.conveyor
        h = cfg.zones.conveyor_height
        y_near, y_far, ts = -c.gap, -c.gap - c.width, c.sidewall_thickness
        xc, _, zc = cfg.drum_center
        return cls(
            conveyor_y=(y_far + ts, y_near - ts),
            conveyor_height=h,
            gap_y=(-c.gap, 0.0),
            gap_height=h,
            track_y=(0.0, cfg.drum.width),
            track_height=zc + cfg.cutting_radius,
            drum_x0=xc,
            haulage_velocity=cfg.haulage_velocity,
        )

    def drum_x(self, t: float) -> float:
        """x of the drum axis at time t (s), m."""
        return self.drum_x0 + self.haulage_velocity * t


def classify(zones: Zones, positions: np.ndarray, t: float) -> np.ndarray:
    """Zone code (int8: CONVEYOR, GAP, DRUM_TRACK, OTHER) of each particle centre at time t (s)."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    code = np.full(p.shape[0], OTHER, dtype=np.int8)
    cy0, cy1 = zones.conveyor_y
    code[(y >= cy0) & (y <= cy1) & (z <= zones.conveyor_height)] = CONVEYOR
    gy0, gy1 = zones.gap_y
    code[(y > gy0) & (y < gy1) & (z <= zones.gap_height)] = GAP
    ty0, ty1 = zones.track_y
    code[(y >= ty0) & (y <= ty1) & (x <= zones.drum_x(t)) & (z <= zones.track_height)] = DRUM_TRACK
    return code


# --------------------------------------------------------------------------- excavation and shares


def excavated(origin_positions: np.ndarray, positions: np.ndarray, radii: np.ndarray | float,
              n_bonds_intact: np.ndarray, n_bonds_initial: np.ndarray) -> np.ndarray:
    """Bool mask (DESIGN §3.3): lost all bonds (had ≥ 1 at creation, none intact now) or
    moved more than one diameter (2·radius, m) from its creation position (m)."""
    o = np.asarray(origin_positions, dtype=np.float64).reshape(-1, 3)
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    d = np.linalg.norm(p - o, axis=1)
    r = np.broadcast_to(np.asarray(radii, dtype=np.float64), d.shape)
    b0 = np.asarray(n_bonds_initial)
    b = np.asarray(n_bonds_intact)
    return ((b0 >= 1) & (b <= 0)) | (d > 2.0 * r)


def _weights(masses: np.ndarray | float | None, n: int) -> np.ndarray:
    if masses is None:
        return np.ones(n)
    return np.broadcast_to(np.asarray(masses, dtype=np.float64), (n,))


def zone_masses(zone_codes: np.ndarray, masses: np.ndarray | None, excavated: np.ndarray) -> dict[str, float]:
    """``{zone name: kg}`` over excavated particles only (they sum to the excavated mass);
    counts if ``masses`` is None."""
    codes = np.asarray(zone_codes)
    w = _weights(masses, codes.shape[0]) * np.asarray(excavated, dtype=bool)
    sums = np.bincount(codes.astype(np.intp), weights=w, minlength=len(ZONE_NAMES))
    return {name: float(sums[k]) for k, name in enumerate(ZONE_NAMES)}


def loading_rate(zone_codes: np.ndarray, masses: np.ndarray | None, excavated: np.ndarray) -> float:
    """Loading rate, %: excavated mass in the conveyor zone / all excavated mass × 100
    (particle count if ``masses`` is None). 0 when nothing is excavated (nothing loaded)."""
    zm = zone_masses(zone_codes, masses, excavated)
    total = sum(zm.values())
    return 100.0 * zm["conveyor"] / total if total > 0 else 0.0


def loading_rate_count(zone_codes: np.ndarray, excavated: np.ndarray) -> float:
    """The seed's count-based loading rate, %: excavated particles in the conveyor / all excavated."""
    return loading_rate(zone_codes, None, excavated)


# --------------------------------------------------------------------------- steady loading rate


def _slope(t: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope dy/dt of a line through (t, y)."""
    tc = t - t.mean()
    den = float(tc @ tc)
    return float(tc @ (y - y.mean())) / den if den > 0 else math.nan


def steady_loading_rate(times: np.ndarray, conveyor_mass: np.ndarray, excavated_mass: np.ndarray,
                        window: tuple[float, float], tol: float = 10.0) -> tuple[float, bool, dict[str, Any]]:
    """Steady loading rate, %: conveyor inflow (kg/s) over excavation rate (kg/s) × 100,
    each the least-squares slope of its cumulative series (kg vs s) over the samples with
    t0 ≤ t ≤ t1 (``window`` = (t0, t1), s).

    Steadiness: the window is split at its time midpoint and the same ratio is computed in
    each half; the window is steady when the excavation rate is positive overall and in both
    halves and the two half-window ratios agree within ``tol`` percentage points.

    Returns ``(value, steady, info)``; ``info`` holds the rates, the half-window ratios and a
    ``reason`` when not steady. Fewer than 2 samples in the window, or no positive excavation
    rate, gives NaN (steady False); fewer than 2 samples in either half gives the value but
    steady False (the test cannot be made).
    """
    t = np.asarray(times, dtype=np.float64).ravel()
    mc = np.asarray(conveyor_mass, dtype=np.float64).ravel()
    me = np.asarray(excavated_mass, dtype=np.float64).ravel()
    if not (t.shape == mc.shape == me.shape):
        raise ValueError(f"times, conveyor_mass and excavated_mass must have one length, got "
                         f"{t.shape[0]}, {mc.shape[0]}, {me.shape[0]}")
    t0, t1 = float(window[0]), float(window[1])
    sel = (t >= t0) & (t <= t1) & np.isfinite(t) & np.isfinite(mc) & np.isfinite(me)
    info: dict[str, Any] = {"window": (t0, t1), "n_samples": int(sel.sum()), "tol": tol,
                            "conveyor_rate": math.nan, "excavation_rate": math.nan,
                            "first_half": math.nan, "second_half": math.nan, "reason": ""}
    if sel.sum() < 2 or len(np.unique(t[sel])) < 2:
        info["reason"] = f"too few samples in the window [{t0}, {t1}] s: {int(sel.sum())} (need ≥ 2)"
        return math.nan, False, info
    ts, cs, es = t[sel], mc[sel], me[sel]
    rc, re = _slope(ts, cs), _slope(ts, es)
    info["conveyor_rate"], info["excavation_rate"] = rc, re
    if not re > 0:
        info["reason"] = f"no excavation in the window (rate {re:.3g} kg/s)"
        return math.nan, False, info
    value = 100.0 * rc / re

    tm = 0.5 * (t0 + t1)
    halves = []
    for m in (ts <= tm, ts >= tm):
        if m.sum() < 2 or len(np.unique(ts[m])) < 2:
            info["reason"] = "too few samples to test steadiness (need ≥ 2 in each half of the window)"
            return value, False, info
        e = _slope(ts[m], es[m])
        halves.append((100.0 * _slope(ts[m], cs[m]) / e) if e > 0 else math.nan)
    info["first_half"], info["second_half"] = halves
    if not all(np.isfinite(halves)):
        info["reason"] = "no excavation in one half of the window"
        return value, False, info
    if abs(halves[1] - halves[0]) > tol:
        info["reason"] = (f"half-window loading rates differ by {abs(halves[1] - halves[0]):.3g} "
                          f"percentage points (> {tol})")
        return value, False, info
    return value, True, info


# --------------------------------------------------------------------------- blade envelope


def drum_center_at(cfg: ShearerConfig, t: float) -> np.ndarray:
    """Drum centre at time t (s): ``cfg.drum_center + haulage_velocity·t·x̂``, m."""
    c = np.asarray(cfg.drum_center, dtype=np.float64).copy()
    c[0] += cfg.haulage_velocity * t
    return c


def in_blade_envelope(positions: np.ndarray, t: float, cfg: ShearerConfig) -> np.ndarray:
    """Bool mask of particle centres inside the blade envelope at time t (s): radial distance
    from the drum axis in [Dg/2, Dy/2] and 0 ≤ y ≤ B − t_e (the drum width less the end
    plate, the scene's ``blade_envelope`` region)."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    c = drum_center_at(cfg, t)
    d = cfg.drum
    r = np.hypot(p[:, 0] - c[0], p[:, 2] - c[2])
    return ((r >= 0.5 * d.barrel_diameter) & (r <= 0.5 * d.vane_diameter)
            & (p[:, 1] >= 0.0) & (p[:, 1] <= d.width - d.end_plate_thickness))


def axial_velocity(positions: np.ndarray, velocities: np.ndarray, t: float, cfg: ShearerConfig,
                   masses: np.ndarray | None = None) -> float:
    """Mean velocity towards the conveyor, −v_y (m/s, positive towards the conveyor), of the
    particles inside the blade envelope at time t (s); mass-weighted if ``masses`` is given.
    NaN if no particle is inside."""
    m = in_blade_envelope(positions, t, cfg)
    if not m.any():
        return math.nan
    vy = np.asarray(velocities, dtype=np.float64).reshape(-1, 3)[m, 1]
    w = _weights(masses, m.shape[0])[m]
    return float(-(w @ vy) / w.sum())


def time_average(times: np.ndarray, values: np.ndarray, window: tuple[float, float]) -> float:
    """Mean of the samples with t0 ≤ t ≤ t1 (``window``, s), ignoring NaN; NaN if none."""
    t = np.asarray(times, dtype=np.float64).ravel()
    v = np.asarray(values, dtype=np.float64).ravel()
    m = (t >= window[0]) & (t <= window[1]) & np.isfinite(v)
    return float(v[m].mean()) if m.any() else math.nan


# --------------------------------------------------------------------------- sections


def section_loading_rate(origin_y: np.ndarray, zone_codes: np.ndarray, masses: np.ndarray | None,
                         excavated: np.ndarray, depth: float, n_sections: int) -> list[float]:
    """Loading rate (%) per web-depth section: the wall split in y into ``n_sections`` of
    width depth/n (m) by each particle's origin y (m); section k holds y ∈ [k·w, (k+1)·w)
    (the last also y = depth); section 0 (nearest the face and the conveyor) first.
    Particles created outside [0, depth] are left out; NaN where a section has no
    excavated mass. Counts if ``masses`` is None."""
    oy = np.asarray(origin_y, dtype=np.float64).ravel()
    codes = np.asarray(zone_codes)
    w = _weights(masses, oy.shape[0]) * np.asarray(excavated, dtype=bool)
    inside = (oy >= 0.0) & (oy <= depth)
    k = np.clip(np.floor(oy / (depth / n_sections)), 0, n_sections - 1).astype(np.intp)
    tot = np.bincount(k[inside], weights=w[inside], minlength=n_sections)
    conv = np.bincount(k[inside], weights=(w * (codes == CONVEYOR))[inside], minlength=n_sections)
    return [100.0 * c / s if s > 0 else math.nan for c, s in zip(conv, tot)]


# --------------------------------------------------------------------------- filling rate


def _vane_area_per_length(cfg: ShearerConfig) -> float:
    """Cross-section area (m², normal to the axis) of all Z vanes in the annulus Rg..Ry.

    At radius r a vane spans the angle t·√((2πr)² + S²)/(S·r) (geometry module docstring),
    so its area per unit axial length is (t/S)·∫ √((2πr)² + S²) dr over [Rg, Ry]."""
    d = cfg.drum
    S, th, a = d.lead, d.vane_thickness, 2.0 * math.pi

    def prim(r: float) -> float:  # ∫ √(a²r² + S²) dr
        return 0.5 * r * math.hypot(a * r, S) + S * S / (2.0 * a) * math.asinh(a * r / S)

    return d.n_vanes * th / S * (prim(0.5 * d.vane_diameter) - prim(0.5 * d.barrel_diameter))


def envelope_volumes(cfg: ShearerConfig) -> dict[str, float]:
    """Free volume V_c (m³) of each drum half: the annulus between barrel (Dg/2) and vane
    tips (Dy/2), less the vanes' volume (exact for the modelled helicoid plates of normal
    thickness t), over the half's axial length. Halves split the width at y = B/2:
    ``conveying`` y ∈ [0, B/2], ``input`` y ∈ [B/2, B − t_e] (the end plate excluded)."""
    d = cfg.drum
    area = math.pi * 0.25 * (d.vane_diameter**2 - d.barrel_diameter**2) - _vane_area_per_length(cfg)
    half = 0.5 * d.width
    return {"input": area * max(0.0, half - d.end_plate_thickness), "conveying": area * half}


def filling_rate(positions: np.ndarray, t: float, cfg: ShearerConfig, masses: np.ndarray,
                 bulk_density: float | None = None) -> dict[str, float]:
    """Filling rate per drum half (seed Eq. 3), %: η = (M/ρ_bulk)/V_c × 100, M the mass (kg)
    of the particles whose centres lie in the blade envelope in that half at time t (s),
    ρ_bulk (kg/m³, default ``cfg.metrics.bulk_density``) and V_c from :func:`envelope_volumes`.

    Halves split the drum width at y = B/2: the **input** half (B/2 < y, the end-plate /
    coal-wall side where coal enters) and the **conveying** half (y ≤ B/2, next to the
    conveyor)."""
    rho = cfg.metrics.bulk_density if bulk_density is None else float(bulk_density)
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    env = in_blade_envelope(p, t, cfg)
    w = _weights(masses, p.shape[0])
    upper = p[:, 1] > 0.5 * cfg.drum.width
    vols = envelope_volumes(cfg)
    out = {}
    for name, m in (("input", env & upper), ("conveying", env & ~upper)):
        v = vols[name]
        out[name] = 100.0 * float(w[m].sum()) / rho / v if v > 0 else math.nan
    return out
