"""The public Simulation API: names, units and copies; restartable and reproducible runs;
the default time step; VTK output; default materials; a settling bed; momentum
conservation in free space."""
from __future__ import annotations

import math

import meshio
import numpy as np
import pytest

import dem
from dem import COAL, COAL_COAL, COAL_STEEL, STEEL, Interaction, Material, Simulation, SimulationError
from dem.geometry.mesh import plane_mesh
from dem.io.vtk import read_pvd

# A reduced stiffness (docs/design.md §3.1: a documented speed knob) for the many-particle cases:
# dt ≈ 20× the coal value.
SOFT = Material("soft", density=1280.0, youngs_modulus=1e7, poisson_ratio=0.28)


def _soft(sim):
    sim.add_material(SOFT)
    sim.set_interaction("soft", "soft", Interaction(0.5, 0.5, 0.1))
    sim.set_interaction("soft", "steel", Interaction(0.5, 0.5, 0.05))
    return sim


def _lattice(n_side, spacing, lo, rng, jitter=0.1):
    g = np.stack(np.meshgrid(*[np.arange(n) for n in n_side], indexing="ij"), -1).reshape(-1, 3)
    return np.asarray(lo) + spacing * (g + jitter * rng.uniform(-1, 1, g.shape))


def _bed(seed=0, n_side=(5, 5, 4), box=0.06):
    """Spheres (R 3–4 mm, soft) dropped from a jittered lattice into a box of planes."""
    sim = _soft(Simulation(seed=seed))
    rng = sim.rng
    pos = _lattice(n_side, 0.01, (0.008, 0.008, 0.006), rng)
    radii = rng.uniform(0.003, 0.004, len(pos))
    vel = rng.normal(0, 0.05, (len(pos), 3))
    sim.add_spheres(pos, radii, material="soft", velocities=vel)
    sim.add_plane((0, 0, 0), (0, 0, 1))
    for ax in range(2):
        e = np.eye(3)[ax]
        sim.add_plane(np.zeros(3), e)
        sim.add_plane(box * e, -e)
    return sim


_ARRAYS = ("positions", "velocities", "angular_velocities", "forces", "torques")


def _snapshot(sim):
    return {k: getattr(sim, k) for k in _ARRAYS + ("radii", "masses")} | {
        "time": sim.time, "steps": sim.steps, "ke": sim.kinetic_energy}


def _assert_identical(a, b):
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


# --------------------------------------------------------------------------- names, units, copies


def test_public_names_units_and_copies():
    for name in ("Simulation", "SimulationError", "Material", "Interaction", "COAL", "STEEL"):
        assert hasattr(dem, name)
    assert issubclass(SimulationError, RuntimeError)
    sim = Simulation()
    pos = np.array([[0.0, 0.0, 0.01], [0.05, 0.0, 0.02], [0.05, 0.0, 0.0398]])
    radii = np.array([0.01, 0.01, 0.01])
    ids = sim.add_spheres(pos, radii, velocities=[[0.1, 0, 0]] * 3)
    np.testing.assert_array_equal(ids, [0, 1, 2])
    sim.add_plane()
    sim.run(5)
    n = 3
    for name in _ARRAYS:
        a = getattr(sim, name)
        assert isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == (n, 3), name
        a[:] = 123.0  # a copy: the simulation is not touched
        assert not np.any(getattr(sim, name) == 123.0), name
    np.testing.assert_array_equal(sim.radii, radii)  # m, as given
    np.testing.assert_allclose(sim.masses, COAL.density * 4 / 3 * math.pi * radii**3, rtol=1e-15)  # kg
    assert sim.positions[0, 0] == pytest.approx(0.1 * sim.time, rel=1e-3)  # m at 0.1 m/s
    assert sim.steps == 5 and sim.time == pytest.approx(5 * sim.dt, rel=1e-15)
    v, w, m = sim.velocities, sim.angular_velocities, sim.masses
    inertia = 0.4 * m * radii**2
    ke = 0.5 * np.sum(m * (v**2).sum(1)) + 0.5 * np.sum(inertia * (w**2).sum(1))
    assert sim.kinetic_energy == pytest.approx(ke, rel=1e-12)  # J
    c = sim.contacts()
    assert set(c) == {"i", "j", "overlap", "force"}
    assert sim.n_contacts == len(c["i"]) == 1 and {int(c["i"][0]), int(c["j"][0])} == {1, 2}
    x = sim.positions
    assert c["overlap"][0] == pytest.approx(0.02 - np.linalg.norm(x[1] - x[2]), rel=1e-12)  # m
    assert 0 < c["overlap"][0] < 0.0002
    assert c["force"].shape == (1, 3)
    wc = sim.wall_contacts()
    assert wc.shape == (n,) and list(wc) == [1, 0, 0]


