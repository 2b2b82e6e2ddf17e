"""The shearer loading metrics (dem.shearer.metrics) on hand-built particle sets whose
answers are known: zones, excavation rule, zone masses and loading rate, the swept envelope
and fates, the steady fate-based loading rate of synthetic fate streams (interval coverage,
trend test, transient truncation), axial velocity, section shares, filling rate."""
from __future__ import annotations

import math

import numpy as np
import pytest

from dem.shearer.config import resolve
from dem.shearer.metrics import (
    CONVEYOR,
    CRUSHED,
    FATE_NONE,
    DRUM_TRACK,
    GAP,
    OTHER,
    ZONE_NAMES,
    Zones,
    axial_velocity,
    classify,
    drum_center_at,
    envelope_volumes,
    excavated,
    filling_rate,
    in_blade_envelope,
    loading_rate,
    loading_rate_count,
    fate_totals,
    in_swept_envelope,
    inflow_loading_rate,
    scale_numbers,
    section_share,
    steady_fate_rate,
    swept_distance,
    time_average,
    update_fates,
    within_reach,
    zone_masses,
)


@pytest.fixture(scope="module")
def cfg():
    return resolve("smoke")


def _on_ring(c, r, psi, y):
    """Point at radius r, angle psi (about +y from +z) around the drum centre c, at y."""
    return np.array([c[0] + r * math.sin(psi), y, c[2] + r * math.cos(psi)])


# --------------------------------------------------------------------------- zones


def test_zones_bounds_from_config(cfg):
    z = Zones.from_config(cfg)
    c = cfg.conveyor
    assert z.conveyor_y == pytest.approx((-c.gap - c.width + c.sidewall_thickness, -c.gap - c.sidewall_thickness))
    assert z.gap_y == (-c.gap, 0.0)
    assert z.track_y == (0.0, cfg.drum.width)
    assert z.track_height == pytest.approx(cfg.drum_center[2] + cfg.cutting_radius)
    assert z.drum_x(2.0) == pytest.approx(cfg.drum_center[0] + 2.0 * cfg.haulage_velocity)
    assert ZONE_NAMES[CONVEYOR] == "conveyor" and ZONE_NAMES[OTHER] == "other"


@pytest.mark.parametrize("preset", ["smoke", "lab", "paper"])
def test_classify_one_particle_per_zone(preset):
    cfg = resolve(preset)
    z = Zones.from_config(cfg)
    c = cfg.conveyor
    t = 3.0
    xd = z.drum_x(t)
    h = cfg.zones.conveyor_height
    pts = np.array([
        [5.0, -c.gap - 0.5 * c.width, 0.5 * h],  # conveyor groove, any x
        [-5.0, -0.5 * c.gap, 0.5 * h],  # gap
        [xd - 0.05, 0.5 * cfg.drum.width, 0.05],  # cut slot behind the drum axis
        [xd + 0.05, 0.5 * cfg.drum.width, 0.05],  # ahead of the axis: other
        [0.0, -c.gap - 0.5 * c.width, h + 0.01],  # above the conveyor zone: other
        [0.0, -0.5 * c.gap, h + 0.01],  # above the gap zone: other
        [0.0, -c.gap - 0.5 * c.sidewall_thickness, 0.5 * h],  # inside the near sidewall: other
        [0.0, -c.gap - c.width - 0.1, 0.05],  # beyond the far sidewall: other
        [xd - 0.05, cfg.drum.width + 0.01, 0.05],  # beyond the end plate: other
        [xd - 0.05, 0.5 * cfg.drum.width, z.track_height + 0.01],  # above the cut: other
    ])
    codes = classify(z, pts, t)
    assert codes.dtype == np.int8
    assert codes.tolist() == [CONVEYOR, GAP, DRUM_TRACK, OTHER, OTHER, OTHER, OTHER, OTHER, OTHER, OTHER]


def test_drum_track_follows_the_haulage(cfg):
    z = Zones.from_config(cfg)
    p = np.array([[0.1, 0.5 * cfg.drum.width, 0.05]])
    t_pass = (0.1 - cfg.drum_center[0]) / cfg.haulage_velocity  # when the axis passes x = 0.1
    assert classify(z, p, 0.9 * t_pass)[0] == OTHER
    assert classify(z, p, 1.1 * t_pass)[0] == DRUM_TRACK


