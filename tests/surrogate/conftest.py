"""Shared fixtures of the surrogate tests: synthetic runs with known truth (fixed seeds)."""
from __future__ import annotations

import pytest

from surrogate import GPSurrogate
from surrogate import synthetic as syn

NOISE = 0.1
"""True noise standard deviation of one synthetic run."""
SHIFT = 0.8
"""True shift of the pushing mode over the ejection mode."""
N_RESTARTS = 2


def _make_model(**kw) -> GPSurrogate:
    params = dict(
        inputs=syn.DRUM_INPUTS,
        categorical={"loading_mode": syn.DRUM_MODES},
        outputs=["y"],
        seed=0,
        n_restarts=N_RESTARTS,
    )
    params.update(kw)
    return GPSurrogate(**params)


@pytest.fixture(scope="session")
def make_model():
    """Factory of unfitted models for the synthetic drum inputs (keyword overrides)."""
    return _make_model


@pytest.fixture(scope="session")
def shift_runs():
    """32 runs: 8 LHS designs per mode x 2 replicates, noise 0.1, pushing = ejection + 0.8."""
    return syn.make_runs(syn.shifted(SHIFT), n_designs=8, replicates=2, noise_std=NOISE, seed=0)


@pytest.fixture(scope="session")
def held_out():
    """400 random held-out points per mode with the noiseless truth in column ``y``."""
    return syn.truth_grid(syn.shifted(SHIFT), 400)


@pytest.fixture(scope="session")
def fitted(shift_runs):
    """The default model fitted to ``shift_runs``."""
    return _make_model().fit(shift_runs)


@pytest.fixture(scope="session")
def truth():
    """The true noise std and mode shift of ``shift_runs``."""
    return {"noise": NOISE, "shift": SHIFT}