# --------------------------------------------------------------------------- restart, reproducibility


@pytest.mark.parametrize("split", [(10, 10), (250, 350)])
def test_run_in_pieces_equals_one_run_bit_for_bit(split):
    """run(a); run(b) ≡ run(a + b) exactly, across neighbour-list rebuilds and wall contacts."""
    a = _bed()
    for k in split:
        a.run(k)
    b = _bed()
    b.run(sum(split))
    _assert_identical(_snapshot(a), _snapshot(b))
    if split != (10, 10):  # the bed has fallen into contact with itself and the floor
        assert a.n_contacts > 0 and np.any(a.positions[:, 2] < a.radii)


def test_adding_spheres_mid_run_keeps_the_wall_contact_histories():
    """Spheres added after a run leave the others' wall contacts (history included) as they
    were: a bed that gets a far-away sphere steps on exactly like one that only had its
    forces re-evaluated (the wall slots are re-laid out for the larger particle count)."""
    a, b = _bed(), _bed()
    for s in (a, b):
        s.run(3000)
    n = a.n_particles
    assert np.count_nonzero(a.wall_contacts()) > 10  # the bed rests on the floor and walls
    a.add_spheres([(0.03, 0.03, 0.055)], 0.0035, material="soft")
    b.set_interaction("soft", "soft", Interaction(0.5, 0.5, 0.1))  # same values: forces re-evaluated
    for s in (a, b):
        s.run(200)
    for k in _ARRAYS:
        np.testing.assert_array_equal(getattr(a, k)[:n], getattr(b, k), err_msg=k)
    np.testing.assert_array_equal(a.wall_contacts()[:n], b.wall_contacts())


def test_same_seed_same_numbers():
    """Two fresh simulations of the same random bed (positions from ``sim.rng``) agree bit
    for bit; another seed gives another bed."""
    runs = []
    for seed in (7, 7, 8):
        sim = _bed(seed)
        sim.run(400)
        runs.append(_snapshot(sim))
    _assert_identical(runs[0], runs[1])
    assert not np.array_equal(runs[0]["positions"], runs[2]["positions"])


# --------------------------------------------------------------------------- time step


def _rayleigh(r, mat):
    g = mat.youngs_modulus / (2 * (1 + mat.poisson_ratio))
    return math.pi * r * math.sqrt(mat.density / g) / (0.1631 * mat.poisson_ratio + 0.8766)


def test_default_dt_is_a_fraction_of_the_rayleigh_time():
    """T_R = πR√(ρ/G)/(0.1631ν + 0.8766) for the smallest sphere of each material, the
    smallest over materials; dt = dt_fraction (default 0.2) × T_R; an explicit dt wins."""
    sim = _soft(Simulation())
    sim.set_interaction("coal", "soft", Interaction(0.5, 0.5, 0.1))
    sim.add_spheres([[0, 0, 0.1], [0.1, 0, 0.1]], [0.004, 0.02], material="coal")
    sim.add_spheres([[0.2, 0, 0.1]], [0.01], material="soft")
    want = min(_rayleigh(0.004, COAL), _rayleigh(0.01, SOFT))
    assert sim.rayleigh_time == pytest.approx(want, rel=1e-14)
    assert sim.dt == pytest.approx(0.2 * want, rel=1e-14)
    assert _rayleigh(0.004, COAL) < _rayleigh(0.01, SOFT)  # the coal sphere sets it
    sim.run(3)
    assert sim.time == pytest.approx(3 * 0.2 * want, rel=1e-14)

    s2 = Simulation(dt_fraction=0.05)
    s2.add_spheres([[0, 0, 0.1]], 0.015)
    assert s2.dt == pytest.approx(0.05 * _rayleigh(0.015, COAL), rel=1e-14)
    s3 = Simulation(dt=1e-7)
    s3.add_spheres([[0, 0, 0.1]], 0.015)
    assert s3.dt == 1e-7
    s3.run(10)
    assert s3.time == pytest.approx(1e-6, rel=1e-14)


