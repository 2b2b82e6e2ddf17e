"""The bonded coal wall (issue 3): a random (not lattice) dense packing, cached, and with the
default bond parameters it stands under gravity once its back and bottom layers are held."""
from __future__ import annotations

import numpy as np
import pytest

from dem import Material, Simulation
from dem.shearer import coal_wall
from dem.shearer.config import resolve


@pytest.fixture()
def cfg(tmp_path, monkeypatch):
    monkeypatch.setenv("DRUMOPT_CACHE", str(tmp_path))
    return resolve("smoke", {"coal.radius": 0.015})  # ~600 lumps: a small wall, quickly settled


def test_packing_is_dense_random_and_cached(cfg):
    pos, rad, quat, info = coal_wall.packing(cfg, seed=0)
    assert quat is None  # spheres
    assert not info["cached"] and info["n_particles"] == rad.size > 300
    assert 0.50 < info["solid_fraction"] < 0.64  # a dense random packing of frictional spheres
    lo, hi = map(np.asarray, cfg.coal_wall_bounds)
    assert np.all(pos - rad[:, None] >= lo - 1e-9) and np.all(pos + rad[:, None] <= hi + 1e-9)
    # not a lattice: the centre distances of neighbours spread (a lattice would give one value)
    i, j = coal_wall.find_neighbours(pos, rad, 0.1 * rad.min())  # the pairs the wall bonds
    gap = np.linalg.norm(pos[i] - pos[j], axis=1) - rad[i] - rad[j]
    assert np.all(gap >= -1e-9)  # touching, not overlapping: the wall starts stress-free
    assert np.std(np.linalg.norm(pos[i] - pos[j], axis=1)) > 0.05 * rad.mean()
    again = coal_wall.packing(cfg, seed=0)
    assert again.info["cached"] and np.array_equal(again[0], pos) and np.array_equal(again[1], rad)
    other = coal_wall.packing(cfg, seed=1)
    assert not np.array_equal(other[1][:50], rad[:50])  # another seed, another wall


def test_intact_wall_stands_under_gravity(cfg):
    """Bonded with the defaults, back and bottom layers held, gravity on at once: no bond
    breaks and no lump moves by more than 2 % of its radius in 0.2 s."""
    pos, rad, _, _ = coal_wall.packing(cfg, seed=0)
    c = cfg.coal
    sim = Simulation(gravity=(0.0, 0.0, -9.81))
    sim.add_material(Material("coal", density=c.density, youngs_modulus=c.youngs_modulus,
                              poisson_ratio=c.poisson_ratio))
    sim.add_spheres(pos, rad, material="coal")
    n_bonds = coal_wall.add_bonds(sim, cfg)
    assert n_bonds > 2.5 * rad.size  # a connected wall: ~6 bonds per lump
    lo, hi = cfg.coal_wall_bounds
    held = (pos[:, 1] > hi[1] - 2 * rad.max()) | (pos[:, 2] < 2 * rad.max())
    sim.freeze(np.flatnonzero(held))
    sim.add_plane()
    sim.run(duration=0.2)
    assert sim.n_bonds == n_bonds
    assert np.max(np.linalg.norm(sim.positions - pos, axis=1) / rad) < 0.02


@pytest.fixture()
def lump_cfg(tmp_path, monkeypatch):
    monkeypatch.setenv("DRUMOPT_CACHE", str(tmp_path))
    # ~270 pyramid lumps of 25 mm (volume-equivalent): a small wall, quickly settled
    return resolve("smoke", {"coal.radius": 0.025, "coal.shape": "pyramid", "coal.model": "table1-pyramid",
                             "coal.radius_spread": 0.0, "metrics.bulk_density": 650.0})


def _members(pk, cfg, gravity=(0.0, 0.0, 0.0)):
    """A Simulation of the lumps of packing ``pk`` (members placed by Simulation.add_clumps)."""
    sim = Simulation(gravity=gravity)
    sim.add_material(Material("coal", density=cfg.coal.density, youngs_modulus=cfg.coal.youngs_modulus,
                              poisson_ratio=cfg.coal.poisson_ratio))
    sim.add_clumps(pk.positions, cfg.coal.shape, material="coal", orientations=pk.orientations, scale=pk.radii)
    return sim


def test_lump_packing_is_dense_touching_inside_its_box_and_cached(lump_cfg):
    cfg = lump_cfg
    pk = coal_wall.packing(cfg, seed=0)
    assert not pk.info["cached"] and pk.orientations.shape == (pk.radii.size, 4)
    assert pk.radii.size > 150
    # volume-equivalent radii as drawn, less the shrink that took out the settling overlaps (a few %)
    r0, sp = cfg.coal.radius, cfg.coal.radius_spread
    assert np.all(pk.radii <= r0 * (1 + sp) + 1e-12) and np.all(pk.radii > 0.9 * r0 * (1 - sp))
    assert 0.45 < pk.info["solid_fraction"] < 0.64
    sim = _members(pk, cfg)
    x, r, body = sim.positions, sim.radii, sim.particle_clumps
    lo, hi = map(np.asarray, cfg.coal_wall_bounds)
    assert np.all(x - r[:, None] >= lo - 1e-9) and np.all(x + r[:, None] <= hi + 1e-9)
    i, j = coal_wall.find_neighbours(x, r, 0.1 * r.min())
    other = body[i] != body[j]
    gap = np.linalg.norm(x[i] - x[j], axis=1) - r[i] - r[j]
    assert np.all(gap[other] >= -1e-9)  # lumps touch, never overlap: the wall starts stress-free
    # random orientations: the lumps' apex directions spread over the sphere
    apex = np.array([x[body == k][4] - pk.positions[k] for k in range(pk.radii.size)])
    assert abs(np.mean(apex[:, 2] / np.linalg.norm(apex, axis=1))) < 0.3
    again = coal_wall.packing(cfg, seed=0)
    assert again.info["cached"] and np.array_equal(again.orientations, pk.orientations)


def test_lump_wall_is_bonded_clump_to_clump_and_stands(lump_cfg):
    """Bonded with the defaults, every bond joins two different lumps; held back and bottom
    layers, gravity on: no bond breaks and no lump moves by 2 % of its radius in 0.2 s."""
    cfg = lump_cfg
    pk = coal_wall.packing(cfg, seed=0)
    sim = _members(pk, cfg, gravity=(0.0, 0.0, -9.81))
    n_bonds = coal_wall.add_bonds(sim, cfg)
    b, body = sim.bonds, sim.particle_clumps
    assert np.all(body[b["i"]] != body[b["j"]])
    per_lump = np.bincount(body[b["i"]], minlength=sim.n_clumps) + np.bincount(body[b["j"]], minlength=sim.n_clumps)
    assert np.median(per_lump) >= 3  # a connected wall
    lo, hi = cfg.coal_wall_bounds
    x = pk.positions
    rb = coal_wall.bounding_radii(cfg, pk.radii).max()
    held = np.flatnonzero((x[:, 1] > hi[1] - 2 * rb) | (x[:, 2] < 2 * rb))
    sim.freeze(np.flatnonzero(np.isin(body, held)))
    sim.add_plane()
    sim.run(duration=0.2)
    assert sim.n_bonds == n_bonds
    assert np.max(np.linalg.norm(sim.clump_positions - x, axis=1) / pk.radii) < 0.02