# --------------------------------------------------------------------------- excavation, masses


def test_excavated_rule():
    o = np.zeros((5, 3))
    r = np.full(5, 0.01)
    p = np.zeros((5, 3))
    p[1, 0] = 0.021  # moved more than one diameter (0.02)
    p[2, 0] = 0.019  # moved less than a diameter, bonds intact
    b0 = np.array([4, 4, 4, 3, 0])
    b = np.array([4, 2, 1, 0, 0])  # #3 lost all bonds; #4 never had any and did not move
    assert excavated(o, p, r, b, b0).tolist() == [False, True, False, True, False]
    assert excavated(o, p, 0.01, b, b0).tolist() == [False, True, False, True, False]  # scalar radius


def test_zone_masses_and_loading_rate():
    codes = np.array([CONVEYOR, CONVEYOR, GAP, DRUM_TRACK, OTHER, CONVEYOR, OTHER], dtype=np.int8)
    m = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 100.0, 7.0])
    exc = np.array([True, True, True, True, True, False, False])
    zm = zone_masses(codes, m, exc)
    assert zm == {"conveyor": 3.0, "gap": 3.0, "drum_track": 4.0, "other": 5.0}
    assert sum(zm.values()) == pytest.approx(m[exc].sum())
    assert loading_rate(codes, m, exc) == pytest.approx(100.0 * 3.0 / 15.0)
    assert loading_rate_count(codes, exc) == pytest.approx(100.0 * 2 / 5)
    assert loading_rate(codes, None, exc) == loading_rate_count(codes, exc)
    assert loading_rate(codes, m, np.zeros(7, bool)) == 0.0  # nothing excavated
    assert 0.0 <= loading_rate(codes, m, np.ones(7, bool)) <= 100.0


# --------------------------------------------------------------------------- steady loading rate


def test_inflow_loading_rate_recovers_linear_ratio():
    t = np.linspace(0.0, 10.0, 101)
    exc = 2.0 * t + 0.3  # kg
    conv = np.where(t < 2.0, 0.0, 0.55 * 2.0 * (t - 2.0))  # transient, then 55 % of the inflow
    v, info = inflow_loading_rate(t, conv, exc, (5.0, 10.0))
    assert v == pytest.approx(55.0, rel=1e-12)
    assert info["excavation_rate"] == pytest.approx(2.0) and info["reason"] == ""
    t2 = np.array([0.0, 1.0, 2.0, 9.0])
    v, info = inflow_loading_rate(t2, t2, t2, (3.0, 8.0))
    assert math.isnan(v) and "too few" in info["reason"]
    v, info = inflow_loading_rate(t, 0 * t, 0 * t + 1.0, (0.0, 1.0))
    assert math.isnan(v) and "no excavation" in info["reason"]
    with pytest.raises(ValueError):
        inflow_loading_rate(t, t[:2], t, (0.0, 1.0))


# --------------------------------------------------------------------------- cut coal, fates, steady rate


def test_swept_envelope_is_the_path_of_the_cutting_circle(cfg):
    t = 2.0
    c = drum_center_at(cfg, t)
    Rc, B = cfg.cutting_radius, cfg.drum.width
    pts = np.array([
        [c[0] + 0.9 * Rc, 0.5 * B, c[2]],  # ahead of the axis, inside the circle
        [c[0] + 0.8 * Rc, 0.5 * B, c[2] + 0.8 * Rc],  # ahead, outside the circle (a corner not cut yet)
        [c[0] - 0.3, 0.5 * B, c[2] + 0.95 * Rc],  # behind the axis, inside the cutting height band
        [c[0] - 0.3, 0.5 * B, c[2] + 1.05 * Rc],  # behind, above the band (roof coal)
        [c[0], B + 0.01, c[2]],  # beyond the web depth
    ])
    assert swept_distance(cfg, pts[:1], t)[0] == pytest.approx(0.9 * Rc)
    assert swept_distance(cfg, pts[2:3], t)[0] == pytest.approx(0.95 * Rc)
    assert in_swept_envelope(cfg, pts, t).tolist() == [True, False, True, False, False]
    # a lump the pick circle passes through is cut: within R_c + its radius
    near = np.array([[c[0] + Rc + 0.005, 0.5 * B, c[2]]])
    assert not in_swept_envelope(cfg, near, t)[0] and in_swept_envelope(cfg, near, t, 0.006)[0]
    # the drum reaches what lies inside its circle or ahead in its path (the corner not cut yet),
    # not what lies behind it
    assert within_reach(cfg, pts, t, 0.01).tolist() == [True, True, False, False, True]
    assert not within_reach(cfg, np.array([[c[0] + 5.0, 0.5 * B, c[2] + 1.2 * Rc]]), t, 0.01)[0]  # above the band


