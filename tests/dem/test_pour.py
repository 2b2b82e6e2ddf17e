"""The pour test (``drumopt calibrate bulk-density``, dem/calibration/pour.py): the volume
measurement against exact cases, a small pour, bad input.

Tolerances and why:

* Sphere–box volumes: the section of a sphere by a rectangle is closed-form and the height
  integral is tanh–sinh quadrature between the heights where the section changes shape, so
  the exact cases (a whole sphere, a half, a quarter, an eighth, a cap, a simple cubic lattice)
  hold to round-off, 1e-12 relative; a general cut is checked against 1e6 Monte-Carlo points
  within 5 standard errors.
* Clumps cut by the box are integrated on columns r/100 apart (midpoint rule across, exact
  along): 1e-4 relative asked of the half of a two-sphere union (measured ~2e-5).
* A small pour (800 spheres of the shearer's coal, E = 1e7 Pa to take a longer time step)
  must give a solid fraction of a random loose packing of frictional spheres, 0.45-0.64: no
  random packing of nearly equal spheres exceeds random close packing, ~0.64 (the ±10 % radius
  spread raises it by well under 0.01); spheres with sliding friction alone pack no looser
  than ~0.54-0.555 (random loose packing: Song, Wang & Makse 2008, μ → ∞; Onoda & Liniger
  1990), and rolling resistance — this coal has a strong one (EDEM law, μr 0.255) — holds
  looser, still stable structures, down to ~0.5 in DEM studies; 0.45 leaves room for a small
  bed's scatter, and a measurement that counted the walls' or the surface's loose layers, or
  missed particles, would fall below it.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dem.calibration import pour
from dem.calibration.pour import (PourResult, bulk_density, clump_volume_in_box, measure_solid_fraction,
                                  solid_volume_in_box, sphere_box_volume)
from dem.coals import load_coal
from studies.cli import main

V1 = 4.0 / 3.0 * math.pi  # unit sphere
BIG = 3.0


# --------------------------------------------------------------------------- geometry
@pytest.mark.parametrize("lo, hi, expected", [
    ((-BIG, -BIG, -BIG), (BIG, BIG, BIG), V1),  # whole
    ((0.0, -BIG, -BIG), (BIG, BIG, BIG), V1 / 2),  # centre on a face
    ((0.0, 0.0, -BIG), (BIG, BIG, BIG), V1 / 4),  # on an edge
    ((0.0, 0.0, 0.0), (BIG, BIG, BIG), V1 / 8),  # on a corner
    ((-BIG, -BIG, -BIG), (0.0, 0.0, 0.0), V1 / 8),  # the opposite corner
    ((0.7, -BIG, -BIG), (BIG, BIG, BIG), math.pi * 0.3**2 * (3 - 0.3) / 3),  # cap of height 0.3 (x)
    ((-BIG, -BIG, -0.4), (BIG, BIG, 0.4), math.pi * (0.8 - 2 * 0.4**3 / 3)),  # slab |z| < 0.4
    ((-BIG, 0.5, -BIG), (BIG, BIG, BIG), math.pi * 0.5**2 * (3 - 0.5) / 3),  # cap (y)
    ((2.0, 2.0, 2.0), (BIG, BIG, BIG), 0.0),  # outside, near the box corner
    ((0.8, 0.8, 0.8), (BIG, BIG, BIG), 0.0),  # every axis within r, the corner outside the sphere
])
def test_sphere_box_volume_exact_cases(lo, hi, expected):
    assert sphere_box_volume((0.0, 0.0, 0.0), 1.0, lo, hi) == pytest.approx(expected, rel=1e-12, abs=1e-14)


def test_sphere_box_volume_general_cut_matches_monte_carlo():
    rng = np.random.default_rng(7)
    for _ in range(3):
        c, r = rng.uniform(-0.5, 0.5, 3), 0.8
        lo = rng.uniform(-1.0, 0.0, 3)
        hi = lo + rng.uniform(0.4, 1.2, 3)
        v = sphere_box_volume(c, r, lo, hi)
        pts = rng.uniform(lo, hi, (1_000_000, 3))
        p = np.mean(np.sum((pts - c) ** 2, axis=1) < r * r)
        box = float(np.prod(hi - lo))
        se = box * math.sqrt(max(p * (1 - p), 1e-12) / pts.shape[0])
        assert abs(v - p * box) < 5 * se + 1e-12, (v, p * box, se)


def _simple_cubic(a=2.0, r=1.0, n=6):
    g = (np.arange(-n, n + 1) * a).astype(float)
    return np.array([(x, y, z) for x in g for y in g for z in g]), r


def test_simple_cubic_lattice_is_pi_over_6_for_any_box_of_whole_periods():
    """Touching spheres on a simple cubic lattice (a = 2r): φ = π/6 in any box whose sides are
    whole lattice periods, wherever it sits (the lattice is periodic), with spheres cut by
    faces, edges and corners of the box."""
    pos, r = _simple_cubic()
    rng = np.random.default_rng(3)
    for _ in range(4):
        lo = rng.uniform(-3.0, -1.0, 3)
        hi = lo + 2.0 * rng.integers(1, 4, 3)
        assert solid_volume_in_box(pos, r, lo, hi) / np.prod(hi - lo) == pytest.approx(math.pi / 6, rel=1e-12)


def test_sub_volumes_of_a_lattice_are_each_pi_over_6_and_add_up():
    pos, r = _simple_cubic()
    lo = np.array([-2.3, -1.7, -2.9])
    hi = lo + np.array([6.0, 4.0, 4.0])
    m = measure_solid_fraction(pos, np.full(len(pos), r), lo, hi, sub_volume=2.0)
    assert m["splits"] == (3, 2, 2)
    assert m["solid_fraction"] == pytest.approx(math.pi / 6, rel=1e-12)
    np.testing.assert_allclose(m["sub_fractions"], math.pi / 6, rtol=1e-12)
    assert m["solid_fraction_sem"] < 1e-12
    assert m["volume"] == pytest.approx(96.0) and m["solid_volume"] == pytest.approx(96.0 * math.pi / 6, rel=1e-12)


def test_clump_volume_counts_the_union_once():
    """A clump of two unit spheres one radius apart: union 2V − lens, lens = π/12 (4r + d)(2r − d)²."""
    d = 1.0
    union = 2 * V1 - math.pi / 12 * (4 + d) * (2 - d) ** 2
    pos = np.array([[0.0, 0.0, 0.0], [d, 0.0, 0.0]])
    rad, cid = np.ones(2), np.zeros(2, np.int64)
    assert clump_volume_in_box(pos, rad, cid, union, (-BIG,) * 3, (BIG,) * 3) == union  # wholly inside
    assert clump_volume_in_box(pos, rad, cid, union, (5.0,) * 3, (6.0,) * 3) == 0.0  # outside
    half = clump_volume_in_box(pos, rad, cid, union, (d / 2, -BIG, -BIG), (BIG, BIG, BIG))  # the symmetry plane
    assert half == pytest.approx(union / 2, rel=1e-4)


# --------------------------------------------------------------------------- the pour
SMALL = dict(n_particles=800, youngs_modulus=1e7, ke_threshold=2e-6, max_settle_time=1.0)


@pytest.fixture(scope="module")
def small_pour() -> PourResult:
    return bulk_density(seed=0, **SMALL)


def test_small_pour_gives_a_random_loose_packing(small_pour):
    r = small_pour
    assert r.coal == "coal-calibrated" and r.shape == "sphere" and r.rolling_model == "edem"
    assert 0.45 <= r.solid_fraction <= 0.64, r.solid_fraction  # why: module docstring
    assert r.bulk_density == pytest.approx(r.solid_fraction * 1280.0, rel=1e-12)
    assert r.settled and r.final_ke_per_particle < 2e-6
    # the measurement volume keeps 2 diameters from the walls, the floor and the free surface
    d, half = 0.03, 0.5 * r.box_side
    assert r.box_side >= 10 * d
    np.testing.assert_allclose(r.measure_lo, (-half + 2 * d, -half + 2 * d, 2 * d), rtol=1e-12)
    np.testing.assert_allclose(r.measure_hi, (half - 2 * d, half - 2 * d, r.bed_height - 2 * d), rtol=1e-12)
    assert r.measure_hi[2] - r.measure_lo[2] >= d
    assert r.measured_volume == pytest.approx(float(np.prod(np.subtract(r.measure_hi, r.measure_lo))))
    # equal sub-volumes: their mean is the whole's fraction; the standard error is finite
    assert len(r.sub_fractions) == int(np.prod(r.splits)) >= 2
    assert np.mean(r.sub_fractions) == pytest.approx(r.solid_fraction, rel=1e-12)
    assert 0 < r.solid_fraction_sem < 0.05
    # every particle stayed inside the box
    assert np.all(np.abs(r.positions[:, :2]) <= half) and np.all(r.positions[:, 2] > 0)


def test_same_seed_same_bed(small_pour):
    again = bulk_density(seed=0, **SMALL)
    assert again.solid_fraction == small_pour.solid_fraction
    assert np.array_equal(again.positions, small_pour.positions)


@pytest.mark.parametrize("kwargs, name", [
    ({"n_particles": 5}, "n_particles"), ({"n_particles": 300}, "n_particles must be at least"),
    ({"radius": -0.01}, "radius"), ({"radius_spread": 0.7}, "radius_spread"), ({"density": 0.0}, "density"),
    ({"youngs_modulus": 0.0}, "youngs_modulus"), ({"seed": -1}, "seed"), ({"box_side": 0.1}, "box_side"),
    ({"margin": 0.5}, "margin"), ({"cloud_fraction": 0.5}, "cloud_fraction"), ({"ke_threshold": 0.0}, "ke_threshold"),
    ({"max_settle_time": float("nan")}, "max_settle_time"), ({"threads": 0}, "threads"),
    ({"coal": "granite"}, "unknown coal 'granite'"),
])
def test_bad_input_is_refused_before_any_work(kwargs, name, monkeypatch):
    def no_simulation(*a, **k):
        raise AssertionError("a simulation was built before the options were checked")

    monkeypatch.setattr(pour, "Simulation", no_simulation)
    monkeypatch.setattr(pour, "_cloud", no_simulation)
    with pytest.raises(ValueError, match=name):
        bulk_density(**kwargs)


def test_cli_prints_json_and_writes_the_files(tmp_path, capsys):
    out = tmp_path / "bd"
    rc = main(["calibrate", "bulk-density", "--particles", "800", "--youngs-modulus", "1e7", "--seeds", "1",
               "--ke-threshold", "2e-6", "--max-settle-time", "1", "--out", str(out), "--json"])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    assert s["coal"] == "coal-calibrated" and s["seeds"] == [0] and s["particles"] == 800
    assert 0.45 <= s["solid_fraction"] <= 0.64
    assert s["bulk_density_kg_m3"] == pytest.approx(1280.0 * s["solid_fraction"], rel=1e-12)
    for f in ("bulk_density.csv", "bulk_density.json", "bulk_density.png"):
        assert (out / f).stat().st_size > 0
    assert json.loads((out / "bulk_density.json").read_text())["bulk_density_kg_m3"] == s["bulk_density_kg_m3"]


def test_cli_reports_bad_options(capsys):
    assert main(["calibrate", "bulk-density", "--margin", "0.2"]) == 2
    assert "margin" in capsys.readouterr().err


def test_the_shearer_coal_carries_its_measured_bulk_density():
    """The record of ``drumopt calibrate bulk-density`` on its defaults (docs/calibration.md)."""
    cal = load_coal("coal-calibrated").calibration
    rho, phi = cal["bulk_density_kg_m3"], cal["bulk_solid_fraction"]
    assert rho == pytest.approx(phi * 1280.0, rel=1e-9)
    assert 0.45 <= phi <= 0.64 and 0 < cal["bulk_density_sem_kg_m3"] < 0.05 * rho
    assert cal["bulk_density_measurement"]["seeds"] == [0, 1, 2]
