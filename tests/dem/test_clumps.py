"""Rigid multi-sphere clumps (docs/design.md §3.4): mass properties of sphere unions, torque-free
rigid-body rotation (conservation, precession, the intermediate-axis flip), resting
contact forces, free fall, no self-contact, mixed systems, bad inputs, VTK output."""
from __future__ import annotations

import math

import meshio
import numpy as np
import pytest
from numpy.polynomial import Polynomial as P

from dem import Interaction, Material, Simulation
from dem.clumps import SHAPES, mass_properties, named_shape, quat_to_matrix

SOFT = Material("soft", density=1280.0, youngs_modulus=1e7, poisson_ratio=0.28)
RHO = 1280.0  # kg/m³, coal


def _soft(sim):
    sim.add_material(SOFT)
    sim.set_interaction("soft", "soft", Interaction(0.5, 0.5, 0.1))
    sim.set_interaction("soft", "steel", Interaction(0.5, 0.5, 0.05))
    return sim


def _axis_frame(u):
    """A rotation matrix whose third column is the unit vector u."""
    u = np.asarray(u, float) / np.linalg.norm(u)
    a = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return np.column_stack([a, np.cross(u, a), u])


def _union_pair_analytic(r1, r2, d):
    """Volume, centre (along the axis from sphere 1) and (axial, transverse) moments of
    inertia per unit density of the union of spheres r1 at s = 0 and r2 at s = d, from exact
    slice integrals: each side of the radical plane s* is one sphere's part."""
    s_star = (d * d + r1 * r1 - r2 * r2) / (2 * d)
    a1 = P([r1 * r1, 0, -1])  # a(s)² of sphere 1
    a2 = P([r2 * r2 - d * d, 2 * d, -1])  # of sphere 2: r2² − (s − d)²
    s = P([0, 1])

    def integral(f1, f2):
        return (f1.integ()(s_star) - f1.integ()(-r1)) + (f2.integ()(d + r2) - f2.integ()(s_star))

    V = math.pi * integral(a1, a2)
    sc = math.pi * integral(s * a1, s * a2) / V
    # a disc of radius a: ∫x² dA = π a⁴ / 4 per transverse axis
    q_perp = math.pi / 4 * integral(a1 * a1, a2 * a2)
    q_ax = math.pi * integral((s - sc) ** 2 * a1, (s - sc) ** 2 * a2)
    return V, sc, 2 * q_perp, q_perp + q_ax


# --------------------------------------------------------------------------- mass properties


def test_single_sphere_clump_is_exact():
    sim = Simulation()
    sim.add_clumps([[0, 0, 0.1]], "sphere", scale=0.012)
    m = RHO * 4 / 3 * math.pi * 0.012**3
    np.testing.assert_allclose(sim.clump_masses, [m], rtol=1e-14)
    np.testing.assert_allclose(sim.clump_inertia, [[0.4 * m * 0.012**2] * 3], rtol=1e-14)
    np.testing.assert_allclose(sim.radii, [0.012], rtol=1e-14)
    np.testing.assert_allclose(sim.positions, [[0, 0, 0.1]], atol=1e-16)
    np.testing.assert_allclose(sim.masses, [m], rtol=1e-14)  # the member's contact mass is the clump's


def test_disjoint_spheres_parallel_axis_theorem():
    r1, r2, d = 1.0, 0.6, 2.1  # 0.5 apart: the union is the two spheres
    u = np.array([1.0, 2.0, 2.0]) / 3.0  # off the integration grid's axes
    c = np.array([[0.3, -0.2, 0.1], [0.3, -0.2, 0.1] + d * u])
    m, com, J = mass_properties(c, [r1, r2], density=1.0)
    m1, m2 = 4 / 3 * math.pi * r1**3, 4 / 3 * math.pi * r2**3
    mt = m1 + m2
    assert abs(m / mt - 1) < 1e-5  # measured 3e-7
    np.testing.assert_allclose(com, (m1 * c[0] + m2 * c[1]) / mt, rtol=0, atol=1e-5 * r2)  # measured 4e-7 r2
    i_ax = 0.4 * (m1 * r1**2 + m2 * r2**2)
    i_tr = i_ax + m1 * m2 / mt * d * d  # parallel-axis theorem
    R = _axis_frame(u)
    J_ref = R @ np.diag([i_tr, i_tr, i_ax]) @ R.T
    assert np.abs(J - J_ref).max() / i_ax < 1e-5  # measured 1.3e-6


