"""Loading metrics of the shearer scenario (docs/design.md §4) as pure numpy functions.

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

Excavated particles (docs/design.md §3.3, :func:`excavated`): lost all their bonds (having had at
least one at creation) or moved more than one diameter from where they were created.
Mass-based figures use ``masses``; passing ``masses=None`` counts particles instead (the
seed's definition; equal to the mass figure for a monodisperse wall).

The loading rate (docs/design.md §4) counts the **cut** coal — origin inside the envelope the cutting
circle has swept (:func:`in_swept_envelope`), plus crushed fines — by its **fate** once it
leaves the drum's reach (:func:`update_fates`: conveyor, gap, drum track, other, crushed),
over a steady window, with a batch-means interval and a trend test
(:func:`steady_fate_rate`).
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
    "inflow_loading_rate",
    "FATE_NONE",
    "CRUSHED",
    "FATE_NAMES",
    "swept_distance",
    "in_swept_envelope",
    "within_reach",
    "update_fates",
    "fate_totals",
    "steady_fate_rate",
    "section_share",
    "scale_numbers",
    "drum_center_at",
    "in_blade_envelope",
    "axial_velocity",
    "time_average",
    "envelope_volumes",
    "filling_rate",
]

CONVEYOR, GAP, DRUM_TRACK, OTHER = 0, 1, 2, 3
ZONE_NAMES = ("conveyor", "gap", "drum_track", "other")
FATE_NONE, CRUSHED = -1, 4  # no fate yet; crushed fines (taken out of the run at a pick)
FATE_NAMES = ZONE_NAMES + ("crushed",)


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
    """Bool mask (docs/design.md §3.3): lost all bonds (had ≥ 1 at creation, none intact now) or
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


# --------------------------------------------------------------------------- cut coal and its fate


def swept_distance(cfg: ShearerConfig, positions: np.ndarray, t: float) -> np.ndarray:
    """Distance (m) in the x–z plane from each point to the path the drum axis has travelled up
    to time t (s): hypot(max(x − x_c(t), 0), z − z_c). A point is inside the envelope swept by
    the cutting circle by time t when this is below the cutting radius R_c (for 0 ≤ y ≤ B)."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    c = drum_center_at(cfg, t)
    return np.hypot(np.maximum(p[:, 0] - c[0], 0.0), p[:, 2] - c[2])


def in_swept_envelope(cfg: ShearerConfig, positions: np.ndarray, t: float,
                      radii: np.ndarray | float = 0.0) -> np.ndarray:
    """Bool mask: particles (origin positions, m; ``radii``, m) that reach into the envelope the
    cutting circle has swept by time t (s) — swept distance below R_c + radius — over the web
    depth 0 ≤ y ≤ B: the coal the drum has really cut. A lump is indivisible: one the pick
    circle passes through is cut (the same rule removes the pocket at t = 0)."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    return ((swept_distance(cfg, p, t) < cfg.cutting_radius + np.asarray(radii, dtype=np.float64))
            & (p[:, 1] >= 0.0) & (p[:, 1] <= cfg.drum.width))


