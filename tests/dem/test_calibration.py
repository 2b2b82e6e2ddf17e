"""The calibration tests (``drumopt calibrate``): rebound, sliding, repose — on reduced sizes.

Tolerances and why:

* Rebound of a sphere: H1 = e_r² × drop height exactly for a rigid drop, e_r the restitution the
  clamped damped-Hertz law realises (docs/restitution.md). At dt = 5 % of the Rayleigh time
  (~70 steps per impact) the engine's e_r matches the ODE to ~3e-4 (docs), so H1 to ~1e-3
  relative; allowed 0.5 %.
* Sliding: the onset is detected at 10 µm/s, ~0.02° after the true onset at 5 °/s (module
  docstring), and the Mindlin spring's elastic creep before it is ~3e-8 m/s: the flat shapes
  slide at atan μs within 0.1°, asked within 1°; the ball rolls at atan μr (the model's
  prediction, tan θc = μr with R* = R at a wall) within 0.1°.
* Repose: the measurement on a synthetic cone is exact up to round-off (1e-9°); a small heap
  (120 lumps, 1 seed) must lie in 10°–50°: these five-sphere pyramids heap at ~22° at the
  defaults (docs/calibration.md), and a small heap's flank is shorter and noisier.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from dem.calibration import measure_repose_angle, realised_restitution, run_rebound, run_sliding
from dem.calibration.rebound import drop, fit_exponential
from dem.calibration.repose import run_repose
from dem.calibration.sliding import tip_angle
from dem.materials import COAL_STEEL
from studies.cli import main


# --------------------------------------------------------------------------- rebound
def test_rebound_increases_with_restitution_and_fits_an_exponential():
    r = run_rebound(restitutions=(0.2, 0.4, 0.6, 0.8), orientations=2, compare_sphere=False, dt_fraction=0.2)
    h = r["table"]["H1_pyramid_mean_m"].to_numpy()
    assert np.all(np.diff(h) > 0), h
    assert np.all(h > 0) and np.all(h < 0.35)
    assert r["summary"]["fits"]["pyramid"]["r2"] > 0.95
    assert r["summary"]["fits"]["pyramid"]["b"] > 0


def test_rebound_of_a_sphere_is_realised_restitution_squared_times_drop_height():
    e_r = realised_restitution(0.9)
    assert e_r == pytest.approx(0.9020, abs=5e-4)  # docs/restitution.md
    h = drop(0.9, "sphere", 0.35, dt_fraction=0.05)["H1"]
    assert h == pytest.approx(e_r**2 * 0.35, rel=5e-3)


def test_rebound_same_seed_same_numbers():
    a = run_rebound(restitutions=(0.3, 0.7), orientations=1, compare_sphere=False, dt_fraction=0.2, seed=3)
    b = run_rebound(restitutions=(0.3, 0.7), orientations=1, compare_sphere=False, dt_fraction=0.2, seed=3)
    assert np.array_equal(a["per_drop"]["H1"].to_numpy(), b["per_drop"]["H1"].to_numpy())


def test_exponential_fit_recovers_exact_data():
    e = np.linspace(0.1, 0.9, 9)
    f = fit_exponential(e, 0.01 * np.exp(2.5 * e))
    assert f["a"] == pytest.approx(0.01, rel=1e-6) and f["b"] == pytest.approx(2.5, rel=1e-6)
    assert f["r2"] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("kwargs, name", [({"restitutions": (0.5,)}, "restitutions"),
                                          ({"restitutions": (0.2, 1.5)}, "restitutions"),
                                          ({"orientations": -1}, "orientations"),
                                          ({"drop_height": 0.0}, "drop_height"),
                                          ({"youngs_modulus": -1.0}, "youngs_modulus"),
                                          ({"shape": "cube"}, "shape")])
def test_rebound_rejects_bad_options(kwargs, name):
    with pytest.raises(ValueError, match=name):
        run_rebound(**kwargs)


# --------------------------------------------------------------------------- sliding
def test_flat_shapes_slide_at_atan_mu_s_and_the_ball_rolls_at_atan_mu_r():
    # the flat shapes' ramp starts at 22° (well below atan μs = 27°) to save time
    ball = run_sliding(shapes=("sphere",), rate=5.0)["table"]
    flat = run_sliding(shapes=("straight", "square"), rate=5.0, start_angle=22.0)["table"]
    t = pd.concat([ball, flat]).set_index("shape")
    slide = math.degrees(math.atan(COAL_STEEL.sliding_friction))
    roll = math.degrees(math.atan(COAL_STEEL.rolling_friction))
    for s in ("straight", "square"):
        assert t.loc[s, "mode"] == "slide"
        assert t.loc[s, "critical_angle_deg"] == pytest.approx(slide, abs=1.0)
        assert t.loc[s, "critical_angle_deg"] >= slide - 0.05  # never before the Coulomb limit
        assert t.loc[s, "implied_mu_s"] == pytest.approx(COAL_STEEL.sliding_friction, abs=0.02)
    assert t.loc["sphere", "mode"] == "roll"
    assert t.loc["sphere", "critical_angle_deg"] == pytest.approx(roll, abs=0.1)
    assert t.loc["sphere", "implied_mu_r"] == pytest.approx(COAL_STEEL.rolling_friction, abs=0.002)


def test_tip_angles_are_above_the_sliding_angle():
    # statics: the pyramid tips at atan(0.8 / 1.226) ≈ 33°, the square at atan(0.8) ≈ 38.7°
    assert tip_angle("square") == pytest.approx(math.degrees(math.atan(0.8)), abs=1e-6)
    assert 32.0 < tip_angle("pyramid") < 34.0
    assert tip_angle("sphere") == math.inf


def test_sliding_rejects_bad_options():
    with pytest.raises(ValueError, match="rate"):
        run_sliding(rate=0.0)
    with pytest.raises(ValueError, match="shapes"):
        run_sliding(shapes=("ball",))


# --------------------------------------------------------------------------- repose
def _synthetic_cone(alpha_deg, height=0.2, r=0.009, n=3000, seed=0, centre=(0.03, -0.02)):
    """Spheres on a plate at z = 0 whose tops lie exactly on the cone z = height − ρ tan α
    (on a polar grid fine enough that every radial bin of every sector holds some) or below it
    (``n`` random ones)."""
    rng = np.random.default_rng(seed)
    t = math.tan(math.radians(alpha_deg))
    rr, pp = np.meshgrid(np.arange(0.0, height / t, 0.5 * r), np.arange(0.0, 2 * np.pi, np.pi / 32))
    rho = np.r_[rr.ravel(), rng.uniform(0, height / t, n)]
    phi = np.r_[pp.ravel() + 1e-3, rng.uniform(0, 2 * np.pi, n)]
    depth = np.r_[np.zeros(rr.size), rng.uniform(0.001, 0.05, n)]
    z = height - rho * t - depth - r
    pos = np.column_stack([centre[0] + rho * np.cos(phi), centre[1] + rho * np.sin(phi), z])
    return pos, np.full(len(z), r)


@pytest.mark.parametrize("alpha", [25.0, 37.8, 45.0])
def test_measurement_recovers_a_synthetic_cone_exactly(alpha):
    pos, rad = _synthetic_cone(alpha)
    m = measure_repose_angle(pos, rad, centre=(0.03, -0.02))
    assert m["angle_deg"] == pytest.approx(alpha, abs=1e-9)
    assert m["pooled_angle_deg"] == pytest.approx(alpha, abs=1e-9)
    assert np.all(np.abs(m["sector_angles_deg"] - alpha) < 1e-9)
    # with the default centre (the median x, y of the spheres) it is close, not exact
    assert measure_repose_angle(pos, rad)["angle_deg"] == pytest.approx(alpha, abs=0.5)


def test_measurement_rejects_bad_options():
    pos, rad = _synthetic_cone(30.0, n=100)
    with pytest.raises(ValueError, match="band"):
        measure_repose_angle(pos, rad, band=(0.8, 0.2))
    with pytest.raises(ValueError, match="sectors"):
        measure_repose_angle(pos, rad, sectors=0)


@pytest.mark.parametrize("name,shape", [("coal-calibrated", "sphere"), ("table1-pyramid", "pyramid")])
def test_small_heap_has_a_plausible_angle(name, shape):
    """A small heap (300 particles, E = 1e7 Pa) of the shearer's coal (spheres) and of the Table 1
    pyramid lumps (EDEM rolling both) stands at a plausible angle, with a finite uncertainty, and
    comes to rest (EDEM's law leaves a kinetic-energy floor of ~1e-7 J per particle,
    docs/rolling.md)."""
    r = run_repose(particles=300, seeds=1, youngs_modulus=1e7, lift_speed=0.2, coal=name)
    s = r["summary"]
    assert 10.0 <= s["angle_deg"] <= 50.0, s["angle_deg"]
    assert s["coal"] == name and s["shape"] == shape and s["rolling_model"] == "edem"
    assert 0 < s["angle_sem_deg"] < 10
    assert r["table"]["final_ke_per_lump_J"].iloc[0] < 1e-6


@pytest.mark.parametrize("kwargs, name", [({"particles": 5}, "particles"), ({"seeds": 0}, "seeds"),
                                          ({"youngs_modulus": 0.0}, "youngs_modulus"),
                                          ({"lift_speed": -0.1}, "lift_speed")])
def test_repose_rejects_bad_options(kwargs, name):
    with pytest.raises(ValueError, match=name):
        run_repose(**kwargs)


@pytest.mark.slow
def test_repose_of_the_shearer_coal_is_the_source_study_angle():
    """The Done-when of the coal calibration: `drumopt calibrate repose` on its defaults (the
    shearer's coal, 2000 particles, E = 1e8 Pa, seeds 0-2) gives 37.8° ± 3° (the seeds' mean).
    The calibration (`drumopt calibrate fit`) used other seeds, so this is a fresh check."""
    from dem.shearer.config import CoalConfig

    r = run_repose()
    assert r["summary"]["coal"] == CoalConfig().model
    assert abs(r["summary"]["angle_deg"] - 37.8) <= 3.0, r["summary"]


# --------------------------------------------------------------------------- CLI
def test_cli_rebound_writes_csv_and_png(tmp_path, capsys):
    out = tmp_path / "reb"
    rc = main(["calibrate", "rebound", "--out", str(out), "--restitutions", "0.3,0.6,0.9", "--orientations", "1",
               "--no-sphere", "--dt-fraction", "0.2"])
    assert rc == 0
    for f in ("rebound.csv", "rebound_drops.csv", "rebound.json", "rebound.png"):
        assert (out / f).stat().st_size > 0
    assert "fit pyramid" in capsys.readouterr().out


def test_cli_reports_bad_options(capsys):
    assert main(["calibrate", "repose", "--particles", "3"]) == 2
    assert "particles" in capsys.readouterr().err


def test_repose_same_seed_same_heap():
    from dem.calibration.repose import build_heap

    a = build_heap(40, seed=5, youngs_modulus=1e7, lift_speed=0.3)
    b = build_heap(40, seed=5, youngs_modulus=1e7, lift_speed=0.3)
    assert np.array_equal(a["positions"], b["positions"])