@pytest.mark.parametrize("r1, r2, d", [(1.0, 1.0, 1.6), (1.0, 0.7, 1.2), (1.0, 0.5, 0.8)])
def test_overlapping_pair_matches_analytic_union(r1, r2, d):
    V, sc, i_ax, i_tr = _union_pair_analytic(r1, r2, d)
    # the union is smaller than the two spheres: the lens is counted once
    h1 = r1 - (d * d + r1 * r1 - r2 * r2) / (2 * d)
    h2 = r2 - (d * d + r2 * r2 - r1 * r1) / (2 * d)
    lens = math.pi / 3 * (h1 * h1 * (3 * r1 - h1) + h2 * h2 * (3 * r2 - h2))
    assert V == pytest.approx(4 / 3 * math.pi * (r1**3 + r2**3) - lens, rel=1e-12)
    u = np.array([2.0, -1.0, 2.0]) / 3.0
    x1 = np.array([0.1, 0.05, -0.2])
    m, com, J = mass_properties(np.array([x1, x1 + d * u]), [r1, r2], density=1.0)
    assert abs(m / V - 1) < 1e-5  # measured ≤ 6e-7
    np.testing.assert_allclose(com, x1 + sc * u, rtol=0, atol=1e-5 * r2)
    R = _axis_frame(u)
    J_ref = R @ np.diag([i_tr, i_tr, i_ax]) @ R.T
    assert np.abs(J - J_ref).max() / i_ax < 1e-5  # measured ≤ 1.9e-6
    # and through the API, at coal density, scaled to a volume-equivalent radius of 15 mm
    sim = Simulation()
    sim.add_clumps([[0, 0, 0]], [(x1, r1), (x1 + d * u, r2)], scale=0.015)
    f = 0.015 / (3 * V / (4 * math.pi)) ** (1 / 3)
    np.testing.assert_allclose(sim.clump_masses, [RHO * 4 / 3 * math.pi * 0.015**3], rtol=1e-12)
    np.testing.assert_allclose(np.sort(sim.clump_inertia[0]), np.sort([i_ax, i_tr, i_tr]) * RHO * f**5, rtol=1e-5)
    np.testing.assert_allclose(sim.radii, [f * r1, f * r2], rtol=1e-5)  # f from the numerical volume


@pytest.mark.parametrize("name", SHAPES)
def test_named_shapes_volume_equivalent_radius(name):
    sh = named_shape(name)
    sim = Simulation()
    sim.add_clumps([[0, 0, 0], [1, 0, 0]], name)  # default scale: 15 mm
    np.testing.assert_allclose(sim.clump_masses, RHO * 4 / 3 * math.pi * 0.015**3, rtol=1e-12)
    assert sim.n_clumps == 2 and sim.n_particles == 2 * len(sh.radii)
    # the clump centre is the members' centre of mass (equal spheres, symmetric shapes)
    x = sim.positions.reshape(2, -1, 3)
    if name != "pyramid":
        np.testing.assert_allclose(x.mean(axis=1), sim.clump_positions, atol=1e-12)
    else:  # apex above the base: the centre lies between the base plane and the apex
        z = x[0, :, 2]
        assert z[:4].max() < sim.clump_positions[0, 2] < z[4]


