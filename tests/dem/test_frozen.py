"""Frozen (held) particles: the step kernels visit only the free ones (dem.state.ActiveSet).

Checked here: the neighbour list with frozen particles equals a brute-force search; the free
particles of a system move bit-identically whether or not far-away frozen particles exist;
freezing and unfreezing mid-run keep the list, bonds and wall contacts consistent; a frozen
particle bonded to a free one is a fixed support; threads 1 and 2 give identical numbers.
"""
from __future__ import annotations

import numba
import numpy as np
import pytest

import dem.simulation as simmod
from dem import Interaction, Material, Simulation
from dem.neighbour import active_set, block_layout, build_pairs, n_blocks

R = 0.01
DT = 1.0e-5


def _sim(pos, frozen=(), vel=None, bonds=True, plane=True, gravity=(0.0, 0.0, -9.81)):
    sim = Simulation(gravity=gravity, dt=DT, skin=0.25 * R)
    sim.add_material(Material("coal", density=1400.0, youngs_modulus=5.0e7, poisson_ratio=0.3))
    sim.add_material(Material("steel", density=7800.0, youngs_modulus=5.0e7, poisson_ratio=0.3))
    sim.set_interaction("coal", "coal", Interaction(0.5, 0.5, 0.05))
    sim.set_interaction("coal", "steel", Interaction(0.5, 0.5, 0.05))
    sim.add_spheres(pos, R, material="coal", velocities=vel)
    if bonds:
        sim.add_bonds(normal_strength=2.0e5, shear_strength=2.0e5)
    if plane:
        sim.add_plane((0.0, 0.0, -2.0 * R), (0.0, 0.0, 1.0), material="steel")
    if len(frozen):
        sim.freeze(np.asarray(frozen))
    return sim


def _block(nx, ny, nz, origin=(0.0, 0.0, 0.0), seed=0):
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    return np.asarray(origin) + 2.0 * R * g + rng.uniform(-0.01 * R, 0.01 * R, g.shape)


def _near_case():
    """A 5×5×4 bonded block on a plane: bottom layer frozen, the rest free and shaken."""
    pos = _block(5, 5, 4)
    rng = np.random.default_rng(1)
    vel = rng.normal(0.0, 0.5, pos.shape)
    frozen = np.flatnonzero(pos[:, 2] < 0.5 * R)
    vel[frozen] = 0.0
    return pos, vel, frozen


@pytest.mark.parametrize("far", [0.5, 5.0e3, 1.0e6])
def test_build_pairs_matches_brute_force(far):
    """Also when a few free particles are far from the rest: the free particles' grid is
    hashed, so its size does not follow their bounding box (at 1e6 m the cells must also
    grow to keep the packed cell coordinates in range)."""
    rng = np.random.default_rng(3)
    n = 400
    pos = rng.uniform(0.0, 0.2, (n, 3))
    pos[:40] += 0.5  # free particles well outside the frozen particles' grid
    pos[:3] += far * np.array([1.0, -0.5, 0.25])
    pos[3] = pos[0] + [0.0, 0.0, 0.021]  # a pair far from everything else
    rad = rng.uniform(0.005, 0.012, n)
    frozen = (rng.random(n) < 0.7).astype(np.uint8)
    frozen[:40] = 0
    skin = 0.004
    clump = np.full(n, -1, np.int64)
    act = active_set(pos, rad, frozen, np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros(0, np.uint8),
                     skin, 10**6)
    rows, row_ptr, cols = build_pairs(pos, rad, clump, skin, 10**6, act)
    got = {(int(i), int(j)) for i, j in zip(np.repeat(rows, np.diff(row_ptr)), cols)}
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    cut = rad[:, None] + rad[None] + skin
    ii, jj = np.nonzero(np.triu(d < cut, 1) & ~(frozen[:, None].astype(bool) & frozen[None].astype(bool)))
    assert got == set(zip(ii.tolist(), jj.tolist()))
    assert np.all(np.diff(rows) > 0) and all(np.all(np.diff(cols[a:b]) > 0) for a, b in zip(row_ptr[:-1], row_ptr[1:]))
    assert np.array_equal(act.active, np.flatnonzero(frozen == 0))
    # rows: the free particles and the frozen ones that own a pair
    owners = set(np.flatnonzero(frozen == 0).tolist()) | set(ii[frozen[ii] == 1].tolist())
    assert set(rows.tolist()) == owners


