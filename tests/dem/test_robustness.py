"""Bad input gives a clear ValueError naming the field; unstable runs stop with a
SimulationError that names the knobs (dt_fraction, Young's modulus) and leaves the state
readable (docs/design.md §3.5)."""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from dem import Interaction, Material, Simulation, SimulationError
from dem.geometry.mesh import plane_mesh
from dem.io.stl import write_stl

R = 0.01


# --------------------------------------------------------------------------- materials, interactions


@pytest.mark.parametrize("field,kw", [
    ("density", dict(density=0.0)),
    ("density", dict(density=-1280.0)),
    ("density", dict(density=math.nan)),
    ("youngs_modulus", dict(youngs_modulus=0.0)),
    ("youngs_modulus", dict(youngs_modulus=-1e9)),
    ("poisson_ratio", dict(poisson_ratio=0.5)),
    ("poisson_ratio", dict(poisson_ratio=0.6)),
    ("poisson_ratio", dict(poisson_ratio=-1.0)),
    ("poisson_ratio", dict(poisson_ratio=math.inf)),
])
def test_bad_material_names_the_field(field, kw):
    args = dict(density=1280.0, youngs_modulus=4.25e9, poisson_ratio=0.28) | kw
    with pytest.raises(ValueError, match=field):
        Material("rock", **args)


def test_material_limits_inside_the_ranges_are_accepted():
    Material("auxetic", 1000.0, 1e9, -0.99)
    Material("rubbery", 1000.0, 1e9, 0.499)


@pytest.mark.parametrize("field,args", [
    ("restitution", (0.0, 0.5, 0.1)),
    ("restitution", (-0.2, 0.5, 0.1)),
    ("restitution", (1.01, 0.5, 0.1)),
    ("restitution", (math.nan, 0.5, 0.1)),
    ("sliding_friction", (0.5, -0.1, 0.1)),
    ("rolling_friction", (0.5, 0.5, -0.01)),
])
def test_bad_interaction_names_the_field(field, args):
    with pytest.raises(ValueError, match=field):
        Interaction(*args)
    Interaction(1.0, 0.0, 0.0)  # the closed ends are fine


def test_unknown_material_names_are_clear():
    sim = Simulation()
    with pytest.raises(ValueError, match="unknown material 'granite'"):
        sim.add_spheres([[0, 0, 0.1]], R, material="granite")
    with pytest.raises(ValueError, match="unknown material 'granite'"):
        sim.add_plane(material="granite")
    with pytest.raises(ValueError, match="unknown material 'granite'"):
        sim.add_cylinder(0.5, material="granite")
    with pytest.raises(ValueError, match="unknown material 'granite'"):
        sim.add_mesh(*plane_mesh((0, 0, 0), (0, 0, 1), 1.0), material="granite")
    with pytest.raises(ValueError, match="unknown material 'granite'"):
        sim.set_interaction("coal", "granite", Interaction(0.5, 0.5))
    assert sim.n_particles == 0 and not sim.walls


def test_missing_interaction_is_clear():
    sim = Simulation()
    sim.add_material(Material("rock", 2600.0, 1e9, 0.25))
    sim.add_spheres([[0, 0, 0.1]], R, material="rock")
    with pytest.raises(ValueError, match="set_interaction\\('rock', 'rock'"):
        sim.run(1)


# --------------------------------------------------------------------------- particle arrays


@pytest.mark.parametrize("field,kw", [
    ("radii", dict(radii=0.0)),
    ("radii", dict(radii=-0.01)),
    ("radii", dict(radii=[0.01, math.nan])),
    ("radii", dict(radii=[0.01, 0.01, 0.01])),  # wrong length
    ("positions", dict(positions=[[0, 0, 0.1], [0, math.nan, 0.2]])),
    ("positions", dict(positions=[[0, 0, 0.1, 0], [0, 0, 0.2, 0]])),
    ("velocities", dict(velocities=[[0, 0, 0], [math.inf, 0, 0]])),
    ("angular_velocities", dict(angular_velocities=[[0, 0, 0], [0, math.nan, 0]])),
])
def test_bad_particle_arrays_name_the_field(field, kw):
    args = dict(positions=[[0, 0, 0.1], [0, 0, 0.2]], radii=R) | kw
    sim = Simulation()
    with pytest.raises(ValueError, match=field):
        sim.add_spheres(**args)
    assert sim.n_particles == 0


# --------------------------------------------------------------------------- meshes, STL


@pytest.mark.parametrize("what,vertices,triangles", [
    ("degenerate", [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 1]]),          # repeated vertex
    ("degenerate", [[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]]),          # collinear: zero area
    ("degenerate", [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0]], [[0, 1, 3]]),  # same point twice
    ("non-finite", [[0, 0, 0], [1, 0, math.nan], [0, 1, 0]], [[0, 1, 2]]),
    ("non-finite", [[0, 0, 0], [1, 0, math.inf], [0, 1, 0]], [[0, 1, 2]]),
    ("out of range", [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]]),
])
def test_bad_mesh_is_a_clear_error(what, vertices, triangles):
    sim = Simulation()
    with pytest.raises(ValueError, match=what):
        sim.add_mesh(np.array(vertices, float), np.array(triangles))
    assert not sim.walls


def test_mesh_without_triangles_is_a_clear_error():
    with pytest.raises(ValueError, match="triangles"):
        Simulation().add_mesh(np.zeros((3, 3)))