def test_orientation_round_trip_and_member_placement():
    shape = [((0.0, 0.0, 0.0), 0.01), ((0.016, 0.0, 0.0), 0.01), ((0.0, 0.012, 0.003), 0.008)]
    rng = np.random.default_rng(3)
    q = rng.normal(size=(3, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    pos = rng.uniform(-1, 1, (3, 3))
    sim = Simulation()
    sim.add_clumps(pos, shape, orientations=q)
    qo = sim.clump_orientations
    np.testing.assert_allclose(np.abs(np.sum(qo * q, axis=1)), 1.0, atol=1e-12)  # q or −q
    offs = np.array([o for o, _ in shape])
    _, com, _ = mass_properties(offs, [r for _, r in shape])
    want = pos[:, None, :] + np.einsum("nij,kj->nki", quat_to_matrix(q), offs - com)
    np.testing.assert_allclose(sim.positions, want.reshape(-1, 3), atol=1e-12)
    np.testing.assert_array_equal(sim.particle_clumps, np.repeat([0, 1, 2], 3))


# --------------------------------------------------------------------------- torque-free rotation

_TOP = [((0.0, 0.0, 0.0), 0.01), ((0.016, 0.0, 0.0), 0.01), ((0.0, 0.012, 0.0), 0.008)]


def _body_momentum(sim):
    return quat_to_matrix(sim._c.quat[0]).T @ sim.clump_angular_momenta[0]


def test_free_asymmetric_top_conserves_energy_momentum_and_flips():
    """Spin about the intermediate axis with a 1e-3 perturbation: over 4 s (13 spin periods,
    20000 steps of dt·ω = 0.004) the body-frame momentum turns over (the Dzhanibekov flip)
    twice, while KE and the world angular momentum stay constant."""
    sim = Simulation(gravity=(0, 0, 0), dt=2e-4)
    sim.add_clumps([[0, 0, 0]], _TOP)
    inertia = sim.clump_inertia[0]
    assert np.all(np.diff(inertia) > 0.1 * inertia[0])  # a genuinely asymmetric top
    om = 20.0
    wb = np.array([1e-3, 1.0, 1e-3]) * om  # body frame: about the intermediate axis
    sim.set_clump_angular_velocities([quat_to_matrix(sim._c.quat[0]) @ wb])
    l0, e0 = sim.clump_angular_momenta[0], sim.kinetic_energy
    np.testing.assert_allclose(e0, 0.5 * np.sum(inertia * wb**2), rtol=1e-12)
    e, lw, b = [], [], []
    for _ in range(200):
        sim.run(steps=100)
        e.append(sim.kinetic_energy)
        lw.append(sim.clump_angular_momenta[0])
        b.append(_body_momentum(sim))
    e, lw, b = np.array(e), np.array(lw), np.array(b)
    assert np.abs(e / e0 - 1).max() < 1e-6  # measured 2.3e-7, bounded (no drift)
    assert np.abs(lw - l0).max() / np.linalg.norm(l0) < 1e-12  # measured 0: torque-free, kept exactly
    assert np.abs(np.linalg.norm(b, axis=1) / np.linalg.norm(l0) - 1).max() < 1e-12
    b_mid = b[:, 1] / np.linalg.norm(l0)
    assert b_mid.max() > 0.999 and b_mid.min() < -0.999  # turned right over
    assert np.sum(np.diff(np.sign(b_mid)) != 0) >= 2  # and back
    # the members move rigidly with the body
    x = sim.positions
    np.testing.assert_allclose(np.linalg.norm(x[1] - x[0]), 0.016, rtol=1e-12)


def test_symmetric_top_precesses_at_the_analytic_rate():
    """Torque-free axisymmetric body: the symmetry axis precesses about L at |L|/I_t with a
    constant cone angle (sphere row "straight", symmetry axis = its length)."""
    sim = Simulation(gravity=(0, 0, 0), dt=1e-4)
    sim.add_clumps([[0, 0, 0]], "straight")
    i_ax, i_t, i_t2 = sim.clump_inertia[0]
    assert i_ax < i_t and i_t == pytest.approx(i_t2, rel=1e-5)
    w = np.array([40.0, 30.0, 0.0])  # world; shape frame = world, axis along x
    sim.set_clump_angular_velocities([w])
    L = sim.clump_angular_momenta[0]
    lhat = L / np.linalg.norm(L)
    rate = np.linalg.norm(L) / i_t
    e0 = np.array([1.0, 0.0, 0.0])
    sim.run(steps=20000)  # 2 s: 9.9 precession periods, cone half-angle 76°
    ax = quat_to_matrix(sim.clump_orientations[0])[:, 0]
    phi = rate * sim.time
    # Rodrigues: e0 turned by phi about L
    want = e0 * math.cos(phi) + np.cross(lhat, e0) * math.sin(phi) + lhat * (lhat @ e0) * (1 - math.cos(phi))
    assert np.linalg.norm(ax - want) < 1e-4  # measured 2.4e-5 (phase error O(dt²))


# --------------------------------------------------------------------------- gravity, rest, contacts


def test_clump_translation_matches_free_fall():
    sim = Simulation(dt=1e-4)
    v0, w0 = np.array([0.3, -0.1, 0.5]), np.array([2.0, -7.0, 5.0])
    x0 = np.array([0.0, 0.0, 1.0])
    sim.add_clumps([x0], "pyramid", velocities=[v0], angular_velocities=[w0])
    l0 = sim.clump_angular_momenta[0]
    sim.run(steps=3000)
    t = sim.time
    g = np.array([0.0, 0.0, -9.81])
    np.testing.assert_allclose(sim.clump_positions[0], x0 + v0 * t + 0.5 * g * t * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.clump_velocities[0], v0 + g * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.clump_angular_momenta[0], l0, rtol=1e-14)  # gravity exerts no torque
    np.testing.assert_allclose(sim.clump_forces[0], sim.clump_masses[0] * g, rtol=1e-14)
    np.testing.assert_allclose(sim.forces, 0.0, rtol=0, atol=1e-15 * sim.clump_masses[0] * 9.81)  # contact forces only
    # members move with the body: v_i = V + ω × r_i (half-step velocities, as for spheres)
    r = sim.positions - sim.clump_positions[0]
    np.testing.assert_allclose(sim.velocities, sim.clump_velocities[0] + np.cross(sim.clump_angular_velocities[0], r),
                               atol=1e-12)


@pytest.mark.parametrize("rolling_model", ["epsd2", "none"])
def test_pyramid_comes_to_rest_on_a_plane_with_weight_shared_by_its_base(rolling_model):
    """Dropped slightly tilted, the pyramid settles on its four base spheres; their contact
    forces sum to m g, with Hertz overlaps. The four-point support is statically
    indeterminate: with rolling resistance (EPSD2) the springs keep a residual tilt of ~1e-5
    rad and a ±2 % imbalance; without, the weight is shared equally."""
    sim = _soft(Simulation(rolling_model=rolling_model))
    sim.add_clumps([[0, 0, 0.03]], "pyramid", material="soft",
                   orientations=[math.cos(0.02), math.sin(0.02), 0.0, 0.0])  # tilted by 0.04 rad
    sim.add_plane()
    sim.run(duration=0.8)
    mg = sim.clump_masses[0] * 9.81
    f = sim.forces
    assert sim.kinetic_energy < 1e-12 * mg * 0.015  # at rest (measured 1e-33 J)
    assert f[:, 2].sum() == pytest.approx(mg, rel=1e-9)  # the contacts carry the weight
    assert list(sim.wall_contacts()) == [1, 1, 1, 1, 0] and abs(f[4, 2]) < 1e-15
    assert np.abs(sim.clump_forces[0]).max() < 1e-12 * mg  # force and moment balance
    assert np.abs(sim.clump_torques[0]).max() < 1e-12 * mg * 0.015
    share, tilt = (0.02, 1e-4) if rolling_model == "epsd2" else (1e-9, 1e-12)
    np.testing.assert_allclose(f[:4, 2], mg / 4, rtol=share)
    np.testing.assert_allclose(sim.clump_orientations[0][[1, 2]], 0.0, atol=tilt)  # settled flat
    # each base sphere's overlap is the Hertz one for its load: F = 4/3 E* √R δ^1.5
    e_star = 1 / ((1 - 0.28**2) / 1e7 + (1 - 0.30**2) / 2.06e11)
    r = sim.radii[:4]
    delta = (f[:4, 2] / (4 / 3 * e_star * np.sqrt(r))) ** (2 / 3)
    np.testing.assert_allclose(sim.positions[:4, 2], r - delta, rtol=1e-9)


def test_members_never_contact_each_other_but_clumps_collide():
    """Two pyramids (members overlapping by 0.4 r within each) meet head on: the only contacts
    are between the clumps, and momentum is conserved."""
    sim = _soft(Simulation(gravity=(0, 0, 0)))
    q = [math.cos(0.4), 0.0, 0.0, math.sin(0.4)]
    sim.add_clumps([[-0.03, 0, 0], [0.03, 0.004, 0.002]], "pyramid", material="soft", orientations=q,
                   velocities=[[0.5, 0, 0], [-0.5, 0, 0]])
    clump = sim.particle_clumps
    p0 = (sim.clump_masses[:, None] * sim.clump_velocities).sum(0)
    seen = 0
    for _ in range(60):
        sim.run(steps=20)
        c = sim.contacts()
        assert np.all(clump[c["i"]] != clump[c["j"]])
        seen += len(c["i"])
    assert seen > 0  # they did collide
    assert np.all(sim.clump_velocities[:, 0] * [1, -1] < 0.4)  # and bounced (e = 0.5)
    p1 = (sim.clump_masses[:, None] * sim.clump_velocities).sum(0)
    np.testing.assert_allclose(p1, p0, atol=1e-12 * np.abs(p0).max() + 1e-15)
    # a lone, heavily overlapping clump has no contacts at all
    lone = Simulation(gravity=(0, 0, 0))
    lone.add_clumps([[0, 0, 0]], [((0, 0, 0), 0.01), ((0.005, 0, 0), 0.01), ((0, 0.002, 0.001), 0.009)])
    lone.run(steps=10)
    assert lone.n_contacts == 0 and np.all(lone.forces == 0.0)


def test_mixed_system_leaves_free_spheres_unchanged():
    """A free sphere far from the clumps moves exactly as in a spheres-only run."""

    def run(with_clumps):
        sim = _soft(Simulation(dt=1e-4, skin=0.002))
        sim.add_spheres([[0.5, 0.0, 0.05]], 0.01, material="soft", velocities=[[0.2, 0, 0]])
        if with_clumps:
            sim.add_clumps([[0, 0, 0.05], [0.0, 0.1, 0.05]], "square", material="soft")
        sim.add_plane()
        sim.run(steps=3000)
        return sim

    a, b = run(False), run(True)
    for name in ("positions", "velocities", "angular_velocities", "forces"):
        np.testing.assert_array_equal(getattr(a, name)[0], getattr(b, name)[0], err_msg=name)
    assert b.n_clumps == 2 and b.n_particles == 9
    assert np.all(b.clump_positions[:, 2] < 0.02)  # the clumps landed


def test_set_velocities_refuses_clump_members():
    sim = Simulation()
    sim.add_spheres([[1, 0, 0]], 0.01)
    sim.add_clumps([[0, 0, 0]], "straight")
    sim.set_velocities([[1, 0, 0]], ids=[0])
    with pytest.raises(ValueError, match="clump members"):
        sim.set_velocities(np.zeros((4, 3)))
    sim.set_clump_velocities([[0, 0, 2.0]])
    np.testing.assert_allclose(sim.velocities[1:], [[0, 0, 2.0]] * 3)


# --------------------------------------------------------------------------- inputs, output


@pytest.mark.parametrize("kwargs, match", [
    (dict(shape="cube"), r"shape must be one of \['sphere', 'pyramid', 'straight', 'square'\]"),
    (dict(shape=[((0, 0), 0.01)]), "shape must be one of"),
    (dict(shape=[((0, 0, 0), -0.01)]), "radii positive"),
    (dict(scale=0.0), "scale must be a positive"),
    (dict(scale=-0.01), "scale must be a positive"),
    (dict(scale=[0.01, 0.01, 0.01]), r"scale must be .* one per clump \(2,\)"),
    (dict(orientations=[1.0, 0.0, 0.0]), r"orientations must have shape \(2, 4\).*unit quaternions \(w, x, y, z\)"),
    (dict(orientations=np.ones((3, 4))), r"orientations must have shape \(2, 4\)"),
    (dict(orientations=[0.0, 0.0, 0.0, 0.0]), "orientations must be unit quaternions"),
    (dict(velocities=np.ones((3, 3))), r"velocities must have shape \(2, 3\)"),
])
def test_bad_inputs_raise_clear_errors(kwargs, match):
    sim = Simulation()
    args = dict(positions=[[0, 0, 0], [1, 0, 0]], shape="pyramid") | kwargs
    with pytest.raises(ValueError, match=match):
        sim.add_clumps(**args)
    assert sim.n_particles == 0 and sim.n_clumps == 0


def test_write_vtk_writes_members(tmp_path):
    sim = Simulation()
    sim.add_spheres([[1, 0, 0.1]], 0.01)
    sim.add_clumps([[0, 0, 0.1]], "pyramid")
    sim.run(steps=3)
    sim.write_vtk(tmp_path)
    p = meshio.read(tmp_path / "particles_00000.vtu")
    np.testing.assert_array_equal(p.points, sim.positions)
    np.testing.assert_array_equal(p.point_data["clump"], [-1, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(p.point_data["radius"], sim.radii)


def test_bonds_join_clumps_to_spheres_but_never_members_of_one_clump():
    """Parallel bonds work across bodies (a member is an ordinary particle to them): a sphere
    glued to the end of a sphere row drags the clump along, momentum conserved."""
    sim = _soft(Simulation(gravity=(0, 0, 0)))
    sim.add_clumps([[0, 0, 0]], "straight", material="soft")
    x, r = sim.positions, sim.radii
    sim.add_spheres([x[2] + [2 * r[2], 0, 0]], r[2], material="soft", velocities=[[0.05, 0, 0]])
    assert sim.add_bonds(normal_strength=1e9, shear_strength=1e9, damping=1.0) == 1  # not the overlapping members
    b = sim.bonds
    assert (int(b["i"][0]), int(b["j"][0])) == (2, 3)
    m = sim.masses[3]
    sim.run(steps=3000)
    assert sim.n_bonds == 1
    p = sim.clump_masses[0] * sim.clump_velocities[0] + m * sim.velocities[3]
    np.testing.assert_allclose(p, [m * 0.05, 0, 0], rtol=1e-9, atol=1e-15)
    # dragged along: the damped bond leaves both at the common velocity
    np.testing.assert_allclose(sim.clump_velocities[0], sim.velocities[3], rtol=1e-3, atol=1e-12)
    np.testing.assert_allclose(sim.clump_velocities[0, 0], m * 0.05 / (m + sim.clump_masses[0]), rtol=1e-3)
    with pytest.raises(ValueError, match="use set_clump_positions"):
        sim.set_positions([[0, 0, 0]], [0])


def test_a_held_clump_stays_put_and_falls_from_rest_once_released():
    """Freezing one member holds its whole clump (not integrated, velocity zeroed) while another
    clump falls; released, it falls freely from rest. Velocity Verlet is exact for a constant
    force, but the release's first half kick still sees the held force, zero (as for a
    sphere: :meth:`dem.Simulation.unfreeze`), so z = z0 − g t²/2 + g dt t/2."""
    sim = Simulation(dt=1e-4)
    sim.add_clumps([[0.0, 0.0, 1.0], [0.5, 0.0, 1.0]], "pyramid", velocities=[[0.0, 0.0, -0.2]] * 2,
                   angular_velocities=[[3.0, 0.0, 1.0]] * 2)
    held = sim.particle_clumps == 0
    assert held.sum() == 5
    sim.freeze([2])  # one member of clump 0
    assert np.array_equal(sim.frozen, held)
    x0, q0 = sim.clump_positions[0], sim.clump_orientations[0]
    sim.run(steps=1000)
    np.testing.assert_array_equal(sim.clump_positions[0], x0)
    np.testing.assert_array_equal(sim.clump_orientations[0], q0)
    np.testing.assert_array_equal(sim.clump_velocities[0], 0.0)
    assert sim.clump_positions[1][2] < 1.0 - 0.2 * sim.time  # the other one falls
    sim.unfreeze([0])
    assert not sim.frozen.any()
    t0 = sim.time
    sim.run(steps=2000)
    t = sim.time - t0
    np.testing.assert_allclose(sim.clump_positions[0], x0 + [0.0, 0.0, -0.5 * 9.81 * t * (t - sim.dt)], rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(sim.clump_angular_velocities[0], 0.0, atol=1e-14)


def test_set_clump_positions_moves_the_members_rigidly():
    sim = Simulation(gravity=(0, 0, 0), dt=1e-4)
    sim.add_clumps([[0.0, 0.0, 0.0]], "pyramid", orientations=[[0.9, 0.3, -0.2, 0.1]])
    rel = sim.positions - sim.clump_positions[0]
    sim.set_clump_positions([[1.0, 2.0, 3.0]], [0])
    np.testing.assert_allclose(sim.clump_positions[0], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(sim.positions - [1.0, 2.0, 3.0], rel, atol=1e-15)
    sim.run(steps=10)  # the neighbour list follows
    np.testing.assert_allclose(sim.positions - [1.0, 2.0, 3.0], rel, atol=1e-15)


def test_bond_time_step_of_bonded_clumps_bounds_their_rotation():
    """Two pyramids glued face to face: the stable step counts each clump as one body, its
    rotation about its centre with the bonds' levers included, so it is shorter than the
    translational bound alone; an undamped pair set spinning against each other at that
    step keeps its energy (kinetic energy never above the initial: the bond's is ≥ 0)."""
    sim = _soft(Simulation(gravity=(0, 0, 0), dt_fraction=0.3, rolling_model="none"))
    sim.add_clumps([[0.0, 0.0, 0.0]], "pyramid", material="soft")
    x = sim.positions
    # the second pyramid upside down (half a turn about x), apex to apex, touching
    r = sim.radii[0]
    sim.add_clumps([[0.0, 0.0, 2 * (x[4, 2] + r)]], "pyramid", material="soft", orientations=[[0.0, 1.0, 0.0, 0.0]])
    nb = sim.add_bonds(normal_strength=1e12, shear_strength=1e12, gap=0.01 * r)
    assert nb >= 1
    # the translational bound alone (each clump's bonds over its mass) is longer: rotation binds
    b = sim.bonds
    rb = b["radius"]
    kn = SOFT.youngs_modulus / (2 * r)  # the bonds' default normal stiffness per area, Ē/(R1 + R2)
    k_lin = kn * np.pi * rb**2
    dt_tr = 2.0 * np.pi / np.sqrt(2.0 * k_lin.sum() / sim.clump_masses.min())
    assert sim.bond_time_step < dt_tr
    sim.set_clump_angular_velocities([[5.0, 2.0, 1.0], [-5.0, -2.0, 1.0]])
    sim.set_clump_velocities([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    e0 = sim.kinetic_energy
    ke = []
    for _ in range(40):
        sim.run(steps=100)
        ke.append(sim.kinetic_energy)
    assert sim.n_bonds == nb
    assert max(ke) <= e0 * (1 + 1e-3) and min(ke) < e0  # energy moves into the bond and back, never grows


def test_the_skin_does_not_change_colliding_clumps():
    """Eight tilted pyramids dropped in a heap onto a plane, colliding with one another: a
    skin of 0.8 r lists more pairs and rebuilds less often than 0.25 r, and the motion is the
    same to the last bit (the skin is a cost knob only; tests/dem/test_frozen.py has the
    bonded case)."""
    rng = np.random.default_rng(3)
    pos = np.array([[x, y, 0.04 + 0.045 * k] for k, (x, y) in enumerate(rng.uniform(-0.01, 0.01, (8, 2)))])
    q = rng.normal(size=(8, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    out = []
    for factor in (0.25, 0.8):
        sim = _soft(Simulation())
        sim.add_clumps(pos, "pyramid", material="soft", orientations=q)
        sim.add_plane()
        sim.skin = factor * float(sim.radii.min())
        touching = []
        sim.run(duration=0.35, callback=lambda s: touching.append(s.n_contacts), every=100)
        out.append((sim, touching))
    (a, ta), (b, tb) = out
    assert a.n_rebuilds > b.n_rebuilds
    assert ta == tb and max(ta) >= 2  # they hit each other (member pairs in contact: up to 3 at once)
    for name in ("clump_positions", "clump_orientations", "clump_velocities", "forces"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