def test_block_layout_partitions_rows_and_crossing_pairs():
    """The pair sweep's blocks (dem.neighbour.block_layout): consecutive id ranges with equal
    numbers of free particles, cut at free ids; a pair is in its block exactly when its j is,
    and the crossing pairs' buffer rows are grouped by free j in pair order, frozen j last."""
    assert [n_blocks(a) for a in (0, 1999, 2000, 4095, 4096, 8191, 8192, 18252, 10**7)] == [1, 1, 2, 2, 2, 2, 4, 8, 64]
    rng = np.random.default_rng(5)
    n = 9000
    pos = rng.uniform(0.0, 0.5, (n, 3))
    pos = pos[np.argsort(pos[:, 0])]  # ids in spatial order, as a packing's usually are
    rad = np.full(n, 0.01)
    frozen = (rng.random(n) < 0.05).astype(np.uint8)
    clump = np.full(n, -1, np.int64)
    act = active_set(pos, rad, frozen, np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros(0, np.uint8),
                     0.004, 10**6)
    rows, row_ptr, cols = build_pairs(pos, rad, clump, 0.004, 10**6, act)
    block, bhi, trow_ptr, slot = block_layout(rows, row_ptr, cols, act.active, act.act_index, n)
    nb = n_blocks(act.active.size)
    assert nb == 4 and block.size == nb + 1 and bhi.size == nb and bhi[-1] == n
    assert block[0] == 0 and block[-1] == rows.size and np.all(np.diff(block) > 0)
    assert np.all(frozen[bhi[:-1]] == 0)
    lo = np.r_[0, bhi[:-1]]
    free_per_block = [int(np.sum(frozen[a:b] == 0)) for a, b in zip(lo, bhi)]
    assert max(free_per_block) - min(free_per_block) <= 1
    pair_i = np.repeat(rows, np.diff(row_ptr))
    pair_b = np.repeat(np.arange(nb), np.diff(row_ptr[block]))
    assert np.all((lo[pair_b] <= pair_i) & (pair_i < bhi[pair_b]))
    crossing = cols >= bhi[pair_b]
    assert 0 < crossing.sum() < 0.2 * cols.size
    assert np.all(slot[~crossing] == -1)
    assert np.array_equal(np.sort(slot[crossing]), np.arange(int(crossing.sum())))
    for k, j in enumerate(act.active):
        q = np.flatnonzero(crossing & (cols == j))
        assert np.array_equal(slot[q], np.arange(trow_ptr[k], trow_ptr[k + 1]))
    assert np.all(slot[crossing & (frozen[cols] == 1)] >= trow_ptr[-1])


def test_multi_block_bed_obeys_the_third_law_on_1_and_2_threads():
    """A packed bed of 4,500 free spheres is swept in two blocks, so a few per cent of its pairs
    cross from one block into the other: without gravity or walls the pair forces still sum to
    zero (to 1e-12 of their magnitudes), and 1 and 2 threads give the same numbers."""
    pos = _block(18, 18, 14, seed=7) * 0.998  # 0.2 % closer than touching: every lattice pair overlaps
    assert n_blocks(len(pos)) >= 2
    rng = np.random.default_rng(8)
    vel = rng.normal(0.0, 0.01, pos.shape)
    out = []
    old = numba.get_num_threads()
    try:
        for t in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(t)
            sim = _sim(pos, vel=vel, bonds=False, plane=False, gravity=(0.0, 0.0, 0.0))
            sim.run(steps=20)
            out.append((sim.positions, sim.velocities, sim.forces))
            f = sim.forces
            assert np.all(np.abs(f.sum(axis=0)) < 1e-12 * np.abs(f).sum())
            assert sim.n_contacts > 2 * len(pos)
    finally:
        numba.set_num_threads(old)
    for a, b in zip(*out):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("layout", ["append", "prepend", "interleave"])
def test_far_frozen_particles_leave_free_ones_bit_identical(layout):
    pos, vel, frozen = _near_case()
    ref = _sim(pos, frozen, vel)
    ref.run(steps=1000)
    far = _block(6, 6, 6, origin=(0.5, 0.0, 0.0), seed=2)  # bonded among themselves, never touching
    n, m = len(pos), len(far)
    if layout == "append":
        near_ids = np.arange(n)
    elif layout == "prepend":
        near_ids = np.arange(m, m + n)
    else:
        near_ids = np.sort(np.random.default_rng(4).choice(n + m, n, replace=False))
    far_ids = np.setdiff1d(np.arange(n + m), near_ids)
    allpos = np.empty((n + m, 3))
    allpos[near_ids], allpos[far_ids] = pos, far
    allvel = np.zeros((n + m, 3))
    allvel[near_ids] = vel
    sim = _sim(allpos, np.concatenate([near_ids[frozen], far_ids]), allvel)
    sim.run(steps=1000)
    assert ref.n_bonds < 240 and ref.n_rebuilds >= 2  # the shaking broke bonds and moved them
    assert np.array_equal(sim.positions[near_ids], ref.positions)
    assert np.array_equal(sim.velocities[near_ids], ref.velocities)
    assert np.array_equal(sim.angular_velocities[near_ids], ref.angular_velocities)
    assert np.array_equal(sim.forces[near_ids], ref.forces)
    assert np.array_equal(sim.positions[far_ids], far)  # held exactly
    assert sim.n_rebuilds == ref.n_rebuilds
    assert sim.n_contacts == ref.n_contacts


