"""Walls against analytic expectations: flat meshes vs the analytic plane, shared edges and
vertices (no double counting), a convex ridge, moving meshes (conveyor, turntable, haul
while turning), Hertz static overlap on every wall type, STL input.

Single spheres only (the engine runs such small systems on one thread).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dem import Interaction, Material, Simulation
from dem.geometry.mesh import box_mesh, plane_mesh
from dem.io.stl import write_stl
from dem.materials import COAL, STEEL, effective_moduli

R = 0.01  # sphere radius, m
G = 9.81


def _mass(radius=R, density=COAL.density):
    return density * 4.0 / 3.0 * math.pi * radius**3


def _hertz_static_overlap(mass, radius, a, b, g=G):
    """δ with 4/3 E* √R δ^1.5 = m g (wall: R* = R)."""
    e_star, _ = effective_moduli(a, b)
    return (mass * g / (4.0 / 3.0 * e_star * math.sqrt(radius))) ** (2.0 / 3.0)


def _state(sim):
    return np.concatenate([sim.positions[0], sim.velocities[0], sim.angular_velocities[0]])


def _record(sim, steps, every, what=_state):
    out = []
    sim.run(steps=steps, callback=lambda s: out.append(what(s)), every=every)
    return np.array(out)


def _triangle_under(v, t, xy):
    """Index of the triangle of a z-normal flat mesh whose interior holds the point xy."""
    p = v[t][:, :, :2]
    a, b, c = p[:, 0], p[:, 1], p[:, 2]

    def cross(u, w):
        return u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]

    s = np.stack([cross(b - a, xy - a), cross(c - b, xy - b), cross(a - c, xy - c)], 1)
    inside = (s >= 0).all(1) | (s <= 0).all(1)
    return int(np.flatnonzero(inside)[0])


# --------------------------------------------------------------------------- many bounces


def test_sphere_bouncing_in_a_box_meets_every_plane_after_many_list_builds():
    """A sphere crossing a box of six planes many times, elastic and frictionless, with
    hundreds of list builds on the way, bounces off each: it stays inside (to within its
    Hertz overlap, < 2 % of R here) and keeps its speed components (|v| per axis, to 2e-3 relative: the rebound of an
    elastic, frictionless contact normal to an axis only flips that component, up to the
    velocity-Verlet error of ~3e-5 per Hertz impact at dt = 0.2 T_Rayleigh)."""
    L = 0.2
    sim = Simulation(gravity=(0.0, 0.0, 0.0))
    sim.set_interaction("coal", "steel", Interaction(restitution=1.0, sliding_friction=0.0, rolling_friction=0.0))
    v0 = np.array([3.1, 1.7, -2.3])
    sim.add_spheres([[0.1, 0.1, 0.1]], R, velocities=[v0])
    for d in range(3):
        n = np.zeros(3)
        n[d] = 1.0
        sim.add_plane(np.zeros(3), n)
        sim.add_plane(n * L, -n)
    lo, hi = [], []
    sim.run(duration=0.4, callback=lambda s: (lo.append(s.positions[0].min()), hi.append(s.positions[0].max())),
            every=20)
    bounces = np.floor(0.4 * np.abs(v0) / (L - 2 * R)).sum()
    assert bounces >= 14 and sim.n_rebuilds > 100
    assert min(lo) > 0.98 * R and max(hi) < L - 0.98 * R
    np.testing.assert_allclose(np.abs(sim.velocities[0]), np.abs(v0), rtol=2e-3)


# --------------------------------------------------------------------------- flat mesh = plane


def _oblique_drop(wall):
    sim = Simulation()
    sim.add_spheres([[-0.12, -0.07, R + 0.002]], R, velocities=[[1.2, 0.8, -0.3]],
                    angular_velocities=[[10.0, -40.0, 25.0]])
    if wall == "plane":
        sim.add_plane((0, 0, 0), (0, 0, 1))
    else:
        sim.add_mesh(*wall)
    return sim


def test_flat_mesh_has_the_same_contact_history_as_the_plane():
    """A sphere dropped obliquely with spin bounces, slides, then rolls (with EPSD2 rolling
    resistance) across ~10 triangles of a 288-triangle flat mesh. Mesh and plane compute the
    same overlap and normal by different float operations (dot product vs closest point on a
    triangle), so they differ by a few ulps per step; a single dissipative sphere does not
    amplify that, so trajectories agree to ~1e-12 relative. Losing (or double counting) the
    tangential/rolling spring at a triangle crossing would change the velocity by
    ~F_t dt/m ≈ 1e-6 m/s at once, 1000× the tolerance of 1e-9 (relative to R, |v0|, |v0|/R)."""
    v, t = plane_mesh((0, 0, 0), (0, 0, 1), 0.6, 12)
    steps, every = 25_000, 250  # 0.15 s
    a = _record(_oblique_drop("plane"), steps, every)
    b = _record(_oblique_drop((v, t)), steps, every)
    crossed = {_triangle_under(v, t, s[:2]) for s in b}
    assert len(crossed) >= 6, crossed  # the run really crosses edges and vertices
    assert abs(b[-1, 2] - R) < 1e-5  # ... and ends in contact, rolling
    v0 = math.hypot(1.2, 0.8, 0.3)
    scale = np.array([R] * 3 + [v0] * 3 + [v0 / R] * 3)
    err = np.abs(a - b).max(axis=0) / scale
    assert err.max() < 1e-9, err


# --------------------------------------------------------------------------- shared edges / vertices

SOFT = Material("soft", density=COAL.density, youngs_modulus=1e7, poisson_ratio=0.28)


def _soft_sim(**kw):
    sim = Simulation(**kw)
    sim.add_material(SOFT)
    sim.set_interaction("soft", "steel", Interaction(0.5, 0.51, 0.05))
    sim.set_interaction("soft", "soft", Interaction(0.5, 0.8, 0.1))
    return sim


@pytest.mark.parametrize("start,direction", [
    ((-0.115, 0.0), (1.0, 0.0)),     # rolls along the edge line y = 0 through vertices (−0.1, 0), (0, 0)
    ((-0.111, -0.111), (1.0, 1.0)),  # crosses edge lines only at vertices (the other diagonal)
    ((-0.117, -0.03), (1.0, 0.37)),  # crosses edges transversally, x = const, y = const and diagonals
])
def test_sphere_across_shared_edges_and_vertices_feels_one_contact(start, direction):
    """Soft sphere (E = 1e7 Pa, static overlap ≈ 11 µm, so the band where neighbouring
    triangles are within R is ≈ 1 mm wide and takes ~40 steps to cross) rolling at 0.2 m/s
    on a 32-triangle flat mesh: exactly one wall contact at every step, and the total force
    equals that on the analytic plane at every step (rel. 1e-9 of m g). No rolling
    resistance, so it keeps rolling across the whole mesh."""
    d = np.array([*direction, 0.0]) / math.hypot(*direction)
    speed = 0.2
    delta = _hertz_static_overlap(_mass(), R, SOFT, STEEL)
    x0 = [start[0], start[1], R - delta]
    omega = np.cross([0, 0, 1], d) * speed / R  # rolling without slip
    v, t = plane_mesh((0, 0, 0), (0, 0, 1), 0.4, 4)
    res = {}
    for kind in ("plane", "mesh"):
        sim = _soft_sim(rolling_model="none")
        sim.add_spheres([x0], R, material="soft", velocities=[speed * d], angular_velocities=[omega])
        if kind == "plane":
            sim.add_plane()
        else:
            sim.add_mesh(v, t)
        n = int(round(0.2 / (speed * sim.dt)))  # 0.2 m of travel
        res[kind] = _record(sim, n, 1, lambda s: np.r_[s.forces[0], s.wall_contacts()[0], s.positions[0]])
    pl, me = res["plane"], res["mesh"]
    assert me[-1, 4] - x0[0] > 0.15 * d[0]  # it travelled across the mesh
    np.testing.assert_array_equal(pl[:, 3], 1)
    np.testing.assert_array_equal(me[:, 3], 1)
    mg = _mass() * G
    assert np.abs(me[:, :3] - pl[:, :3]).max() < 1e-9 * mg
    assert np.abs(pl[:, :3]).max() < 0.05 * mg  # resting: the contact force ≈ balances gravity


# --------------------------------------------------------------------------- ridge and valley


def _roof(alpha1, alpha2, L=0.1, valley=False):
    """Two triangles sharing the edge x = z = 0 (along y): the left one slopes down toward
    −x at alpha1, the right one toward +x at alpha2 (a valley: both slope up)."""
    s = -1.0 if valley else 1.0
    A, B = [0, -L, 0], [0, L, 0]
    C1 = [-L * math.cos(alpha1), 0, -s * L * math.sin(alpha1)]
    C2 = [L * math.cos(alpha2), 0, -s * L * math.sin(alpha2)]
    v = np.array([A, B, C1, C2], float)
    t = np.array([[0, 1, 2], [1, 0, 3]])
    n1 = np.array([-s * math.sin(alpha1), 0, math.cos(alpha1)])
    n2 = np.array([s * math.sin(alpha2), 0, math.cos(alpha2)])
    return v, t, n1, n2


def _force_at_rest(v, t, centre):
    sim = Simulation(gravity=(0, 0, 0))
    sim.add_spheres([centre], R)
    sim.add_mesh(v, t)
    sim.run(0)  # forces of the initial configuration
    return sim.forces[0], sim.wall_contacts()[0]


@pytest.mark.parametrize("mix", [1.0, 0.3])
def test_convex_ridge_edge_contact_is_single_along_the_edge_normal(mix):
    """An asymmetric roof (25° / 40°) touched on its ridge by a sphere at rest: one contact,
    force along the direction from the edge to the centre — the bisector of the two face
    normals for mix = 1 — with the Hertz magnitude 4/3 E* √R δ^1.5 (rel. 1e-10)."""
    v, t, n1, n2 = _roof(math.radians(25), math.radians(40))
    d = n1 + mix * n2
    d /= np.linalg.norm(d)
    assert d @ n1 < 1 and d @ n2 < 1  # inside the edge's normal cone
    delta = 2e-6
    f, nc = _force_at_rest(v, t, (R - delta) * d)
    e_star, _ = effective_moduli(COAL, STEEL)
    fn = 4.0 / 3.0 * e_star * math.sqrt(R) * delta**1.5
    assert nc == 1
    np.testing.assert_allclose(f, fn * d, rtol=0, atol=1e-10 * fn)


def test_concave_valley_touching_both_faces_gives_two_face_contacts():
    """The same two triangles as a valley: a sphere resting in it touches both faces (the
    closest points are face interiors), so there are two contacts, each along its face
    normal with its own Hertz force (rel. 1e-10)."""
    a1, a2 = math.radians(25), math.radians(40)
    v, t, n1, n2 = _roof(a1, a2, valley=True)
    d1, d2 = 2e-6, 3e-6
    # centre c with c·n1 = R − d1 and c·n2 = R − d2 (both faces pass through the origin)
    c = np.linalg.solve(np.array([n1, n2, [0, 1, 0]]), [R - d1, R - d2, 0.0])
    f, nc = _force_at_rest(v, t, c)
    e_star, _ = effective_moduli(COAL, STEEL)
    k = 4.0 / 3.0 * e_star * math.sqrt(R)
    want = k * d1**1.5 * n1 + k * d2**1.5 * n2
    assert nc == 2
    np.testing.assert_allclose(f, want, rtol=0, atol=1e-10 * np.linalg.norm(want))


# --------------------------------------------------------------------------- moving meshes


def test_conveyor_mesh_drags_a_sphere_to_two_sevenths_of_its_speed():
    """A sphere dropped at rest on a flat mesh translating at V = 0.5 m/s (no rolling
    resistance). The contact force is its only horizontal force and acts at the contact
    point, so m v (R−δ) + I ω_y is conserved (= 0); sliding stops when the contact point
    moves with the belt, v − (R−δ) ω_y = V, hence v = 2V/7 and ω_y = −5V/(7R), whatever the
    normal-force history. Tolerance 1e-3 (δ/R ≈ 2e-5 and the Mindlin spring's residual
    oscillation are far smaller)."""
    V = 0.5
    sim = Simulation(rolling_model="none")
    v, t = plane_mesh((0, 0, 0), (0, 0, 1), 0.4, 4)
    sim.add_mesh(v, t, velocity=(V, 0, 0))
    sim.add_spheres([[-0.05, 0.02, R]], R)
    sim.run(duration=0.08)  # sliding ends after V/(3.5 μ g) = 0.029 s
    vel, om = sim.velocities[0], sim.angular_velocities[0]
    np.testing.assert_allclose(vel[:2], [2 * V / 7, 0], rtol=0, atol=1e-3 * V)
    np.testing.assert_allclose(om, [0, -5 * V / (7 * R), 0], rtol=0, atol=1e-3 * V / R)


@pytest.mark.parametrize("haul,spin", [((0, 0, 0), 4.0), ((0.3, 0, 0), 4.0), ((0.2, -0.1, 0), -5.0)])
def test_sphere_rolling_on_a_turntable_mesh(haul, spin):
    """A sphere rolling without slip on a flat mesh rotating at Ω about z through its centre
    c(t) = c0 + V t (V = 0: turntable; V ≠ 0: haul while turning). Rolling constraint
    v − R ω × z = V + Ω z × (x − c) with the contact force as the only horizontal force
    gives 7/2 du/dt = Ω z × u for u = v − V: |u| stays Ω r0 and u turns at 2Ω/7 (the
    classic ball-on-a-turntable result, Galilean-shifted by V). The sphere starts at rest
    on the table (co-rotating). Over 0.5 s: |u| within 1e-4, turning angle within 5e-4
    relative (measured 2e-6 and 3e-5: tangential spring compliance)."""
    V = np.array(haul, float)
    c0 = np.array([0.01, -0.02, 0.0])
    sim = Simulation(rolling_model="none")
    v, t = plane_mesh((0, 0, 0), (0, 0, 1), 0.8, 8)
    sim.add_mesh(v, t, angular_velocity=(0, 0, spin), velocity=V, center=c0)
    x0 = np.array([0.04, 0.0, R])
    u0 = np.cross([0, 0, spin], x0 - c0)
    sim.add_spheres([x0], R, velocities=[V + u0], angular_velocities=[[0, 0, spin]])
    out = _record(sim, int(round(0.5 / sim.dt)), 500, lambda s: np.r_[s.time, s.velocities[0]])
    ts, u = out[:, 0], out[:, 1:] - V
    assert np.abs(u[:, 2]).max() < 1e-4 * np.linalg.norm(u0)  # stays on the table
    speed = np.linalg.norm(u[:, :2], axis=1)
    assert np.abs(speed / np.linalg.norm(u0) - 1).max() < 1e-4
    angle = np.unwrap(np.arctan2(u[:, 1], u[:, 0]) - math.atan2(u0[1], u0[0]))
    want = 2 * spin / 7 * ts
    assert np.abs(angle - want).max() < 5e-4 * abs(want[-1])


def test_mesh_hauled_while_turning_vertices_and_first_contact():
    """A box mesh whose centre moves with V while it turns at Ω about an axis through the
    centre: ``vertices_at(t)`` equals c0 + V t + R(t)(X0 − c0) (R(t) = exp([Ω]× t), computed
    here with scipy, abs 1e-12 m), and a sphere at rest (no gravity) is first touched at the
    step the analytic distance to the moving box first drops below R."""
    lo, hi = np.array([-0.05, -0.03, -0.04]), np.array([0.05, 0.03, 0.04])
    c0 = np.array([0.0, 0.0, 0.0])
    V = np.array([0.5, 0.0, 0.1])
    Om = np.array([0.3, -0.2, 3.0])
    x = np.array([0.13, 0.04, 0.015])
    sim = Simulation(gravity=(0, 0, 0))
    sim.add_spheres([x], R)
    k = sim.add_mesh(*box_mesh(lo, hi), angular_velocity=Om, velocity=V, center=c0)
    mesh = sim.walls[k]
    X0 = mesh.topology.vertices
    for tt in (0.0, 0.013, 0.1, 1.7):
        rot = Rotation.from_rotvec(Om * tt).as_matrix()
        np.testing.assert_allclose(mesh.vertices_at(tt), c0 + V * tt + (X0 - c0) @ rot.T, rtol=0, atol=1e-12)

    dt = sim.dt
    ts = dt * np.arange(1, 40_001)
    rot = Rotation.from_rotvec(Om[None] * ts[:, None]).as_matrix()
    xb = np.einsum("kji,kj->ki", rot, x - c0 - V * ts[:, None]) + c0  # centre in the box frame
    gap = np.linalg.norm(xb - np.clip(xb, lo, hi), axis=1) - R
    n = int(np.argmax(gap <= 0))  # steps before the first touching one
    assert 1000 < n < 40_000  # the box really has to haul and turn to get there
    sim.run(n)
    assert np.all(sim.forces[0] == 0)
    sim.run(1)
    assert np.linalg.norm(sim.forces[0]) > 0


# --------------------------------------------------------------------------- Hertz static overlap


@pytest.mark.parametrize("wall", ["plane", "mesh-face", "mesh-edge", "mesh-vertex", "cylinder"])
def test_sphere_resting_under_gravity_settles_to_the_hertz_overlap(wall):
    """δ = (m g / (4/3 E* √R))^(2/3) ≈ 0.197 µm for a coal sphere on steel; after 0.01 s the
    damped normal oscillation (period ≈ 0.7 ms, e = 0.5) has decayed by e^-18, so δ must
    match to rel. 1e-6. Mesh: sphere over a face, an edge and a vertex of a flat mesh.
    Cylinder: inside a horizontal cylinder (axis y, radius 0.1 m) at its bottom (wall R* = R
    per docs/design.md §3.2)."""
    m = _mass()
    want = _hertz_static_overlap(m, R, COAL, STEEL)
    sim = Simulation()
    v, t = plane_mesh((0, 0, 0), (0, 0, 1), 0.4, 4)  # vertices on a 0.1 m lattice
    xy = {"plane": (0.013, 0.021), "mesh-face": (0.013, 0.071), "mesh-edge": (0.05, 0.1),
          "mesh-vertex": (0.1, 0.1), "cylinder": (0.0, 0.0)}[wall]
    sim.add_spheres([[xy[0], xy[1], R]], R)
    if wall == "plane":
        sim.add_plane()
    elif wall == "cylinder":
        sim.add_cylinder(0.1, point=(0, 0, 0.1), axis=(0, 1, 0), inside=True)
    else:
        sim.add_mesh(v, t)
    sim.run(duration=0.01)
    p = sim.positions[0]
    if wall == "cylinder":
        delta = R - (0.1 - math.hypot(p[0], p[2] - 0.1))
    else:
        delta = R - p[2]
    assert delta == pytest.approx(want, rel=1e-6)
    assert sim.wall_contacts()[0] == 1
    np.testing.assert_allclose(sim.forces[0], 0, atol=1e-6 * m * G)  # at rest: contact balances gravity


# --------------------------------------------------------------------------- STL


@pytest.mark.parametrize("binary", [False, True])
def test_stl_mesh_gives_the_same_result_as_arrays(tmp_path, binary):
    """The oblique drop on a flat mesh read from STL (ASCII: 17 digits, binary: float32 with
    coordinates exactly representable) is bit-for-bit the run on the arrays: reading keeps
    triangle order and corner order, and the vertex renumbering does not enter the physics."""
    v, t = plane_mesh((0, 0, 0), (0, 0, 1), 0.5, 8)  # multiples of 1/16 m: exact in float32
    path = tmp_path / ("flat_bin.stl" if binary else "flat_ascii.stl")
    write_stl(path, v, t, binary=binary)
    steps, every = 12_000, 300
    ref = _record(_oblique_drop((v, t)), steps, every)
    sim = Simulation()
    sim.add_spheres([[-0.12, -0.07, R + 0.002]], R, velocities=[[1.2, 0.8, -0.3]],
                    angular_velocities=[[10.0, -40.0, 25.0]])
    k = sim.add_mesh(path)
    assert sim.walls[k].name == path.name
    got = _record(sim, steps, every)
    np.testing.assert_array_equal(got, ref)


def _held_on_a_slope(add_cylinder_at: int | None, steps: int = 4000, forget: bool = False):
    """A sphere at rest on a plane tilted 10° (static friction holds it: its tangential spring
    is loaded) with a mesh floor under it; a cylinder far away is added before step 0 or after
    ``add_cylinder_at`` steps. ``forget`` clears the wall histories there (what adding a wall
    used to do)."""
    sim = Simulation(gravity=(G * math.sin(math.radians(10.0)), 0.0, -G * math.cos(math.radians(10.0))), dt=2e-6)
    sim.add_material(Material("coal", density=COAL.density, youngs_modulus=1e8, poisson_ratio=0.3))
    sim.set_interaction("coal", "steel", Interaction(0.5, 0.6, 0.0))
    sim.add_spheres([[0.0, 0.0, R]], R)
    sim.add_mesh(*plane_mesh((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.2, 2), name="floor")
    far = dict(radius=0.05, point=(5.0, 5.0, 0.0), axis=(0.0, 0.0, 1.0), inside=False)
    if add_cylinder_at is None:
        sim.add_cylinder(**far)
        sim.run(steps=steps)
        return sim
    sim.run(steps=add_cylinder_at)
    sim.add_cylinder(**far)
    if forget:
        for s in sim._slots:
            s.count[:] = 0
    sim.run(steps=steps - add_cylinder_at)
    return sim


def test_adding_a_wall_keeps_the_other_walls_contact_histories():
    """A wall added mid-run renumbers the kernels' wall ids (cylinders come before meshes), but
    every contact keeps its history: the run is the one with the wall there from the start (to
    round-off: the forces are recomputed at the add), whereas a forgotten tangential spring lets
    the held sphere slip while it reloads."""
    ref = _held_on_a_slope(None)
    late = _held_on_a_slope(2000)
    np.testing.assert_allclose(late.positions, ref.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(late.velocities, ref.velocities, rtol=0, atol=1e-9)
    forgot = _held_on_a_slope(2000, forget=True)
    assert np.linalg.norm(forgot.positions - ref.positions) > 1e-8


def test_every_array_tuple_the_kernels_take_pickles_by_reference():
    """numba's kernel cache keys a compiled kernel on its argument types, and pickles a
    namedtuple class into the index: a class not reachable under its own name in its module
    is pickled by value, never equals the live class again, and every new process compiles
    the kernels afresh (minutes) instead of loading them."""
    import pickle

    from dem import state
    from dem.walls import STYLES, WallArrays

    classes = [state.ParticleArrays, state.ClumpArrays, state.PairList, state.ActiveSet, state.Bonds,
               state.WallSlots, WallArrays, *(s.Arrays for s in STYLES)]
    for cls in classes:
        assert pickle.loads(pickle.dumps(cls)) is cls, cls.__name__


# --------------------------------------------------------------------------- style geometry kernels

def test_plane_gap_is_the_signed_distance_along_the_normal():
    from dem.walls.plane import gap

    n = np.array([1.0, 2.0, 2.0]) / 3.0
    world = np.array([[0.1, 0.2, 0.3, *n]])
    p = np.array([0.1, 0.2, 0.3]) + 0.05 * n + np.array([2.0, -1.0, 0.0]) * 0.01  # (2, -1, 0) ⟂ n
    d, nx, ny, nz = gap(world, 0, *p)
    assert d == pytest.approx(0.05, abs=1e-15)
    assert (nx, ny, nz) == tuple(n)
    assert gap(world, 0, *(p - 0.08 * n))[0] == pytest.approx(-0.03, abs=1e-15)


@pytest.mark.parametrize("inside", [True, False])
def test_cylinder_gap_inside_outside_bounds_and_axis(inside):
    from dem.walls.cylinder import gap

    world = np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 1.0]])  # axis z through (0, 0, 1)
    radius, flag, bounds = np.array([0.2]), np.array([int(inside)]), np.array([[-0.5, 0.5]])
    d, nx, ny, nz = gap(world, radius, flag, bounds, 0, 0.15 * 0.6, 0.15 * 0.8, 1.3)  # ρ = 0.15, s = 0.3
    sign = -1.0 if inside else 1.0
    assert d == pytest.approx(-sign * 0.05, abs=1e-15)  # inside: 0.05 from the wall, on its side
    assert (nx, ny, nz) == pytest.approx((sign * 0.6, sign * 0.8, 0.0), abs=1e-15)
    assert gap(world, radius, flag, bounds, 0, 0.09, 0.12, 1.6)[0] == math.inf  # s = 0.6 beyond the bounds
    assert gap(world, radius, flag, bounds, 0, 0.0, 0.0, 1.2)[0] == math.inf  # on the axis


def _mesh_arrays(v, t, margin):
    from dem.geometry.mesh import MeshTopology
    from dem.walls import Mesh, Motion, pack_walls

    return pack_walls([Mesh(MeshTopology(v, t), 0, Motion.make())], margin).mesh


def _mesh_contacts(m, p, rad):
    from dem.walls.mesh import MAX_MESH_CANDIDATES, candidates, next_contact

    scratch = np.zeros((MAX_MESH_CANDIDATES, 8))
    nc = candidates(m.grid_lo, m.grid_h, m.grid_dims, m.grid_off, m.cell_ptr, m.cell_tris, m.tris, m.tri_normal, 0,
                    *p, rad, scratch, 0)
    kept = [r for r in (next_contact(scratch, 0, nc, rad) for _ in range(nc)) if r >= 0]
    return nc, [tuple(scratch[r, 4:7]) for r in kept], [math.sqrt(scratch[r, 0]) for r in kept]


def test_mesh_kernels_keep_one_contact_on_a_flat_shared_vertex_and_one_per_face_in_a_valley():
    # a flat square of 8 triangles: a sphere over its centre vertex touches all the triangles
    # around it at the same closest point; one is kept, along the face normal
    v, t = plane_mesh([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.2, 2)
    nc, normals, dists = _mesh_contacts(_mesh_arrays(v, t, 0.02), (0.0, 0.0, 0.008), 0.01)
    assert nc >= 4
    assert len(normals) == 1 and normals[0] == pytest.approx((0.0, 0.0, 1.0)) and dists[0] == pytest.approx(0.008)
    # a 90° valley (floor z = 0, wall x = 0 facing +x): a sphere in the corner touches both faces
    v = np.array([[0, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [0, 0.1, 0], [0, -0.1, 0.1], [0, 0.1, 0.1]], float)
    t = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 5], [0, 5, 4]])
    nc, normals, dists = _mesh_contacts(_mesh_arrays(v, t, 0.02), (0.007, 0.0, 0.006), 0.01)
    assert sorted(np.round(normals, 12).tolist()) == [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
    assert sorted(dists) == pytest.approx([0.006, 0.007])
    # out of the grid: no candidates
    assert _mesh_contacts(_mesh_arrays(v, t, 0.02), (1.0, 0.0, 0.0), 0.01)[0] == 0
