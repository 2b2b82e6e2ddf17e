"""The screw-conveyor prior mean (issue #20 item 2), against known truth.

A truth whose trend is linear in the screw conveyor's log fill, log 1 / ((1 − (Dg/Dy)²) tan α),
plus a small wiggle: with four designs per mode the prior mean must predict held-out points
better than a constant mean, and ``"auto"`` must choose it by cross-validation. On a truth
with no such trend ``"auto"`` keeps whichever cross-validates better, and says so.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from surrogate import GPSurrogate
from surrogate import synthetic as syn

LO_R, HI_R = syn.DRUM_INPUTS["barrel_ratio"]
LO_A, HI_A = syn.DRUM_INPUTS["helical_angle"]


def _log_fill(u: np.ndarray) -> np.ndarray:
    r = LO_R + u[:, 0] * (HI_R - LO_R)
    a = LO_A + u[:, 1] * (HI_A - LO_A)
    return -np.log((1 - r ** 2) * np.tan(np.radians(a)))


def screw_truth(u: np.ndarray, mode: str) -> np.ndarray:
    """Loading rate [%] falling with the fill, steeper in pushing, plus a small wiggle."""
    slope = -8.0 if mode == "ejection" else -5.0
    base = 70.0 if mode == "ejection" else 20.0
    return base + slope * _log_fill(u) + 0.5 * np.sin(5 * u[:, 0] + 2 * u[:, 1])


@pytest.fixture(scope="module")
def screw_runs() -> pd.DataFrame:
    return syn.make_runs(screw_truth, n_designs=4, replicates=2, noise_std=1.0, seed=4)


def test_the_prior_mean_predicts_a_screw_like_truth_better_from_few_designs(make_model, screw_runs):
    held = syn.truth_grid(screw_truth, 300)
    const = make_model(prior_mean="constant").fit(screw_runs)
    screw = make_model(prior_mean="screw_conveyor").fit(screw_runs)
    for mode in syn.DRUM_MODES:
        part = held[held.loading_mode == mode]
        # 4 designs per mode: a constant mean reaches Q² 0.80 / 0.48, the prior 0.99 / 0.68
        assert screw.score(part) > const.score(part) + 0.1, (mode, screw.score(part), const.score(part))
    auto = make_model(prior_mean="auto").fit(screw_runs)
    assert auto.prior_mean_ == {"y": "screw_conveyor"}
    q = auto.prior_q2_["y"]
    assert set(q) == {"constant", "screw_conveyor"} and q["screw_conveyor"] > q["constant"]
    pd.testing.assert_frame_equal(auto.predict(held), screw.predict(held))


def test_auto_keeps_the_better_cross_validated_mean_and_reports_both(make_model, shift_runs):
    auto = make_model(prior_mean="auto").fit(shift_runs)
    q = auto.prior_q2_["y"]
    assert auto.prior_mean_["y"] == max(q, key=q.get)
    assert make_model().fit(shift_runs).prior_q2_["y"].keys() == {"constant"}


def test_the_default_constant_mean_adds_no_column(make_model, shift_runs):
    m = make_model().fit(shift_runs)
    assert m.estimators_["y"].X_train_.shape[1] == 3  # two inputs + the mode code
    assert "trend" not in repr(m.kernels_["y"])


def test_a_prior_mean_needs_the_drum_inputs():
    runs = syn.forrester_runs()
    with pytest.raises(ValueError, match=r"prior_mean='screw_conveyor' needs the continuous inputs \['barrel_ratio', 'helical_angle'\]"):
        GPSurrogate(inputs={"x": (0, 1)}, outputs=["y"], prior_mean="screw_conveyor").fit(runs)
    with pytest.raises(ValueError, match="prior_mean must be one of"):
        GPSurrogate(inputs={"x": (0, 1)}, outputs=["y"], prior_mean="linear").fit(runs)


def test_save_and_load_keep_a_prior_mean_model_bit_identical(make_model, screw_runs, tmp_path):
    m = make_model(prior_mean="auto").fit(screw_runs)
    m.save(tmp_path / "m")
    back = GPSurrogate.load(tmp_path / "m")
    held = syn.truth_grid(screw_truth, 50)
    pd.testing.assert_frame_equal(back.predict(held), m.predict(held), check_exact=True)
    assert back.prior_mean_ == m.prior_mean_ and back.prior_q2_ == m.prior_q2_
