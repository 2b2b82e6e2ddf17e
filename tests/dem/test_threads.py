"""The adaptive thread count (dem.threads, Simulation(thread_policy="adaptive")).

Checked here: the governor keeps the count its measured time per step shows fastest, follows
a change of load, and probes less often while its probes lose (a fake clock and fake step
times); a run split into the governor's slices on changing thread counts gives the same
numbers to the last bit as one call on a fixed count (bonds that break, an unfreeze, a
moving wall, clumps); bad values are refused by name.
"""
from __future__ import annotations

import functools

import numba
import numpy as np
import pytest

import dem.simulation as simmod
from dem import Interaction, Material, Simulation
from dem.threads import ThreadGovernor, candidates

R = 0.01
DT = 1.0e-5


class _Host:
    """A fake host: wall seconds per step by thread count, and a clock that the slices advance."""

    def __init__(self, rate: dict[int, float]) -> None:
        self.rate, self.now = dict(rate), 0.0

    def clock(self) -> float:
        return self.now

    def run(self, gov: ThreadGovernor, steps: int) -> list[int]:
        """Run ``steps`` steps through ``gov``; the thread count of each slice."""
        used, left = [], steps
        while left:
            n, m = gov.next_slice(left)
            took = m * self.rate[n]
            self.now += took
            gov.record(n, m, took)
            used.append(n)
            left -= m
        return used


def test_candidates_halve_down_to_one():
    assert candidates(8) == [8, 4, 2, 1]
    assert candidates(6) == [6, 3, 1]
    assert candidates(2) == [2, 1]
    assert candidates(1) == [1]


def test_on_a_quiet_host_it_keeps_every_thread_and_probes_ever_less_often():
    host = _Host({2: 1.0e-3, 1: 1.7e-3})  # 2 threads 1.7x faster
    gov = ThreadGovernor(2, clock=host.clock)
    used = host.run(gov, 200_000)  # 200 s of steps
    assert gov.threads == 2 and gov.switches == 0
    # probes at about 1, 3, 7, 15, 31, 63, 95, 127, ... s: the wait doubles to 32 s
    assert 6 <= gov.probes <= 10, gov.probes
    assert gov.steps[1] / 200_000 < 0.01  # under 1 % of the steps on the slower count
    assert used.count(1) == gov.probes


def test_under_load_it_moves_to_the_faster_count_and_back_when_the_load_goes():
    host = _Host({2: 3.5e-3, 1: 2.4e-3})  # one busy process per core: 1 thread is faster
    gov = ThreadGovernor(2, clock=host.clock)
    host.run(gov, 5_000)
    assert gov.threads == 1 and gov.switches == 1
    host.run(gov, 100_000)  # 240 s more under load: the probes of 2 threads lose, ever less often
    assert gov.threads == 1 and gov.switches == 1
    host.rate = {2: 1.0e-3, 1: 1.7e-3}  # the load goes: the 1-thread step drops from 2.4 to 1.7 ms
    changed = host.now
    while gov.threads == 1:
        host.run(gov, 100)
    assert gov.switches == 2
    assert host.now - changed < 2.5  # the drift of its own step time restarted the probes at once


def test_a_probe_must_win_by_the_margin():
    host = _Host({2: 1.0e-3, 1: 0.95e-3})  # 1 thread only 5 % faster: not worth a switch
    gov = ThreadGovernor(2, clock=host.clock, margin=0.10)
    host.run(gov, 50_000)
    assert gov.threads == 2 and gov.switches == 0 and gov.probes >= 3


def test_bad_governor_and_policy_values_are_refused_by_name():
    with pytest.raises(ValueError, match="top must be a whole number of threads"):
        ThreadGovernor(0)
    with pytest.raises(ValueError, match="slice_s must be a positive time"):
        ThreadGovernor(2, slice_s=0.0)
    with pytest.raises(ValueError, match="margin must lie in"):
        ThreadGovernor(2, margin=1.0)
    with pytest.raises(ValueError, match=r"thread_policy must be one of \['fixed', 'adaptive'\]"):
        Simulation(thread_policy="auto")
    sim = Simulation()
    with pytest.raises(ValueError, match="thread_policy must be one of"):
        sim.thread_policy = 2
    assert sim.thread_policy == "fixed" and sim.thread_governor is None


