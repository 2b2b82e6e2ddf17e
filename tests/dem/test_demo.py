"""The README's main job (``drumopt dem demo``) runs and writes a truthful summary."""
from __future__ import annotations

import json

import numpy as np
import pytest

from dem.demo import build_demo, run_demo


def test_demo_writes_summary_and_keeps_particles_in_the_drum(tmp_path):
    s = run_demo(tmp_path, n_particles=60, duration=0.05, seed=1, vtk=True, progress=False)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["steps"] == s["steps"] and on_disk["n_particles"] == s["n_particles"]
    assert s["n_particles"] == 60
    assert s["simulated_time"] == pytest.approx(0.05, abs=s["dt"])
    assert s["dt_fraction_of_rayleigh"] == pytest.approx(0.2, rel=1e-12)
    assert (tmp_path / "vtk" / "series.pvd").is_file()
    sim = build_demo(60, seed=1)
    sim.run(duration=0.05)
    # every sphere is still inside the 0.9 m shell (radial distance from the y axis < R)
    rho = np.hypot(sim.positions[:, 0], sim.positions[:, 2])
    assert np.all(rho + sim.radii < 0.45 + 1e-3)


def test_demo_rejects_bad_sizes(tmp_path):
    with pytest.raises(ValueError, match="n_particles"):
        build_demo(0)
    with pytest.raises(ValueError, match="duration"):
        run_demo(tmp_path, duration=0.0)