def test_update_fates_conveyor_at_once_others_at_rest_out_of_reach():
    n = 6
    fate = np.full(n, FATE_NONE, np.int8)
    ftime = np.full(n, np.nan)
    fate[5] = CRUSHED
    codes = np.array([CONVEYOR, GAP, GAP, DRUM_TRACK, OTHER, CONVEYOR], np.int8)
    reach = np.array([False, False, True, False, False, False])
    speed = np.array([3.0, 0.01, 0.01, 0.2, 0.01, 0.0])
    cand = np.array([True, True, True, True, False, True])
    update_fates(fate, ftime, codes, reach, speed, 1.0, cand, rest_speed=0.05)
    # conveyor moving fast: fated; gap at rest out of reach: fated; gap within reach, track
    # still moving, a non-candidate and the crushed one: unchanged
    assert fate.tolist() == [CONVEYOR, GAP, FATE_NONE, FATE_NONE, FATE_NONE, CRUSHED]
    assert ftime[0] == ftime[1] == 1.0 and np.isnan(ftime[2:]).all()
    # later the gap particle is pushed over the sidewall: conveyor, with its first fate time
    codes[1] = CONVEYOR
    speed[3] = 0.0
    update_fates(fate, ftime, codes, reach, speed, 2.0, cand, rest_speed=0.05)
    assert fate.tolist()[:4] == [CONVEYOR, CONVEYOR, FATE_NONE, DRUM_TRACK]
    assert ftime[1] == 1.0 and ftime[3] == 2.0
    tot = fate_totals(fate, np.ones(n, bool), masses=np.arange(1.0, 7.0))
    assert tot["conveyor"] == 3.0 and tot["drum_track"] == 4.0 and tot["crushed"] == 6.0
    assert tot["none"] == 3.0 + 5.0


def _fate_stream(rng, p, rate, t_end, dt, t_fill=0.0, p_fill=None):
    """Synthetic fates: per sample of dt s, Poisson(rate·dt) cut particles leave the drum, each
    to the conveyor with probability p (p_fill before t_fill)."""
    times = np.arange(1, int(round(t_end / dt)) + 1) * dt
    k = rng.poisson(rate * dt, times.size)
    ft = np.repeat(times, k)
    prob = np.where(ft < t_fill, p if p_fill is None else p_fill, p)
    fate = np.where(rng.random(ft.size) < prob, CONVEYOR, DRUM_TRACK).astype(np.int8)
    return fate, ft


def test_steady_fate_rate_interval_covers_the_true_rate():
    # stationary stream: the 95 % batch-means interval must cover the true 60 % in ~95 % of
    # 200 replicates (binomial: 190 expected, sd 3.1; accept >= 180, i.e. 3 sd below)
    rng = np.random.default_rng(7)
    hits, steady = 0, 0
    for _ in range(200):
        fate, ft = _fate_stream(rng, 0.6, 400.0, 10.0, 0.05)
        r = steady_fate_rate(fate, ft, np.ones(ft.size, bool), None, 2.0, 10.0, 0.5, 0.05)
        hits += r["interval"][0] <= 60.0 <= r["interval"][1]
        steady += r["steady"]
    assert hits >= 180
    # the two trend tests at 5 % each: ~90 % pass on stationary data (measured 91.8 % over 400);
    # accept >= 80 %
    assert steady >= 160