def _block_sim(policy: str) -> Simulation:
    """A 6×6×5 bonded block on a plane that rises at 0.2 m/s; its bottom layer held, the rest shaken."""
    g = np.stack(np.meshgrid(np.arange(6), np.arange(6), np.arange(5), indexing="ij"), -1).reshape(-1, 3)
    rng = np.random.default_rng(5)
    pos = 2.0 * R * g + rng.uniform(-0.01 * R, 0.01 * R, g.shape)
    vel = rng.normal(0.0, 0.5, pos.shape)
    sim = Simulation(dt=DT, skin=0.25 * R, thread_policy=policy)
    sim.add_material(Material("coal", density=1400.0, youngs_modulus=5.0e7, poisson_ratio=0.3))
    sim.add_material(Material("steel", density=7800.0, youngs_modulus=5.0e7, poisson_ratio=0.3))
    sim.set_interaction("coal", "coal", Interaction(0.5, 0.5, 0.05))
    sim.set_interaction("coal", "steel", Interaction(0.5, 0.5, 0.05))
    sim.add_spheres(pos, R, material="coal", velocities=vel)
    sim.add_bonds(normal_strength=2.0e5, shear_strength=2.0e5)
    sim.add_plane((0.0, 0.0, -1.02 * R), (0.0, 0.0, 1.0), material="steel", velocity=(0.0, 0.0, 0.2))
    sim.freeze(np.flatnonzero(pos[:, 2] < 0.5 * R))
    return sim


@pytest.fixture
def eager_governor(monkeypatch):
    """Every system uses threads, and the governor slices finely and probes at every chance."""
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 numba threads")
    monkeypatch.setattr(simmod, "SMALL_SYSTEM", 0)
    monkeypatch.setattr(simmod, "ThreadGovernor",
                        functools.partial(ThreadGovernor, slice_s=1.0e-9, probe_s=1.0e-9, max_probe_s=1.0e-9,
                                          margin=0.0))
    old = numba.get_num_threads()
    numba.set_num_threads(2)
    yield
    numba.set_num_threads(old)


def test_slices_on_changing_thread_counts_give_the_numbers_of_one_fixed_call(eager_governor):
    out = []
    for policy in ("fixed", "adaptive"):
        sim = _block_sim(policy)
        sim.run(steps=700)
        sim.unfreeze(np.arange(5))  # bottom-layer particles join
        sim.run(steps=700)
        out.append(sim)
    fixed, adaptive = out
    gov = adaptive.thread_governor
    assert gov is not None and fixed.thread_governor is None
    assert gov.steps[1] > 0 and gov.steps[2] > 0 and gov.probes >= 20  # split often, on both counts
    assert sum(gov.steps.values()) == 1400
    assert fixed.n_bonds < fixed.bonds["broken"].size  # bonds broke
    assert adaptive.time == fixed.time and adaptive.steps == fixed.steps
    for name in ("positions", "velocities", "angular_velocities", "forces"):
        assert np.array_equal(getattr(adaptive, name), getattr(fixed, name)), name
    assert np.array_equal(adaptive.bonds["broken"], fixed.bonds["broken"])
    assert adaptive.n_rebuilds == fixed.n_rebuilds


def test_clumps_on_changing_thread_counts_move_as_on_a_fixed_count(eager_governor):
    """A clump system is not sliced (its fused kick is not split-invariant): its thread count
    changes between run() chunks, and it moves as on a fixed count to the last bit."""
    rng = np.random.default_rng(3)
    pos = np.array([[x, y, 0.04 + 0.045 * k] for k, (x, y) in enumerate(rng.uniform(-0.01, 0.01, (8, 2)))])
    q = rng.normal(size=(8, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    out = []
    for policy in ("fixed", "adaptive"):
        sim = Simulation(thread_policy=policy)
        sim.add_material(Material("soft", density=1280.0, youngs_modulus=1.0e7, poisson_ratio=0.28))
        sim.set_interaction("soft", "soft", Interaction(0.5, 0.5, 0.05))
        sim.add_clumps(pos, "pyramid", material="soft", orientations=q)
        sim.add_plane(material="soft")
        sim.run(duration=0.2, callback=lambda s: None, every=200)  # calls of 200 steps
        out.append(sim)
    fixed, adaptive = out
    gov = adaptive.thread_governor
    assert gov.steps[1] > 0 and gov.steps[2] > 0  # a clump system changes its count between calls
    # whole calls only: each count ran whole chunks of 200 steps, one of them the last, shorter one
    assert sorted(m % 200 for m in gov.steps.values()) == sorted([0, adaptive.steps % 200])
    for name in ("clump_positions", "clump_orientations", "clump_velocities", "forces"):
        assert np.array_equal(getattr(adaptive, name), getattr(fixed, name)), name
