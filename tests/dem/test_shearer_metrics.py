"""The shearer loading metrics (dem.shearer.metrics) on hand-built particle sets whose
answers are known: zones, excavation rule, zone masses and loading rate, steady loading
rate of synthetic series, axial velocity, per-section loading rate, filling rate."""
from __future__ import annotations

import math

import numpy as np
import pytest

from dem.shearer.config import resolve
from dem.shearer.metrics import (
    CONVEYOR,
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
    section_loading_rate,
    steady_loading_rate,
    time_average,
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


def test_steady_loading_rate_recovers_linear_ratio():
    t = np.linspace(0.0, 10.0, 101)
    exc = 2.0 * t + 0.3  # kg
    conv = np.where(t < 2.0, 0.0, 0.55 * 2.0 * (t - 2.0))  # transient, then 55 % of the inflow
    v, steady, info = steady_loading_rate(t, conv, exc, (5.0, 10.0))
    assert v == pytest.approx(55.0, rel=1e-12)
    assert steady and info["reason"] == ""
    assert info["excavation_rate"] == pytest.approx(2.0)
    assert info["first_half"] == pytest.approx(55.0) and info["second_half"] == pytest.approx(55.0)
    # the window over the transient is not steady
    v2, steady2, info2 = steady_loading_rate(t, conv, exc, (0.0, 4.0))
    assert not steady2 and "differ" in info2["reason"]


def test_steady_loading_rate_flags_rising_inflow():
    t = np.linspace(0.0, 10.0, 201)
    exc = 1.5 * t
    conv = 0.1 * t**2  # inflow keeps rising: 0.2 t kg/s
    v, steady, info = steady_loading_rate(t, conv, exc, (4.0, 10.0), tol=5.0)
    assert np.isfinite(v) and not steady
    assert info["second_half"] > info["first_half"] + 5.0
    assert v == pytest.approx(100.0 * 0.2 * 7.0 / 1.5, rel=1e-9)  # LS slope of a parabola: its midpoint slope


def test_steady_loading_rate_too_few_samples_and_no_excavation():
    t = np.array([0.0, 1.0, 2.0, 9.0])
    v, steady, info = steady_loading_rate(t, t, t, (3.0, 8.0))
    assert math.isnan(v) and not steady and "too few" in info["reason"]
    t = np.linspace(0, 1, 11)
    v, steady, info = steady_loading_rate(t, 0 * t, 0 * t + 1.0, (0.0, 1.0))
    assert math.isnan(v) and not steady and "no excavation" in info["reason"]
    # 3 samples: a value, but steadiness cannot be tested
    t = np.array([0.0, 0.5, 1.0])
    v, steady, info = steady_loading_rate(t, 0.25 * t, t, (0.0, 0.9))
    assert v == pytest.approx(25.0) and not steady and "steadiness" in info["reason"]
    with pytest.raises(ValueError):
        steady_loading_rate(t, t[:2], t, (0.0, 1.0))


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


def test_section_loading_rate():
    depth, n = 0.9, 6
    w = depth / n
    oy = np.array([0.01, 0.02, w + 0.01, w + 0.02, w + 0.03, 5.5 * w, depth, 3.5 * w, -0.05])
    codes = np.array([CONVEYOR, GAP, CONVEYOR, CONVEYOR, OTHER, CONVEYOR, GAP, CONVEYOR, CONVEYOR], np.int8)
    m = np.array([1.0, 3.0, 1.0, 1.0, 2.0, 2.0, 2.0, 1.0, 1.0])
    exc = np.array([True, True, True, True, True, True, True, False, True])
    r = section_loading_rate(oy, codes, m, exc, depth, n)
    assert len(r) == n
    assert r[0] == pytest.approx(25.0)
    assert r[1] == pytest.approx(50.0)
    assert math.isnan(r[2]) and math.isnan(r[4])
    assert math.isnan(r[3])  # its particle is not excavated
    assert r[5] == pytest.approx(50.0)  # origin y = depth falls in the last section
    rc = section_loading_rate(oy, codes, None, exc, depth, n)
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
    rho = cfg.metrics.bulk_density
    eta = filling_rate(pts, t, cfg, m)
    assert eta["input"] == pytest.approx(100.0 * 0.5 / rho / vols["input"])
    assert eta["conveying"] == pytest.approx(100.0 * 0.4 / rho / vols["conveying"])
    eta2 = filling_rate(pts, t, cfg, m, bulk_density=2 * rho)
    assert eta2["input"] == pytest.approx(0.5 * eta["input"])


def test_filling_rate_full_envelope_is_100_percent():
    cfg = resolve("lab")
    vols = envelope_volumes(cfg)
    rho = cfg.metrics.bulk_density
    c = drum_center_at(cfg, 0.0)
    rm = 0.25 * (cfg.drum.barrel_diameter + cfg.drum.vane_diameter)
    pts = np.array([_on_ring(c, rm, 0.0, 0.6 * cfg.drum.width), _on_ring(c, rm, 0.0, 0.2 * cfg.drum.width)])
    eta = filling_rate(pts, 0.0, cfg, np.array([rho * vols["input"], rho * vols["conveying"]]))
    assert eta == pytest.approx({"input": 100.0, "conveying": 100.0})