def test_steady_fate_rate_flags_a_transient_and_a_trend():
    rng = np.random.default_rng(3)
    # a window that starts inside a fill-up (10 % loaded until 4 s, then 60 %): not steady
    fate, ft = _fate_stream(rng, 0.6, 400.0, 10.0, 0.05, t_fill=4.0, p_fill=0.1)
    r = steady_fate_rate(fate, ft, np.ones(ft.size, bool), None, 2.0, 10.0, 0.5, 0.05)
    assert not r["steady"] and r["p_trend_loading"] < 0.05
    r = steady_fate_rate(fate, ft, np.ones(ft.size, bool), None, 4.0, 10.0, 0.5, 0.05)  # past it
    assert r["window"] == pytest.approx([4.0, 10.0]) and r["n_batches"] == 12
    # the batch series is kept: its sums are the estimate's numerator and denominator
    C, N = np.array(r["batches"]).T
    in_window = (ft > 4.025) & (ft <= 10.025)
    assert len(r["batches"]) == 12 and N.sum() == r["n_fated"] == in_window.sum()
    assert 100.0 * C.sum() / N.sum() == pytest.approx(r["value"])
    assert C.sum() == np.sum(in_window & (fate == CONVEYOR))
    h = 0.5 * (r["interval"][1] - r["interval"][0])
    assert abs(r["value"] - 60.0) < 2.0 * h  # within 2 half-widths (~99.9 % for t with 11 d.o.f.)
    # a loading rate that keeps rising: not steady, named
    times = np.arange(1, 201) * 0.05
    ft = np.repeat(times, 20)
    p = 0.2 + 0.06 * ft
    fate = np.where(rng.random(ft.size) < p, CONVEYOR, DRUM_TRACK).astype(np.int8)
    r = steady_fate_rate(fate, ft, np.ones(ft.size, bool), None, 0.0, 10.0, 0.5, 0.05)
    assert not r["steady"] and "trend" in r["reason"] and r["p_trend_loading"] < 0.05
    # a drum still filling: outflow rises, the loading share constant
    k = rng.poisson(40.0 * times)
    ft = np.repeat(times, k)
    fate = np.where(rng.random(ft.size) < 0.5, CONVEYOR, DRUM_TRACK).astype(np.int8)
    r = steady_fate_rate(fate, ft, np.ones(ft.size, bool), None, 0.0, 10.0, 0.5, 0.05)
    assert not r["steady"] and "outflow" in r["reason"]
    # too short a span for an interval: the value over it, no interval, not steady
    r = steady_fate_rate(fate, ft, np.ones(ft.size, bool), None, 9.5, 10.0, 0.5, 0.05)
    late = ft > 9.525
    assert r["value"] == pytest.approx(100.0 * np.mean(fate[late] == CONVEYOR))
    assert not r["steady"] and "no interval" in r["reason"] and math.isnan(r["interval"][0])


def test_steady_fate_rate_counts_only_the_selected_fated_coal():
    times = np.arange(1, 101) * 0.1
    ft = np.repeat(times, 4)
    fate = np.tile(np.array([CONVEYOR, CONVEYOR, GAP, CRUSHED], np.int8), 100)
    sel = np.ones(ft.size, bool)
    r = steady_fate_rate(fate, ft, sel, None, 0.0, 10.0, 1.0, 0.1)
    assert r["value"] == pytest.approx(50.0) and r["interval"] == pytest.approx([50.0, 50.0])
    m = np.tile(np.array([1.0, 1.0, 2.0, 4.0]), 100)
    assert steady_fate_rate(fate, ft, sel, m, 0.0, 10.0, 1.0, 0.1)["value"] == pytest.approx(25.0)
    sel[fate == CRUSHED] = False  # leave the crushed out: 2 of 3
    assert steady_fate_rate(fate, ft, sel, None, 0.0, 10.0, 1.0, 0.1)["value"] == pytest.approx(200.0 / 3)
    fate[::4] = FATE_NONE  # no fate yet: not counted
    assert steady_fate_rate(fate, ft, sel, None, 0.0, 10.0, 1.0, 0.1)["value"] == pytest.approx(50.0)