def test_unreadable_stl_names_the_file(tmp_path):
    sim = Simulation()
    missing = tmp_path / "missing.stl"
    with pytest.raises(ValueError, match="missing.stl"):
        sim.add_mesh(missing)
    garbage = tmp_path / "garbage.stl"
    garbage.write_bytes(b"\x00\x17not an stl at all" * 3)
    with pytest.raises(ValueError, match="garbage.stl"):
        sim.add_mesh(garbage)
    v, t = plane_mesh((0, 0, 0), (0, 0, 1), 1.0, 2)
    good = tmp_path / "cut.stl"
    write_stl(good, v, t, binary=True)
    good.write_bytes(good.read_bytes()[:-20])
    with pytest.raises(ValueError, match="cut.stl.*truncated"):
        sim.add_mesh(good)
    ascii_ = tmp_path / "cut_ascii.stl"
    write_stl(ascii_, v, t, binary=False)
    ascii_.write_text(ascii_.read_text()[:-120])
    with pytest.raises(ValueError, match="cut_ascii.stl"):
        sim.add_mesh(ascii_)
    nan = tmp_path / "nan.stl"
    rec = struct.pack("<3f", 0, 0, 1) + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, math.nan, 0) + b"\0\0"
    nan.write_bytes(b"binary".ljust(80, b" ") + struct.pack("<I", 1) + rec)
    with pytest.raises(ValueError, match="nan.stl.*non-finite"):
        sim.add_mesh(nan)
    assert not sim.walls


# --------------------------------------------------------------------------- bad starts


def test_particle_behind_a_plane_is_a_clear_error():
    sim = Simulation()
    sim.add_spheres([[0, 0, 0.05], [0.1, 0, -0.005]], R)
    sim.add_plane()
    with pytest.raises(ValueError, match=r"particle 1 .*wall 0 \(plane\)"):
        sim.run(1)
    assert sim.steps == 0


def test_particle_outside_an_inside_cylinder_is_a_clear_error():
    sim = Simulation()
    sim.add_spheres([[0, 0, 0], [0, 0.5, 0.25]], R)  # the second is outside the 0.2 m drum
    sim.add_cylinder(0.2, point=(0, 0, 0), axis=(0, 1, 0), inside=True)
    with pytest.raises(ValueError, match=r"particle 1 .*wall 0 \(cylinder\)"):
        sim.run(1)


def test_particle_deep_in_a_mesh_is_a_clear_error():
    sim = Simulation()
    sim.add_spheres([[0.013, 0.021, 0.5 * R]], R)  # overlap 0.5 R > overlap_limit 0.3
    sim.add_mesh(*plane_mesh((0, 0, 0), (0, 0, 1), 0.4, 4))
    with pytest.raises(ValueError, match="particle 0.*overlap"):
        sim.run(1)
    assert sim.steps == 0


@pytest.mark.parametrize("gap", [0.0, 1.0 * R, 1.3 * R])
def test_deeply_overlapping_particles_at_start_are_a_clear_error(gap):
    """Centres closer than (2 − overlap_limit) R: refused before any step, naming a particle
    of the pair and overlap_limit (a 0.3 R overlap of stiff coal would release ~40 J and
    shoot the pair apart at ~90 m/s)."""
    sim = Simulation(gravity=(0, 0, 0))
    sim.add_spheres([[0, 0, 0], [0.3, 0, 0], [0.3 + gap, 0, 0]], R)
    with pytest.raises(ValueError, match=r"particle [12] .*overlap.*overlap_limit"):
        sim.run(10)
    assert sim.steps == 0
    np.testing.assert_array_equal(sim.velocities, 0)


def test_slightly_overlapping_particles_start_fine():
    sim = Simulation(gravity=(0, 0, 0))
    sim.add_spheres([[0, 0, 0], [1.999 * R, 0, 0]], R)
    sim.run(10)
    assert sim.velocities[1, 0] > 0 > sim.velocities[0, 0]


# --------------------------------------------------------------------------- unstable runs


def _assert_clear_instability(err, sim, n):
    msg = str(err.value)
    assert "dt_fraction" in msg and "Young's modulus" in msg, msg
    pos = sim.positions  # still readable, and from a step where the state was still sane
    assert pos.shape == (n, 3) and np.all(np.isfinite(pos))
    assert np.all(np.abs(pos) < 1.0)
    assert 0 < sim.steps


def test_huge_explicit_dt_is_a_simulation_error():
    """dt = 1e-4 s, 17× the default for coal (ω dt ≈ 1.2 for the contact spring, beyond
    what velocity Verlet resolves): a sphere squeezed 0.1 mm between two planes gains
    energy every bounce (KE 0 → 1e6 J in 500 steps) and tunnels through a plane. That must
    stop with a SimulationError naming dt_fraction and the Young's modulus."""
    sim = Simulation(dt=1e-4)
    sim.add_spheres([[0, 0, R - 1e-4]], R)
    sim.add_plane()
    sim.add_plane((0, 0, 2 * R - 1e-4), (0, 0, -1))
    with pytest.raises(SimulationError) as err:
        sim.run(500)
    _assert_clear_instability(err, sim, 1)


@pytest.mark.parametrize("every", [None, 1])
def test_very_fast_stiff_impact_is_a_simulation_error(every):
    """A steel sphere hitting a steel plane at 1000 m/s with the default dt: the overlap
    reaches 0.37 R within two steps (> overlap_limit 0.3). That must raise a SimulationError
    naming the knobs whether the run is called in one piece or step by step."""
    sim = Simulation()
    sim.add_spheres([[0, 0, 1.01 * R]], R, material="steel", velocities=[[0, 0, -1000.0]])
    sim.add_plane()
    with pytest.raises(SimulationError, match="overlap") as err:
        sim.run(300, every=every, callback=(lambda s: None) if every else None)
    _assert_clear_instability(err, sim, 1)