def test_threads_1_and_2_identical(monkeypatch):
    monkeypatch.setattr(simmod, "SMALL_SYSTEM", 0)  # really use 2 threads on this small system
    pos, vel, frozen = _near_case()
    out = []
    old = numba.get_num_threads()
    try:
        for t in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(t)
            sim = _sim(pos, frozen, vel)
            sim.run(steps=200)
            sim.unfreeze(frozen[:5])
            sim.freeze([60, 61])
            sim.run(steps=200)
            out.append((sim.positions, sim.velocities, sim.forces, sim.bonds["broken"]))
    finally:
        numba.set_num_threads(old)
    for a, b in zip(*out):
        assert np.array_equal(a, b)


def test_frozen_support_and_wake_up():
    # a vertical chain 0-1-2 (bonded), 0 held: it hangs from 0
    pos = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.1 - 2 * R], [0.0, 0.0, 0.1 - 4 * R], [0.2, 0.0, 0.1]])
    sim = _sim(pos, frozen=[0, 3], bonds=False, plane=False)
    sim.add_bonds([0, 1, 2], normal_strength=1e9, shear_strength=1e9, damping=0.5)
    assert sim.n_bonds == 2
    sim.run(steps=3000)
    x = sim.positions
    assert np.array_equal(x[[0, 3]], pos[[0, 3]])  # held exactly
    assert np.all(np.abs(x[1:3] - pos[1:3]) < 1e-3 * R)  # hanging from the support
    b = sim.bonds
    m = sim.masses[0]
    # the bond to the support carries the weight of both free particles (damped: nearly static)
    k01 = int(np.flatnonzero((b["i"] == 0) & (b["j"] == 1))[0])
    assert b["normal_force"][k01] == pytest.approx(-2.0 * m * 9.81, rel=0.05)
    assert np.array_equal(sim.forces[[0, 3]], np.zeros((2, 3)))  # no forces on held particles
    # freeze the chain mid-run: nothing moves, nothing is computed
    sim.freeze([1, 2])
    assert sim.wall_contacts().sum() == 0
    frozen_at = sim.positions
    sim.run(steps=50)
    assert np.array_equal(sim.positions, frozen_at) and np.all(sim.velocities == 0.0)
    # wake the lone particle 3: it falls freely, its gravity is computed
    sim.unfreeze([3])
    sim.run(steps=100)
    assert sim.forces[3] == pytest.approx([0.0, 0.0, -m * 9.81])
    assert sim.velocities[3, 2] < 0.0 and sim.positions[3, 2] < 0.1
    assert np.array_equal(sim.positions[:3], frozen_at[:3])
    # wake particle 2 only: bonded to the held particle 1, it hangs from it
    sim.unfreeze([2])
    sim.run(steps=3000)
    assert np.all(np.abs(sim.positions[2] - frozen_at[2]) < 1e-3 * R)
    k12 = int(np.flatnonzero((b["i"] == 1) & (b["j"] == 2))[0])
    assert sim.bonds["normal_force"][k12] == pytest.approx(-m * 9.81, rel=0.05)
    assert np.array_equal(sim.positions[:2], frozen_at[:2])


def test_bond_to_held_particle_stretched_out_of_reach_is_lost():
    # the held particle has the lower id: it owns the bond's row (an "anchor" row)
    pos = np.array([[0.0, 0.0, 0.0], [2 * R, 0.0, 0.0]])
    sim = _sim(pos, bonds=False, plane=False, gravity=(0.0, 0.0, 0.0))
    sim.add_bonds(normal_strength=1e30, shear_strength=1e30, normal_stiffness=1e-6, shear_stiffness=1e-6)
    sim.freeze([0])
    sim.set_velocities([[1.0, 0.0, 0.0]], ids=[1])
    sim.run(steps=500)  # 5 mm: beyond the 2.5 mm skin
    assert sim.bonds["broken"].tolist() == [2]
    assert np.array_equal(sim.positions[0], pos[0])


def test_the_skin_is_a_cost_knob_only():
    """A larger Verlet skin rebuilds the list less often and lists more pairs that do not
    touch; the motion is the same to the last bit (the shaken, breaking bonded block, half
    held, with an unfreeze mid-run). Bonds here break by strength, before their pair could
    leave the list: a bond stretched out of the list's reach is lost, and that reach does
    depend on the skin (test_bond_to_held_particle_stretched_out_of_reach_is_lost)."""
    pos, vel, frozen = _near_case()
    out = []
    for skin in (0.25 * R, 0.8 * R):
        sim = _sim(pos, frozen, vel)
        sim.skin = skin
        sim.run(steps=600)
        sim.unfreeze(frozen[:5])
        sim.run(steps=600)
        out.append(sim)
    a, b = out
    assert a.n_bonds < 240  # bonds broke
    assert a.n_rebuilds > b.n_rebuilds  # (rebuilds in the steps; the unfreeze forces one in both)
    for name in ("positions", "velocities", "angular_velocities", "forces"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(a.bonds["broken"], b.bonds["broken"])
    with pytest.raises(ValueError, match="skin must be a positive length in m"):
        a.skin = 0.0