def test_scale_numbers_of_the_presets():
    paper, lab, smoke = (scale_numbers(resolve(p)) for p in ("paper", "lab", "smoke"))
    assert paper["froude"] == pytest.approx((45 * 2 * math.pi / 60) ** 2 * 0.45 / 9.81)
    assert paper["froude"] == pytest.approx(1.02, abs=0.005)
    assert lab["froude"] == pytest.approx(0.48, abs=0.005) and smoke["froude"] == pytest.approx(0.34, abs=0.005)
    assert paper["haul_per_revolution_diameters"] == pytest.approx(1.65 / 45 / 0.03)
    assert paper["vane_passage_s"] == pytest.approx(60 / 135)


# --------------------------------------------------------------------------- axial velocity


def test_axial_velocity_inside_and_outside_envelope(cfg):
    t = 20.0  # the drum has hauled 0.55 m, more than its diameter
    c = drum_center_at(cfg, t)
    assert c[0] == pytest.approx(cfg.drum_center[0] + cfg.haulage_velocity * t)
    d = cfg.drum
    rm = 0.25 * (d.barrel_diameter + d.vane_diameter)
    pts = np.array([
        _on_ring(c, rm, 0.3, 0.3 * d.width),  # inside
        _on_ring(c, rm, 2.0, 0.6 * d.width),  # inside
        _on_ring(c, 0.4 * d.barrel_diameter, 1.0, 0.5 * d.width),  # inside the barrel
        _on_ring(c, 0.55 * d.vane_diameter, 1.0, 0.5 * d.width),  # beyond the vane tips
        _on_ring(c, rm, 1.0, -0.01),  # before the face end
        _on_ring(c, rm, 1.0, d.width + 0.01),  # beyond the end plate
    ])
    vel = np.zeros_like(pts)
    vel[:, 1] = [-0.3, -0.1, -9.0, -9.0, 9.0, 9.0]
    assert in_blade_envelope(pts, t, cfg).tolist() == [True, True, False, False, False, False]
    assert axial_velocity(pts, vel, t, cfg) == pytest.approx(0.2)
    assert axial_velocity(pts, vel, t, cfg, masses=np.array([3.0, 1.0, 1, 1, 1, 1])) == pytest.approx(0.25)
    # the same particles at t = 0 are not where the drum is any more
    assert math.isnan(axial_velocity(pts, vel, 0.0, cfg))


def test_time_average_ignores_nan_and_window():
    t = np.arange(10.0)
    v = np.array([100.0, 1, 2, np.nan, 4, 5, 6, 7, 8, 100])
    assert time_average(t, v, (1.0, 8.0)) == pytest.approx(np.mean([1, 2, 4, 5, 6, 7, 8]))
    assert math.isnan(time_average(t, v, (3.0, 3.0)))


# --------------------------------------------------------------------------- sections


def test_section_share_sums_to_the_loading_rate():
    depth, n = 0.9, 6
    w = depth / n
    oy = np.array([0.01, 0.02, w + 0.01, w + 0.02, w + 0.03, 5.5 * w, depth, 3.5 * w, -0.05, 0.03])
    fate = np.array([CONVEYOR, GAP, CONVEYOR, CONVEYOR, OTHER, CONVEYOR, GAP, CONVEYOR, CONVEYOR, FATE_NONE], np.int8)
    sel = np.array([True, True, True, True, True, True, True, False, True, True])
    m = np.array([1.0, 3.0, 1.0, 1.0, 2.0, 2.0, 2.0, 1.0, 1.0, 9.0])
    rate, share = section_share(oy, fate, sel, m, depth, n)
    assert len(rate) == len(share) == n
    assert rate[0] == pytest.approx(25.0)  # the unfated particle of section 0 is not counted
    assert rate[1] == pytest.approx(50.0)
    assert math.isnan(rate[2]) and math.isnan(rate[3]) and math.isnan(rate[4])  # not selected / none
    assert rate[5] == pytest.approx(50.0)  # origin y = depth falls in the last section; -0.05 is left out
    total = 1 + 3 + 1 + 1 + 2 + 2 + 2
    assert share[0] == pytest.approx(100.0 / total) and share[1] == pytest.approx(200.0 / total)
    conveyed = 1 + 1 + 1 + 2
    assert sum(x for x in share if not math.isnan(x)) == pytest.approx(100.0 * conveyed / total)
    rc, _ = section_share(oy, fate, sel, None, depth, n)
    assert rc[1] == pytest.approx(100.0 * 2 / 3)