# --------------------------------------------------------------------------- VTK


def test_write_vtk_writes_readable_frames(tmp_path):
    sim = Simulation()
    sim.add_spheres([[0.0, 0.0, 0.05], [0.03, 0.0, 0.05]], [0.01, 0.012],
                    velocities=[[0.1, 0, 0], [0, 0.2, 0]])
    v, t = plane_mesh((0, 0, 0), (0, 0, 1), 0.3, 3)
    k = sim.add_mesh(v, t, angular_velocity=(0, 0, 2.0))
    frames = []
    for _ in range(3):
        pvd = sim.write_vtk(tmp_path / "out")
        frames.append((sim.time, sim.positions, sim.velocities, sim.walls[k].vertices_at(sim.time)))
        sim.run(200)
    assert pvd == tmp_path / "out" / "series.pvd"
    entries = read_pvd(pvd)
    assert len(entries) == 6  # particles + one mesh per frame
    for f, (time, pos, vel, verts) in enumerate(frames):
        names = {e[1]: e[0] for e in entries if e[1].endswith(f"_{f:05d}.vtu")}
        assert set(names) == {f"particles_{f:05d}.vtu", f"mesh{k}_{f:05d}.vtu"}
        assert all(tt == time for tt in names.values())
        p = meshio.read(tmp_path / "out" / f"particles_{f:05d}.vtu")
        np.testing.assert_array_equal(p.points, pos)
        np.testing.assert_array_equal(p.point_data["radius"], [0.01, 0.012])
        np.testing.assert_array_equal(p.point_data["velocity"], vel)
        m = meshio.read(tmp_path / "out" / f"mesh{k}_{f:05d}.vtu")
        np.testing.assert_allclose(m.points, verts, rtol=0, atol=1e-15)
        assert len(m.cells[0].data) == len(t)
    # the particles and the mesh are separate parts of each time step (issue 18 item 6)
    assert {(e[1].split("_")[0], e[2]) for e in entries} == {("particles", 0), (f"mesh{k}", k + 1)}
    # a second directory lists only its own frames (issue 17)
    pvd2 = sim.write_vtk(tmp_path / "other")
    assert [e[1] for e in read_pvd(pvd2)] == ["particles_00000.vtu", f"mesh{k}_00000.vtu"]
    assert len(read_pvd(pvd)) == 6


# --------------------------------------------------------------------------- materials


def test_default_materials_match_design_table():
    """docs/design.md §3.1, Table 1."""
    assert (COAL.name, COAL.density, COAL.poisson_ratio, COAL.youngs_modulus) == ("coal", 1280.0, 0.28, 4.25e9)
    assert (STEEL.name, STEEL.density, STEEL.poisson_ratio, STEEL.youngs_modulus) == ("steel", 7850.0, 0.30, 206e9)
    cc = (COAL_COAL.restitution, COAL_COAL.sliding_friction, COAL_COAL.rolling_friction)
    cs = (COAL_STEEL.restitution, COAL_STEEL.sliding_friction, COAL_STEEL.rolling_friction)
    assert cc == (0.5, 0.80, 0.10) and cs == (0.5, 0.51, 0.05)
    sim = Simulation()
    assert sim.materials["coal"] == COAL and sim.materials["steel"] == STEEL
    assert sim.materials.interaction("coal", "coal") == COAL_COAL
    assert sim.materials.interaction("steel", "coal") == COAL_STEEL


# --------------------------------------------------------------------------- settling, momentum