def within_reach(cfg: ShearerConfig, positions: np.ndarray, t: float, margin: float) -> np.ndarray:
    """Bool mask: centres the drum may still move at or after time t (s): within R_c + ``margin``
    (m) of the path its axis has still to travel — of the axis itself behind it, of the cutting
    height band ahead of it (hypot(min(x − x_c(t), 0), z − z_c)), since the drum hauls on into
    coal lying in its path — and −margin ≤ y ≤ B + margin."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    c = drum_center_at(cfg, t)
    ahead = np.hypot(np.minimum(p[:, 0] - c[0], 0.0), p[:, 2] - c[2])
    return (ahead < cfg.cutting_radius + margin) & (p[:, 1] >= -margin) & (p[:, 1] <= cfg.drum.width + margin)


def update_fates(fate: np.ndarray, fate_time: np.ndarray, codes: np.ndarray, reach: np.ndarray,
                 speed: np.ndarray, t: float, candidates: np.ndarray, rest_speed: float) -> None:
    """Update, in place, each particle's fate (int8: a zone code, CRUSHED, or FATE_NONE) and the
    time it was given (s), from one sample at time t (s).

    Among ``candidates`` (excavated, not crushed): a particle in the conveyor zone gets the fate
    CONVEYOR at once (coal in the groove is carried away); a particle without a fate, out of the
    drum's reach (``reach`` False) and at rest (``speed`` < ``rest_speed``, m/s) gets the zone it
    lies in (GAP, DRUM_TRACK or OTHER). A fated particle that later reaches the conveyor (pushed
    over the sidewall, say) becomes CONVEYOR and keeps its first fate time, so the time a
    particle's coal left the drum's reach stays the one it was first counted at."""
    cand = np.asarray(candidates, dtype=bool) & (fate != CRUSHED)
    to_conv = cand & (codes == CONVEYOR) & (fate != CONVEYOR)
    fate_time[to_conv & (fate == FATE_NONE)] = t
    fate[to_conv] = CONVEYOR
    settle = cand & (fate == FATE_NONE) & ~np.asarray(reach, dtype=bool) & (np.asarray(speed) < rest_speed)
    fate[settle] = codes[settle]
    fate_time[settle] = t


def fate_totals(fate: np.ndarray, select: np.ndarray, masses: np.ndarray | None = None) -> dict[str, float]:
    """``{fate name: count}`` (or kg with ``masses``) over the particles of ``select``; ``none``
    holds those without a fate."""
    f = np.asarray(fate)
    sel = np.asarray(select, dtype=bool)
    w = _weights(masses, f.shape[0])
    out = {name: float(w[sel & (f == k)].sum()) for k, name in enumerate(FATE_NAMES)}
    out["none"] = float(w[sel & (f == FATE_NONE)].sum())
    return out


def _trend_p(x: np.ndarray, y: np.ndarray) -> float:
    """Two-sided p-value of the least-squares slope of y on x (t-test, n − 2 degrees of
    freedom); 1 when y is constant."""
    from scipy import stats

    if np.ptp(y) == 0.0:
        return 1.0
    return float(stats.linregress(x, y).pvalue)


def steady_fate_rate(fate: np.ndarray, fate_time: np.ndarray, cut: np.ndarray, masses: np.ndarray | None,
                     start: float, end: float, batch: float, sample_interval: float,
                     confidence: float = 0.95, alpha: float = 0.05, min_batches: int = 4) -> dict[str, Any]:
    """Steady loading rate by fate, %, with a confidence interval from batch means.

    The coal counted is the ``cut`` coal (inside the swept envelope, crushed fines included)
    that got a fate — conveyor, gap, drum track, other, or crushed — at a sample time in
    (``start``, ``end``] (s); its conveyor share is the loading rate (particle count with
    ``masses`` None, else mass). Coal without a fate yet (in the drum, in flight) is not in it.

    1. The span is cut into m batches of ``batch`` seconds (a whole number of samples of
       ``sample_interval`` s); C_k is the conveyor-fated and N_k all fated coal of batch k.
    2. The ratio estimator R = ΣC_k/ΣN_k has the batch-means standard error
       √(Σ(C_k − R N_k)²/(m(m − 1)))/N̄ and the ``confidence`` interval R ± t_{m−1}·se,
       clipped to [0, 100] %.
    3. ``steady``: at least ``min_batches`` batches, and neither the batch loading rates
       100·C_k/N_k nor the outflow rate N_k/batch (coal leaving the drum per second) has a
       linear trend in time that a two-sided t-test of the slope finds at level ``alpha``. A
       low-power span (few batches, a wide interval) can pass; the interval says how far to
       trust it. (The start is not chosen from the data: a data-chosen truncation such as
       MSER was measured to narrow the interval on stationary streams, 89 % coverage for a
       nominal 95 %.)

    Returns ``value``, ``interval``, ``steady``, ``window`` (s), ``batch_s``, ``n_batches``,
    ``p_trend_loading``, ``p_trend_outflow``, ``lag1_autocorrelation`` (of the batch rates; near
    0 when the batches are long enough to be independent), ``batches`` (one ``[C_k, N_k]`` pair a
    batch, so that the series can be examined afterwards, e.g. its autocorrelation at every lag),
    ``n_fated`` and ``reason`` (why not steady; "" if steady).
    """
    from scipy import stats

    ft = np.asarray(fate_time, dtype=np.float64)
    f = np.asarray(fate)
    sel = np.asarray(cut, dtype=bool) & (f != FATE_NONE)
    w = _weights(masses, f.shape[0])
    b = max(1, int(round(batch / sample_interval))) * sample_interval
    m = int(math.floor((end - start) / b + 1e-9))
    out: dict[str, Any] = {"value": math.nan, "interval": [math.nan, math.nan], "steady": False,
                           "window": [start, start + max(m, 0) * b], "batch_s": b, "n_batches": m,
                           "p_trend_loading": math.nan, "p_trend_outflow": math.nan,
                           "lag1_autocorrelation": math.nan, "batches": [], "n_fated": 0.0, "confidence": confidence,
                           "alpha": alpha, "reason": ""}
    if m < 2:  # a value over the whole span, no interval
        inside = sel & (ft > start + 0.5 * sample_interval) & (ft <= end + 0.5 * sample_interval)
        n_all = float(w[inside].sum())
        out.update(window=[start, end], n_batches=max(m, 0), n_fated=n_all,
                   reason=f"the span ({start:g}, {end:g}] s holds fewer than 2 batches of {b:.3g} s: no interval")
        if n_all > 0:
            out["value"] = 100.0 * float(w[inside & (f == CONVEYOR)].sum()) / n_all
        return out
    edges = start + b * np.arange(m + 1) + 0.5 * sample_interval  # batch k: sample times in (t0 + k b, t0 + (k+1) b]
    k = np.searchsorted(edges, ft[sel], side="right") - 1
    ok = (k >= 0) & (k < m)
    conv = (f[sel] == CONVEYOR)[ok]
    ws = w[sel][ok]
    N = np.bincount(k[ok], weights=ws, minlength=m)
    C = np.bincount(k[ok], weights=ws * conv, minlength=m)
    out["n_fated"] = float(N.sum())
    out["batches"] = [[float(c), float(n)] for c, n in zip(C, N)]
    if N.sum() > 0:
        out["value"] = 100.0 * float(C.sum() / N.sum())
    if not np.all(N > 0):
        out["reason"] = f"{int((N <= 0).sum())} of {m} batches of {b:.3g} s saw no cut coal leave the drum"
        return out
    R = float(C.sum() / N.sum())
    se = math.sqrt(float(((C - R * N) ** 2).sum()) / (m * (m - 1))) / float(N.mean())
    h = float(stats.t.ppf(0.5 + 0.5 * confidence, m - 1)) * se
    out["interval"] = [max(0.0, 100.0 * (R - h)), min(100.0, 100.0 * (R + h))]  # a share lies in [0, 100] %
    x = 100.0 * C / N
    if m >= 3:
        centres = start + b * (np.arange(m) + 0.5)
        out["p_trend_loading"] = _trend_p(centres, x)
        out["p_trend_outflow"] = _trend_p(centres, N / b)
        xc = x - x.mean()
        den = float(xc @ xc)
        out["lag1_autocorrelation"] = float(xc[1:] @ xc[:-1]) / den if den > 0 else 0.0
    if m < min_batches:
        out["reason"] = f"{m} batches of {b:.3g} s in the window (the trend test needs >= {min_batches})"
    elif out["p_trend_loading"] < alpha:
        out["reason"] = (f"the batch loading rates trend in time (slope t-test p = {out['p_trend_loading']:.3g} "
                         f"< {alpha:g})")
    elif out["p_trend_outflow"] < alpha:
        out["reason"] = (f"the outflow of cut coal from the drum trends in time (slope t-test p = "
                         f"{out['p_trend_outflow']:.3g} < {alpha:g}): the drum is still filling or emptying")
    else:
        out["steady"] = True
    return out


def section_share(origin_y: np.ndarray, fate: np.ndarray, select: np.ndarray, masses: np.ndarray | None,
                  depth: float, n_sections: int) -> tuple[list[float], list[float]]:
    """Per web-depth section (by origin y, m; section 0 nearest the face and the conveyor):
    ``(section_loading_rate, section_share)``, %. Over the particles of ``select`` that have a
    fate: the loading rate of a section is its conveyor-fated coal over its fated coal (NaN if
    none); its share is its conveyor-fated coal over all fated coal, so the shares sum to the
    loading rate (the source study's Table 2 differences are of this kind). Counts if
    ``masses`` is None."""
    oy = np.asarray(origin_y, dtype=np.float64).ravel()
    f = np.asarray(fate)
    sel = np.asarray(select, dtype=bool) & (f != FATE_NONE) & (oy >= 0.0) & (oy <= depth)
    w = _weights(masses, oy.shape[0])
    k = np.clip(np.floor(oy / (depth / n_sections)), 0, n_sections - 1).astype(np.intp)
    tot = np.bincount(k[sel], weights=w[sel], minlength=n_sections)
    conv = np.bincount(k[sel], weights=(w * (f == CONVEYOR))[sel], minlength=n_sections)
    all_ = float(tot.sum())
    rate = [100.0 * c / s if s > 0 else math.nan for c, s in zip(conv, tot)]
    share = [100.0 * c / all_ if all_ > 0 else math.nan for c in conv]
    return rate, share


# --------------------------------------------------------------------------- steady loading rate


def _slope(t: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope dy/dt of a line through (t, y)."""
    tc = t - t.mean()
    den = float(tc @ tc)
    return float(tc @ (y - y.mean())) / den if den > 0 else math.nan


def inflow_loading_rate(times: np.ndarray, conveyor_mass: np.ndarray, excavated_mass: np.ndarray,
                        window: tuple[float, float]) -> tuple[float, dict[str, Any]]:
    """Zone-inflow loading rate, %: conveyor inflow (kg/s) over excavation rate (kg/s) × 100,
    each the least-squares slope of its cumulative series (kg vs s) over the samples with
    t0 ≤ t ≤ t1 (``window``, s). A secondary figure: it counts loosened coal as excavated and
    sees coal in the drum only through its rate (the fate-based :func:`steady_fate_rate` is
    the loading rate). Returns ``(value, info)`` with the two rates; NaN (and ``reason``) when
    the window holds fewer than 2 sample times or no excavation."""
    t = np.asarray(times, dtype=np.float64).ravel()
    mc = np.asarray(conveyor_mass, dtype=np.float64).ravel()
    me = np.asarray(excavated_mass, dtype=np.float64).ravel()
    if not (t.shape == mc.shape == me.shape):
        raise ValueError(f"times, conveyor_mass and excavated_mass must have one length, got "
                         f"{t.shape[0]}, {mc.shape[0]}, {me.shape[0]}")
    t0, t1 = float(window[0]), float(window[1])
    sel = (t >= t0) & (t <= t1) & np.isfinite(t) & np.isfinite(mc) & np.isfinite(me)
    info: dict[str, Any] = {"window": (t0, t1), "conveyor_rate": math.nan, "excavation_rate": math.nan,
                            "reason": ""}
    if len(np.unique(t[sel])) < 2:
        info["reason"] = f"too few samples in the window [{t0}, {t1}] s: {int(sel.sum())} (need >= 2)"
        return math.nan, info
    rc, re = _slope(t[sel], mc[sel]), _slope(t[sel], me[sel])
    info["conveyor_rate"], info["excavation_rate"] = rc, re
    if not re > 0:
        info["reason"] = f"no excavation in the window (rate {re:.3g} kg/s)"
        return math.nan, info
    return 100.0 * rc / re, info


# --------------------------------------------------------------------------- blade envelope


def scale_numbers(cfg: ShearerConfig) -> dict[str, float]:
    """Dimensionless numbers that say how far a scaled drum behaves like the full-scale one:
    Froude number ω²(Dy/2)/g, haul per revolution (m, and in particle diameters), drum width
    and particle diameter over Dy, and the vane-passage period 60/(rpm·Z), s."""
    d = cfg.drum
    haul = cfg.haulage_velocity * 60.0 / d.rpm
    return {"froude": d.omega ** 2 * 0.5 * d.vane_diameter / 9.81, "haul_per_revolution_m": haul,
            "haul_per_revolution_diameters": haul / (2.0 * cfg.coal.radius),
            "width_over_dy": d.width / d.vane_diameter, "particle_over_dy": 2.0 * cfg.coal.radius / d.vane_diameter,
            "vane_passage_s": 60.0 / (d.rpm * d.n_vanes)}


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
    thickness t), over the half's axial length.

    Axial halves split the width at y = B/2: ``conveying`` y ∈ [0, B/2] (next to the conveyor),
    ``input`` y ∈ [B/2, B − t_e] (the end plate excluded). Front/rear halves split the annulus
    at the plane through the axis normal to the haulage: ``front`` x > x_c (facing the uncut
    coal, where the picks cut), ``rear`` x ≤ x_c; each is half the free volume over 0 ≤ y ≤ B − t_e."""
    d = cfg.drum
    area = math.pi * 0.25 * (d.vane_diameter**2 - d.barrel_diameter**2) - _vane_area_per_length(cfg)
    half = 0.5 * d.width
    full = 0.5 * area * max(0.0, d.width - d.end_plate_thickness)
    return {"input": area * max(0.0, half - d.end_plate_thickness), "conveying": area * half,
            "front": full, "rear": full}


def filling_rate(positions: np.ndarray, t: float, cfg: ShearerConfig, masses: np.ndarray,
                 bulk_density: float | None = None) -> dict[str, float]:
    """Filling rate per drum half (the source study's Eq. 3), %: η = (M/ρ_bulk)/V_c × 100, M the
    mass (kg) of the particles whose centres lie in the blade envelope in that half at time t
    (s), ρ_bulk (kg/m³, default ``cfg.bulk_density``: the coal's measured pour) and V_c from
    :func:`envelope_volumes`, for both readings of the halves:

    * axial — the **input** half (y > B/2, the end-plate end, deep in the seam) and the
      **conveying** half (y ≤ B/2, next to the conveyor);
    * front/rear — the **front** half (x > x_c, facing the uncut coal) and the **rear** half.

    The vane volume is taken as spread evenly between front and rear (exact on average over a
    vane passage)."""
    rho = cfg.bulk_density if bulk_density is None else float(bulk_density)
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    env = in_blade_envelope(p, t, cfg)
    w = _weights(masses, p.shape[0])
    upper = p[:, 1] > 0.5 * cfg.drum.width
    front = p[:, 0] > drum_center_at(cfg, t)[0]
    vols = envelope_volumes(cfg)
    out = {}
    for name, m in (("input", env & upper), ("conveying", env & ~upper), ("front", env & front),
                    ("rear", env & ~front)):
        v = vols[name]
        out[name] = 100.0 * float(w[m].sum()) / rho / v if v > 0 else math.nan
    return out
