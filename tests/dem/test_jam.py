"""A kinematic jam on a small bonded system: told apart from a numerical instability, and
handled by the shearer's crusher as a jam against a wall is.

A held (frozen) bonded block of 3 × 3 spheres stands on the x = 0 face; a free sphere sits
in front of it and a steel plane moves towards the block at 0.5 m/s, pressing the sphere
into the held spheres — as a pick drives a lump into the wall that has not been woken. An
impact at 0.5 m/s overlaps ~2 % of a radius (E = 1e8 Pa), so the 30 % overlap the run stops
at is a jam, not a time step too large.
"""
from __future__ import annotations

import numpy as np
import pytest

from dem import Interaction, Material, Simulation
from dem.simulation import SimulationError

R = 0.01


def _jam() -> Simulation:
    sim = Simulation(gravity=(0.0, 0.0, 0.0), rolling_model="edem")
    sim.add_material(Material("coal", density=1280.0, youngs_modulus=1e8, poisson_ratio=0.28))
    sim.set_interaction("coal", "coal", Interaction(0.5, 0.5, 0.1))
    sim.set_interaction("coal", "steel", Interaction(0.5, 0.5, 0.05))
    block = np.array([[-R, y, z] for y in (-2 * R, 0.0, 2 * R) for z in (-2 * R, 0.0, 2 * R)])
    sim.add_spheres(np.vstack([block, [[R + 1e-4, 0.0, 0.0]]]), R)
    sim.add_bonds(np.arange(9), normal_strength=1e9, shear_strength=1e9)
    sim.freeze(np.arange(9))
    # the plane's normal points into the domain (−x); it starts just clear of the free sphere
    sim.add_plane(point=(2 * R + 2e-4 + 1e-3, 0.0, 0.0), normal=(-1.0, 0.0, 0.0), velocity=(-0.5, 0.0, 0.0))
    return sim


def test_overlap_stop_is_diagnosed_as_a_kinematic_jam():
    sim = _jam()
    with pytest.raises(SimulationError) as err:
        sim.run(duration=0.05)
    msg = str(err.value)
    assert "particle 9" in msg and "kinematic jam" in msg and "1 held particle" in msg
    assert "wall 'plane 0'" in msg and "dt_fraction will not help" in msg
    g = sim.overlap_diagnosis(9, 0.3)
    assert g["kind"] == "jam" and g["held"] == 1 and g["walls"] == ["plane 0"]
    assert g["impact_overlap"] < 0.05  # what an impact at its approach speed could do


def test_a_fast_impact_is_still_blamed_on_the_time_step():
    """A sphere shot at 5 m/s onto a plane with a time step of 1 ms (~25× the stable one: it
    moves half a radius per step) overshoots by impact: the message names dt_fraction, not a
    jam."""
    sim = Simulation(gravity=(0.0, 0.0, 0.0), dt=1e-3)
    sim.add_material(Material("coal", density=1280.0, youngs_modulus=1e8, poisson_ratio=0.28))
    sim.add_spheres([[0.0, 0.0, R + 1e-4]], R, velocities=[[0.0, 0.0, -5.0]])
    sim.add_plane()
    with pytest.raises(SimulationError, match="reduce dt_fraction") as err:
        sim.run(duration=0.01)
    assert "kinematic jam" not in str(err.value)


def test_the_shearer_crusher_takes_a_lump_jammed_against_held_particles():
    """The shearer scenario's crusher treats the jam as crushed fines (frozen, parked below
    the floor, counted as an event against a held particle) and the run goes on."""
    from dem.shearer.config import resolve
    from dem.shearer.run import _Crusher, _crush_report

    sim = _jam()
    crusher = _Crusher(sim, resolve("smoke"), limit=5)
    crusher.advance(sim, int(round(0.05 / sim.dt)))
    assert sim.time == pytest.approx(0.05, abs=2 * sim.dt)
    assert crusher.ids == [9] and sim.frozen[9] and sim.positions[9, 2] < 0
    rep = _crush_report(crusher)
    assert rep["n"] == 1 and rep["against_held"] == 1 and rep["against_walls"] == {"plane 0": 1}
