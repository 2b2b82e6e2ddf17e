"""Rolling resistance: EPSD2 vs constant directional torque (CDT) vs EDEM's standard rolling
friction vs none, against the rigid-body results for a solid sphere (and a clump) rolling
without slip on a plane.

With a rolling torque of magnitude M = μr R Fn opposing the rolling (docs/design.md §3.2, wall
R* = R), m a = F and I α = −R F − M with a = R α give a = −M R/(I + m R²) = −(5/7) μr g on
the flat; on a slope θ (gravity tilted, plane fixed) a = (5/7) g (sin θ − μr cos θ) once
tan θ > μr, and the sphere is held for tan θ < μr. Without resistance it keeps rolling.
One sphere (run on one thread by the engine's small-system rule).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from dem import Interaction, Simulation
from dem.materials import COAL, STEEL, effective_moduli

R = 0.01
G = 9.81
MU_R = 0.1  # coal–steel rolling friction for these tests (default 0.05)


def _rolling_sphere(model, v0, theta=0.0):
    """Sphere rolling without slip at v0 along +x on the plane z = 0, gravity tilted by θ
    toward +x, started at the Hertz static overlap."""
    sim = Simulation(gravity=(G * math.sin(theta), 0.0, -G * math.cos(theta)), rolling_model=model)
    sim.set_interaction("coal", "steel", Interaction(0.5, 0.51, MU_R))
    m = COAL.density * 4.0 / 3.0 * math.pi * R**3
    e_star, _ = effective_moduli(COAL, STEEL)
    delta = (m * G * math.cos(theta) / (4.0 / 3.0 * e_star * math.sqrt(R))) ** (2.0 / 3.0)
    sim.add_spheres([[0.0, 0.0, R - delta]], R, velocities=[[v0, 0, 0]], angular_velocities=[[0, v0 / R, 0]])
    sim.add_plane()
    return sim


def _history(sim, duration, every=100):
    out = []
    sim.run(duration=duration, every=every,
            callback=lambda s: out.append((s.time, s.positions[0, 0], s.velocities[0, 0],
                                           s.angular_velocities[0, 1], s.kinetic_energy)))
    return np.array(out)


def _acceleration(h, t_from=0.05):
    m = h[:, 0] > t_from
    return float(np.polyfit(h[m, 0], h[m, 2], 1)[0])


@pytest.mark.parametrize("model", ["cdt", "epsd2", "edem"])
def test_rolling_sphere_decelerates_at_five_sevenths_mu_r_g(model):
    """CDT: constant torque μr R Fn → a = −(5/7) μr g. EPSD2: the spring saturates after a
    rolling angle μr R Fn / kr ≈ 1e-5 rad, so while rolling it applies the same limiting
    torque and the same deceleration. EDEM: μr Fn Ri with Ri the centre-to-contact distance
    R − δ (δ/R ≈ 1e-4 here, below the tolerance). Fit over 0.05–0.35 s: rel. 1e-3 (measured 8e-6);
    it keeps rolling without slip (|v − R ω| < 1e-4 v0)."""
    v0 = 0.5
    h = _history(_rolling_sphere(model, v0), 0.35)
    a = _acceleration(h)
    assert a == pytest.approx(-5.0 / 7.0 * MU_R * G, rel=1e-3)
    assert np.abs(h[:, 2] - R * h[:, 3]).max() < 1e-4 * v0


def test_epsd2_and_cdt_reach_the_same_limiting_torque():
    """Rolling continuously, EPSD2 and CDT decelerate identically (rel. 1e-6)."""
    a = [_acceleration(_history(_rolling_sphere(m, 0.5), 0.2)) for m in ("cdt", "epsd2")]
    assert a[1] == pytest.approx(a[0], rel=1e-6)


def test_without_rolling_resistance_the_sphere_keeps_rolling():
    """rolling_model='none': kinetic energy conserved to rel. 1e-6 over 0.35 s (measured
    1e-13; the sphere starts at the static overlap, so no normal oscillation is excited)
    and the speed stays v0 to rel. 1e-4."""
    v0 = 0.5
    h = _history(_rolling_sphere("none", v0), 0.35)
    assert np.abs(h[:, 4] / h[0, 4] - 1).max() < 1e-6
    assert np.abs(h[:, 2] / v0 - 1).max() < 1e-4
    assert h[-1, 1] == pytest.approx(v0 * h[-1, 0], rel=1e-4)


@pytest.mark.parametrize("model,hold", [("epsd2", 1e-6), ("cdt", 2e-5), ("edem", 2e-5)])
def test_rolling_resistance_holds_a_sphere_below_the_critical_slope(model, hold):
    """tan θ = 0.8 μr: the rolling torque needed (m g sin θ R) is below the cap μr R m g
    cos θ, so a sphere released at rest stays put. EPSD2 holds it elastically (creep
    < 1e-6 m in 0.3 s, measured 6e-8); CDT and EDEM have no static state — its torque flips with the
    sign of ω — and jitters in place (< 2e-5 m, measured 3e-6)."""
    theta = math.atan(0.8 * MU_R)
    h = _history(_rolling_sphere(model, 0.0, theta), 0.3)
    assert np.abs(h[:, 1]).max() < hold
    assert np.abs(h[:, 2]).max() < 100 * hold  # no rolling away


@pytest.mark.parametrize("model", ["epsd2", "cdt", "edem", "none"])
def test_sphere_rolls_down_a_slope_above_the_critical_angle(model):
    """tan θ = 1.2 μr (and 0.8 μr without resistance): a = (5/7) g (sin θ − μr cos θ),
    μr = 0 for 'none'; rel. 1e-3 (measured 1e-5), rolling without slip."""
    for f in (1.2, 0.8) if model == "none" else (1.2,):
        theta = math.atan(f * MU_R)
        h = _history(_rolling_sphere(model, 0.0, theta), 0.3)
        mu = 0.0 if model == "none" else MU_R
        want = 5.0 / 7.0 * G * (math.sin(theta) - mu * math.cos(theta))
        assert _acceleration(h) == pytest.approx(want, rel=1e-3)
        assert np.abs(h[:, 2] - R * h[:, 3]).max() < 1e-3 * abs(h[-1, 2])


def _two_spheres(model, mu_r=0.2, delta=2e-5):
    """Sphere 0 spinning at 30 rad/s about y, normal to the line of centres (x); sphere 1 at
    rest; no gravity, no sliding friction (so Ft = 0), overlap ``delta``. Returns (sim, |Fn|)."""
    sim = Simulation(gravity=(0.0, 0.0, 0.0), rolling_model=model)
    sim.set_interaction("coal", "coal", Interaction(0.5, 0.0, mu_r))
    sim.add_spheres([[0.0, 0.0, 0.0], [2 * R - delta, 0.0, 0.0]], R,
                    angular_velocities=[[0.0, 30.0, 0.0], [0.0, 0.0, 0.0]])
    sim.run(steps=1)
    return sim, float(np.linalg.norm(sim.forces[0]))


def _overlap(sim):
    """The pair's overlap (m) at the state its forces were computed in."""
    return 2 * R - float(np.linalg.norm(sim.positions[1] - sim.positions[0]))


