"""Parallel bonds (docs/design.md §3.3) against closed-form solutions.

* axial oscillation of a bonded sphere: ω = √(kn A / m), to 0.5 %;
* a cantilever of bonded spheres under its own weight (quasi-static, smooth load ramp):
  tip deflection against Euler–Bernoulli for the same nodal loads, to 1 %;
* a hanging bar breaks in tension when its top bond's stress reaches σc, to 2 %;
* a bonded pair crushed axially breaks when its bond's compressive stress reaches σcc, under
  the load the bond and the Hertz contact in parallel carry together, to 1 %;
* broken bonds never heal, bonded pairs are not listed as contacts, and bad input is refused.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from dem import Interaction, Material, Simulation
from dem.simulation import SimulationError

R = 0.01  # sphere radius, m
E = 1e8  # Young's modulus, Pa (bond kn = E / 2R)
RHO = 2000.0


def _sim(gravity=(0.0, 0.0, 0.0), **kw) -> Simulation:
    sim = Simulation(gravity=gravity, **kw)
    sim.add_material(Material("rock", density=RHO, youngs_modulus=E, poisson_ratio=0.25))
    sim.set_interaction("rock", "rock", Interaction(restitution=0.5, sliding_friction=0.5, rolling_friction=0.0))
    return sim


def _chain(n: int, axis: int, gravity=(0.0, 0.0, 0.0), **bond_kw) -> Simulation:
    sim = _sim(gravity)
    pos = np.zeros((n, 3))
    pos[:, axis] = -np.arange(n) * 2 * R if axis == 2 else np.arange(n) * 2 * R
    sim.add_spheres(pos, R, material="rock")
    kw = dict(normal_strength=1e9, shear_strength=1e9)
    kw.update(bond_kw)
    assert sim.add_bonds(**kw) == n - 1
    sim.freeze([0])
    return sim


def _ramp_gravity(sim: Simulation, g: float, duration: float, chunk: float = 2e-3, stop=None) -> None:
    """Raise |g| (along −z) smoothly from 0 to g over ``duration`` s (half-cosine)."""
    while sim.time < duration - 1e-12:
        s = min(sim.time / duration, 1.0)
        sim.gravity[:] = (0.0, 0.0, -g * 0.5 * (1.0 - math.cos(math.pi * s)))
        sim.run(duration=chunk)
        if stop is not None and stop(sim):
            return
    sim.gravity[:] = (0.0, 0.0, -g)


@pytest.mark.parametrize("modulus", [None, 0.25 * E])
def test_axial_oscillation_frequency(modulus):
    """A sphere bonded to a held one, kicked along the bond: x(t) = v0/ω sin ωt with ω = √(kn A/m),
    kn = Ē/2R with the bond modulus Ē (default the material's E)."""
    k = (E if modulus is None else modulus) / (2 * R) * math.pi * R**2
    m = RHO * 4.0 / 3.0 * math.pi * R**3
    w = math.sqrt(k / m)
    sim = _sim(dt=2 * math.pi / w / 400)
    sim.add_spheres([[0, 0, 0], [2 * R, 0, 0]], R, material="rock", velocities=[[0, 0, 0], [1e-3, 0, 0]])
    sim.add_bonds(normal_strength=1e9, shear_strength=1e9, modulus=modulus)
    sim.freeze([0])
    xs, ts = [], []
    sim.run(duration=5 * 2 * math.pi / w, callback=lambda s: (xs.append(s.positions[1, 0] - 2 * R),
                                                               ts.append(s.time)), every=1)
    xs, ts = np.array(xs), np.array(ts)
    up = np.flatnonzero((xs[:-1] < 0) & (xs[1:] >= 0))
    tz = ts[up] - xs[up] * (ts[up + 1] - ts[up]) / (xs[up + 1] - xs[up])  # interpolated crossings
    period = float(np.mean(np.diff(tz)))
    assert period == pytest.approx(2 * math.pi / w, rel=5e-3)
    assert xs.max() == pytest.approx(1e-3 / w, rel=5e-3)
    # the incremental normal force is −kn A × the stretch (to the round-off of summed increments)
    assert sim.bonds["normal_force"][0] == pytest.approx(-k * (sim.positions[1, 0] - 2 * R), rel=1e-5)


def test_cantilever_deflects_as_euler_bernoulli():
    """21 bonded spheres clamped at one end, loaded by their own weight: tip deflection =
    Σ P x_m² (3L − x_m) / (6 E I) with E I = kn I L_b = E I_bond (L_b = 2R), to 1 %."""
    n, g = 21, 2.0
    sim = _chain(n, axis=0)
    _ramp_gravity(sim, g, duration=2.0)
    tips = []
    sim.run(duration=0.2, callback=lambda s: tips.append(-s.positions[-1, 2]), every=100)
    p = sim.masses[-1] * g
    x = np.arange(n) * 2 * R
    length = x[-1]
    inertia = math.pi * R**4 / 4
    expected = float(np.sum(p * x[1:] ** 2 * (3 * length - x[1:]) / (6 * E * inertia)))
    assert np.mean(tips) == pytest.approx(expected, rel=0.01)
    assert np.ptp(tips) < 0.02 * expected  # it is at rest (quasi-static load)
    assert sim.n_bonds == n - 1


def test_hanging_bar_breaks_at_its_strength():
    """Four spheres hanging from a held one: the top bond carries 4 m g and breaks when
    4 m g / A reaches σc (the others carry less and survive)."""
    n, sigma_c = 5, 2e3
    sim = _chain(n, axis=2, normal_strength=sigma_c, shear_strength=1e9)
    m = sim.masses[1]
    area = math.pi * R**2
    g_break = sigma_c * area / ((n - 1) * m)
    gs = []

    def broke(s):
        gs.append(-s.gravity[2])
        return s.n_bonds < n - 1

    _ramp_gravity(sim, 2.0 * g_break, duration=3.0, chunk=1e-3, stop=broke)
    assert sim.n_bonds == n - 2
    bonds = sim.bonds
    gone = np.flatnonzero(bonds["broken"])
    assert gone.tolist() == [0] and {int(bonds["i"][0]), int(bonds["j"][0])} == {0, 1}
    assert gs[-1] == pytest.approx(g_break, rel=0.02)
    # before it broke the bar stretched as the springs say: Σ (k m g / kn A) over its bonds
    # (checked in the cantilever test); after, it falls freely and the bond never heals
    sim.gravity[:] = (0.0, 0.0, -9.81)
    sim.run(duration=0.05)
    assert sim.n_bonds == n - 2 and sim.bonds["broken"][0] == 1


def test_bonded_pair_crushed_axially_breaks_at_its_compressive_strength():
    """A sphere bonded to a held one, pressed into it by a gravity ramped slowly along −x. Its
    bond (kn = E/2R, A = πR²) and, in parallel, the Hertz contact (E*, R* = R/2) carry the load:
    at an overlap u, m g = kn A u + 4/3 E* √R* u^1.5. The bond breaks in compression when
    kn u = σcc, i.e. at m g = kn A u_b + 4/3 E* √R* u_b^1.5 with u_b = σcc/kn (u_b = 0.08 R
    here, where the contact carries 9 % of the load: the bond alone would break 9 % earlier);
    to 1 %, and the break is recorded as compressive (code 3)."""
    sigma_cc = 4e6
    sim = _sim()
    sim.add_spheres([[0, 0, 0], [2 * R, 0, 0]], R, material="rock")
    sim.add_bonds(normal_strength=1e9, shear_strength=1e9, compressive_strength=sigma_cc, damping=0.3)
    sim.freeze([0])
    kn = E / (2 * R)
    area = math.pi * R**2
    u_b = sigma_cc / kn
    e_star = E / (2 * (1 - 0.25**2))
    load_b = kn * area * u_b + 4.0 / 3.0 * e_star * math.sqrt(R / 2) * u_b**1.5
    m = float(sim.masses[1])
    g_break = load_b / m
    gs = []
    duration = 0.2
    while sim.n_bonds == 1 and sim.time < duration:
        g = 1.3 * g_break * min(sim.time / duration, 1.0)
        sim.gravity[:] = (-g, 0.0, 0.0)
        gs.append(g)
        sim.run(duration=2e-5)
    assert sim.n_bonds == 0 and sim.bonds["broken"][0] == 3
    assert gs[-1] == pytest.approx(g_break, rel=0.01)
    assert abs(gs[-1] / (sigma_cc * area / m) - 1) > 0.05  # not the bond-only load


def test_bonded_pairs_are_not_listed_as_contacts_and_broken_bonds_make_contacts():
    """A bonded pair pushed together is held by the bond and the contact in parallel (not listed
    as a contact); once the bond fails under tension the pair is free, and touching again gives
    a contact."""
    sim = _sim()
    sim.add_spheres([[0, 0, 0], [2 * R - 1e-5, 0, 0]], R, material="rock")
    sim.add_bonds(normal_strength=1e3, shear_strength=1e9)
    sim.run(steps=1)
    assert sim.n_contacts == 0 and sim.n_bonds == 1
    sim.set_velocities([[-0.5, 0, 0], [0.5, 0, 0]])  # pull apart: the bond breaks
    sim.run(steps=200)
    assert sim.n_bonds == 0
    assert sim.bonds["broken"][0] == 1
    sim.set_velocities([[0.5, 0, 0], [-0.5, 0, 0]])  # come back together: Hertz, no bond
    d0 = np.linalg.norm(np.diff(sim.positions, axis=0))
    steps = int((d0 - 2 * R) / 1.0 / sim.dt) + 5
    sim.run(steps=steps)
    assert sim.n_contacts == 1 and sim.n_bonds == 0


def test_bond_time_step_limits_dt():
    sim = _sim()
    sim.add_spheres([[0, 0, 0], [2 * R, 0, 0]], R, material="rock")
    dt_hertz = sim.dt
    assert sim.bond_time_step == math.inf
    sim.add_bonds(normal_strength=1e9, shear_strength=1e9, normal_stiffness=1e12)
    assert sim.dt == pytest.approx(0.2 * sim.bond_time_step) and sim.dt < dt_hertz


def test_frozen_particles_do_not_move():
    sim = _sim(gravity=(0, 0, -9.81))
    sim.add_spheres([[0, 0, 0], [1, 0, 0]], R, material="rock")
    sim.freeze([0])
    sim.run(steps=100)
    assert np.all(sim.positions[0] == 0.0) and sim.positions[1, 2] < 0.0
    assert sim.frozen.tolist() == [True, False]
    sim.unfreeze([0])
    sim.run(steps=100)
    assert sim.positions[0, 2] < 0.0


@pytest.mark.parametrize("kw, match", [
    (dict(normal_strength=0.0, shear_strength=1.0), "normal_strength"),
    (dict(normal_strength=1.0, shear_strength=-1.0), "shear_strength"),
    (dict(normal_strength=1.0, shear_strength=1.0, radius_multiplier=1.5), "radius_multiplier"),
    (dict(normal_strength=1.0, shear_strength=1.0, damping=2.0), "damping"),
    (dict(normal_strength=1.0, shear_strength=1.0, gap=1.0), "gap"),
    (dict(normal_strength=1.0, shear_strength=1.0, normal_stiffness=-1.0), "normal_stiffness"),
    (dict(normal_strength=1.0, shear_strength=1.0, modulus=0.0), "modulus"),
    (dict(normal_strength=1.0, shear_strength=1.0, modulus=1e8, normal_stiffness=1e9), "not both"),
    (dict(normal_strength=1.0, shear_strength=1.0, ids=[5]), "ids"),
    (dict(normal_strength=1.0, shear_strength=1.0, compressive_strength=0.0), "compressive_strength"),
])
def test_bad_bond_input(kw, match):
    sim = _sim()
    sim.add_spheres([[0, 0, 0], [2 * R, 0, 0]], R, material="rock")
    with pytest.raises(ValueError, match=match):
        sim.add_bonds(**kw)


def test_unstable_bond_reports_dt():
    """A time step far above the bonds' stable step is caught, naming dt_fraction."""
    k = E / (2 * R) * math.pi * R**2
    m = RHO * 4.0 / 3.0 * math.pi * R**3
    sim = _sim(dt=3.0 / math.sqrt(k / m))
    sim.add_spheres([[0, 0, 0], [2 * R, 0, 0]], R, material="rock", velocities=[[0, 0, 0], [1e-3, 0, 0]])
    sim.add_bonds(normal_strength=1e9, shear_strength=1e9)
    with pytest.raises(SimulationError, match="dt_fraction"):
        sim.run(steps=400)
