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
    pos, rad, info = coal_wall.packing(cfg, seed=0)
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
    assert again[2]["cached"] and np.array_equal(again[0], pos) and np.array_equal(again[1], rad)
    other = coal_wall.packing(cfg, seed=1)
    assert not np.array_equal(other[1][:50], rad[:50])  # another seed, another wall


def test_intact_wall_stands_under_gravity(cfg):
    """Bonded with the defaults, back and bottom layers held, gravity on at once: no bond
    breaks and no lump moves by more than 2 % of its radius in 0.2 s."""
    pos, rad, _ = coal_wall.packing(cfg, seed=0)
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