def test_edem_torque_acts_on_each_body_from_its_own_spin():
    """EDEM: τi = −μr Fn Ri ω̂i with Ri the distance from i's centre to the contact point, R − δ/2:
    the spinning sphere gets −μr Fn (R − δ/2) ŷ (rel. 1e-9), the one at rest none (its own ω is
    0). CDT on the same pair: ∓μr Fn R* ŷ on the two, R* = R/2 — half the spinning sphere's
    torque, and an equal and opposite one on the sphere at rest."""
    mu_r = 0.2
    sim, fn = _two_spheres("edem", mu_r)
    t = sim.torques
    assert fn > 0
    assert t[0] == pytest.approx([0.0, -mu_r * fn * (R - 0.5 * _overlap(sim)), 0.0], rel=1e-9, abs=1e-15)
    assert np.abs(t[1]).max() < 1e-15
    sim, fn = _two_spheres("cdt", mu_r)
    t = sim.torques
    assert t[0] == pytest.approx([0.0, -mu_r * fn * R / 2, 0.0], rel=1e-9, abs=1e-15)
    assert t[1] == pytest.approx([0.0, mu_r * fn * R / 2, 0.0], rel=1e-9, abs=1e-15)


def test_edem_clump_lever_is_the_distance_to_the_clump_centre():
    """A 'straight' clump (three members in a row along x, spacing s = 1.6 r) lying on the plane
    rolls along y about its long axis. Each member carries m g/3; the EDEM torque is
    μr (m g/3) Σ Ri with Ri the distance from the *clump's* centre of mass to the member's
    contact point: r − δ for the middle member and √(s² + (r − δ)²) for the two ends (the
    member radius would give 3 (r − δ)). Rolling without slip, m a = Ft and I α = −r Ft − M give
    a = −M r/(I + m r²), I the moment about the long axis (the smallest principal moment).
    Fit over 0.05–0.3 s, rel. 2e-3."""
    mu_r = 0.1
    probe = Simulation()
    probe.add_clumps([[0.0, 0.0, 0.0]], "straight", scale=0.015)
    r, m = float(probe.radii[0]), float(probe.clump_masses[0])
    e_star, _ = effective_moduli(COAL, STEEL)
    delta = (m * G / 3.0 / (4.0 / 3.0 * e_star * math.sqrt(r))) ** (2.0 / 3.0)  # static, each member
    sim = Simulation(gravity=(0.0, 0.0, -G), rolling_model="edem")
    sim.set_interaction("coal", "steel", Interaction(0.5, 0.51, mu_r))
    v0 = 0.5
    sim.add_clumps([[0.0, 0.0, r - delta]], "straight", scale=0.015, velocities=[[0.0, v0, 0.0]],
                   angular_velocities=[[-v0 / r, 0.0, 0.0]])
    sim.add_plane()
    xs = np.sort(sim.positions[:, 0])
    s = xs[2] - xs[1]
    assert s == pytest.approx(1.6 * r, rel=1e-6)
    h = []
    sim.run(duration=0.3, every=100, callback=lambda q: h.append((q.time, q.clump_velocities[0, 1])))
    h = np.array(h)
    sel = h[:, 0] > 0.05
    a = float(np.polyfit(h[sel, 0], h[sel, 1], 1)[0])
    lever = (r - delta) + 2.0 * math.hypot(s, r - delta)
    moment = mu_r * m * G / 3.0 * lever
    inertia = float(sim.clump_inertia[0].min())
    assert a == pytest.approx(-moment * r / (inertia + m * r * r), rel=2e-3)
    # the member-radius lever (a sphere's law applied per member) would be 25 % off
    assert abs(a / (-mu_r * m * G * (r - delta) * r / (inertia + m * r * r)) - 1) > 0.5