def test_small_bed_settles_in_a_box():
    """300 soft spheres dropped into a box of planes: the kinetic energy decays to < 1e-4
    of the potential energy released, no sphere is below the floor (overlap < 5 % R) or
    outside the box, and the bed is at rest in contact (most spheres touch something)."""
    box = 0.07
    sim = _bed(n_side=(6, 6, 8), box=box)
    n = sim.n_particles
    assert n == 288
    z0 = sim.positions[:, 2]
    ke = []
    sim.run(duration=0.6, every=250, callback=lambda s: ke.append(s.kinetic_energy))
    ke = np.array(ke)
    pos, r = sim.positions, sim.radii
    released = float(np.sum(sim.masses * 9.81 * (z0 - pos[:, 2])))
    assert released > 0
    assert ke[-1] < 1e-4 * released
    assert ke.max() > 100 * ke[-1]
    assert np.all(pos[:, 2] - r > -0.05 * r)
    assert np.all(pos[:, :2] - r[:, None] > -0.05 * r[:, None])
    assert np.all(box - pos[:, :2] - r[:, None] > -0.05 * r[:, None])
    touching = np.zeros(n, bool)
    c = sim.contacts()
    touching[c["i"]] = touching[c["j"]] = True
    touching |= sim.wall_contacts() > 0
    assert touching.mean() > 0.95


def test_free_space_collisions_conserve_momentum():
    """No gravity, no walls: 120 spheres converging on a point collide many times; total
    linear momentum Σ m v and angular momentum Σ (x × m v + I ω) about the origin are
    conserved to round-off (rel. 1e-12 of Σ m |v| and Σ m |x||v|): pair forces are equal
    and opposite and the contact torques cancel the moment of the tangential force."""
    sim = _soft(Simulation(gravity=(0, 0, 0)))
    rng = np.random.default_rng(3)
    pos = _lattice((6, 5, 4), 0.01, (-0.025, -0.02, -0.015), rng)
    radii = rng.uniform(0.003, 0.0045, len(pos))
    vel = -20.0 * pos + rng.normal(0, 0.02, pos.shape)  # they meet at t ≈ 0.05 s
    sim.add_spheres(pos, radii, material="soft", velocities=vel,
                    angular_velocities=rng.normal(0, 5, pos.shape))

    def momenta(s):
        m, x, v, w = s.masses, s.positions, s.velocities, s.angular_velocities
        inertia = 0.4 * m * s.radii**2
        lin = (m[:, None] * v).sum(0)
        ang = (np.cross(x, m[:, None] * v) + inertia[:, None] * w).sum(0)
        return lin, ang, (m * np.linalg.norm(v, axis=1)).sum(), (m * np.linalg.norm(x, axis=1) * np.linalg.norm(v, axis=1)).sum()

    p0, l0, ps, ls = momenta(sim)
    ke0 = sim.kinetic_energy
    contacts = []
    sim.run(duration=0.08, every=20, callback=lambda s: contacts.append(s.n_contacts))
    p1, l1, _, _ = momenta(sim)
    assert max(contacts) > 50  # they really collided
    assert sim.kinetic_energy < 0.9 * ke0  # and dissipated (e = 0.5)
    assert np.abs(p1 - p0).max() < 1e-12 * ps
    assert np.abs(l1 - l0).max() < 1e-12 * ls


@pytest.mark.parametrize("kwargs, name", [
    ({"steps": math.nan}, "steps"), ({"steps": -1}, "steps"), ({"steps": 2.5}, "steps"), ({"steps": "10"}, "steps"),
    ({"duration": math.nan}, "duration"), ({"duration": -0.1}, "duration"), ({"duration": math.inf}, "duration"),
    ({"steps": 10, "every": 0}, "every"), ({"steps": 10, "every": -3}, "every"), ({"steps": 10, "every": 1.5}, "every"),
])
def test_run_arguments_are_named_before_any_work(kwargs, name):
    """Issue 17: a bad run() argument is a ValueError naming it (nothing has run: time stays 0)."""
    sim = Simulation()
    sim.add_spheres([[0, 0, 0.1]], 0.01, material="steel")
    with pytest.raises(ValueError, match=rf"^{name} must be"):
        sim.run(**kwargs)
    assert sim.time == 0.0 and sim.steps == 0


def test_callback_without_every_is_called_once_at_the_end():
    sim = Simulation()
    sim.add_spheres([[0, 0, 0.1]], 0.01, material="steel")
    seen = []
    sim.run(steps=50, callback=lambda s: seen.append(s.time))
    assert seen == [pytest.approx(50 * sim.dt)]
    seen.clear()
    sim.run(steps=50, every=20, callback=lambda s: seen.append(s.time))  # 20, 40, then the end at 50
    assert np.allclose(np.array(seen) / sim.dt, [70, 90, 100])
    with pytest.raises(TypeError, match="callback must be callable"):
        sim.run(steps=1, callback=3)