# --------------------------------------------------------------------------- filling rate


def test_envelope_volumes_and_filling_rate(cfg):
    d = cfg.drum
    vols = envelope_volumes(cfg)
    annulus = math.pi / 4 * (d.vane_diameter**2 - d.barrel_diameter**2)
    # vane area per length, numerically: Z · t · ∫ sqrt((2πr)² + S²)/S dr
    r = np.linspace(0.5 * d.barrel_diameter, 0.5 * d.vane_diameter, 20001)
    f = np.hypot(2 * np.pi * r, d.lead) / d.lead
    vane = d.n_vanes * d.vane_thickness * float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(r)))
    assert vols["conveying"] == pytest.approx((annulus - vane) * 0.5 * d.width, rel=1e-6)
    assert vols["input"] == pytest.approx((annulus - vane) * (0.5 * d.width - d.end_plate_thickness), rel=1e-6)
    assert 0 < vane < annulus

    t = 1.0
    c = drum_center_at(cfg, t)
    rm = 0.25 * (d.barrel_diameter + d.vane_diameter)
    pts = np.array([
        _on_ring(c, rm, 0.0, 0.75 * d.width - 0.5 * d.end_plate_thickness),  # input half
        _on_ring(c, rm, 1.5, 0.80 * d.width - d.end_plate_thickness),  # input half
        _on_ring(c, rm, 3.0, 0.25 * d.width),  # conveying half
        _on_ring(c, 0.6 * d.vane_diameter, 0.0, 0.25 * d.width),  # outside the envelope
    ])
    m = np.array([0.2, 0.3, 0.4, 5.0])
    rho = cfg.bulk_density
    eta = filling_rate(pts, t, cfg, m)
    assert eta["input"] == pytest.approx(100.0 * 0.5 / rho / vols["input"])
    assert eta["conveying"] == pytest.approx(100.0 * 0.4 / rho / vols["conveying"])
    eta2 = filling_rate(pts, t, cfg, m, bulk_density=2 * rho)
    assert eta2["input"] == pytest.approx(0.5 * eta["input"])
    # front (x > x_c, facing the uncut coal) and rear: psi 1.5 and 3.0 are ahead of the axis
    assert vols["front"] == vols["rear"] == pytest.approx(
        0.5 * (annulus - vane) * (d.width - d.end_plate_thickness), rel=1e-6)
    assert eta["front"] == pytest.approx(100.0 * 0.7 / rho / vols["front"])
    assert eta["rear"] == pytest.approx(100.0 * 0.2 / rho / vols["rear"])


def test_bulk_density_is_the_named_coals_measured_pour():
    from dem.coals import load_coal

    phi = load_coal("coal-calibrated").calibration["bulk_solid_fraction"]
    cfg = resolve("smoke")
    assert cfg.bulk_density == pytest.approx(phi * cfg.coal.density)
    assert 640.0 < cfg.bulk_density < 680.0  # the pour measured 660 ± 4 kg/m³ (docs/calibration.md)
    assert resolve("smoke", {"metrics.bulk_density": 850.0}).bulk_density == 850.0
    assert resolve("smoke", {"coal.density": 1400.0}).bulk_density == pytest.approx(phi * 1400.0)


def test_filling_rate_full_envelope_is_100_percent():
    cfg = resolve("lab")
    vols = envelope_volumes(cfg)
    rho = cfg.bulk_density
    c = drum_center_at(cfg, 0.0)
    rm = 0.25 * (cfg.drum.barrel_diameter + cfg.drum.vane_diameter)
    pts = np.array([_on_ring(c, rm, 0.0, 0.6 * cfg.drum.width), _on_ring(c, rm, 0.0, 0.2 * cfg.drum.width)])
    eta = filling_rate(pts, 0.0, cfg, np.array([rho * vols["input"], rho * vols["conveying"]]))
    assert (eta["input"], eta["conveying"]) == pytest.approx((100.0, 100.0))
