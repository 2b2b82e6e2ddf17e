"""Accuracy and calibration on a synthetic function with known truth (fixed seeds).

Data: 2 inputs, 2 modes (pushing = ejection + 0.8), 8 LHS designs per mode x 2 replicates
(32 runs), Gaussian noise std 0.1; five such datasets (seeds 0-4), every treatment fitted to
each. Coverage from one dataset of 16 designs is a single, strongly correlated measurement
(it ranged 0.86-1.00 over ten seeds), so coverage is pooled over the five datasets; the other
targets hold on every dataset. Tolerances are stated in each test.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from surrogate import GPSurrogate
from surrogate import synthetic as syn
from surrogate.kernels import TREATMENTS
from surrogate.validation import Z95


SEEDS = (0, 1, 2, 3, 4)


@pytest.fixture(scope="module", params=TREATMENTS)
def models(request, make_model, truth):
    """One fitted model of the given treatment per dataset seed."""
    out = []
    for s in SEEDS:
        runs = syn.make_runs(syn.shifted(truth["shift"]), 8, 2, truth["noise"], seed=s)
        out.append(make_model(treatment=request.param).fit(runs))
    return out


def test_q2_above_0_9(models, held_out):
    for m in models:
        assert len(m.training_data_) == 32
        # stored leave-one-design-out Q² against the noisy runs, and Q² against held-out truth
        assert m.validation.loc[("y", "all"), "q2"] > 0.9
        assert m.score(held_out) > 0.9


def test_latent_interval_covers_88_to_99_percent_of_noiseless_truth(models, held_out):
    covered = []
    for m in models:
        p = m.predict(held_out)
        covered.append(np.abs(p["y_mean"] - held_out["y"]) <= Z95 * p["y_std"])
    pooled = float(np.mean(covered))
    assert 0.88 <= pooled <= 0.99, pooled


def test_noise_within_factor_2(models, truth):
    for m in models:
        ratio = m.noise_std_["y"] / truth["noise"]
        assert 0.5 <= ratio <= 2.0, ratio


def test_mode_shift_is_learned(models, held_out, truth):
    ej = held_out[held_out.loading_mode == "ejection"].reset_index(drop=True)
    push = ej.assign(loading_mode="pushing")
    for m in models:
        diff = m.predict(push)["y_mean"] - m.predict(ej)["y_mean"]
        # true difference is 0.8 everywhere: 0.15 on the mean, 0.35 pointwise (95th percentile)
        assert abs(diff.mean() - truth["shift"]) < 0.15, diff.mean()
        assert np.quantile(np.abs(diff - truth["shift"]), 0.95) < 0.35


def test_default_model_beats_ignoring_the_mode(fitted, shift_runs, held_out):
    # without the categorical input the shift is unexplained: a check that the metrics can fail
    blind = GPSurrogate(inputs=syn.DRUM_INPUTS, outputs=["y"], n_restarts=2).fit(shift_runs)
    assert blind.score(held_out) < 0.9 < fitted.score(held_out)


def test_predictive_std_adds_the_noise(fitted, held_out):
    p = fitted.predict(held_out.head(50))
    expected = np.sqrt(p["y_std"] ** 2 + fitted.noise_std_["y"] ** 2)
    np.testing.assert_allclose(p["y_pred_std"], expected, rtol=1e-10)
    assert list(p.columns) == ["y_mean", "y_std", "y_pred_std"]
    assert (p.index == held_out.head(50).index).all()


def test_validation_table(fitted):
    v = fitted.validation
    assert list(v.index) == [("y", "all"), ("y", "ejection"), ("y", "pushing")]
    assert list(v.columns) == ["n_runs", "n_designs", "q2", "rmse", "z_mean", "z_std", "coverage_95"]
    assert v.loc[("y", "all"), "n_runs"] == 32 and v.loc[("y", "all"), "n_designs"] == 16
    # standardised LOO residuals of a calibrated model: mean ~0, spread ~1
    assert abs(v.loc[("y", "all"), "z_mean"]) < 0.4
    assert 0.6 < v.loc[("y", "all"), "z_std"] < 1.5
    assert 0.8 <= v.loc[("y", "all"), "coverage_95"] <= 1.0


def test_more_inputs_and_outputs_without_categorical():
    rng = np.random.default_rng(3)
    u = syn.design(30, 3, seed=3)
    df = pd.DataFrame(u * [2.0, 10.0, 1.0] + [0.0, 5.0, -0.5], columns=["a", "b", "c"])
    df["f"] = np.sin(3 * u[:, 0]) + u[:, 1] ** 2 + rng.normal(0, 0.05, 30)
    df["g"] = u[:, 2] - u[:, 0] + rng.normal(0, 0.05, 30)
    m = GPSurrogate(inputs={"a": (0, 2), "b": (5, 15), "c": (-0.5, 0.5)}, outputs=["f", "g"], n_restarts=1).fit(df)
    assert set(m.noise_std_) == {"f", "g"} and set(m.kernels_) == {"f", "g"}
    assert m.validation.loc[("f", "all"), "q2"] > 0.8 and m.validation.loc[("g", "all"), "q2"] > 0.8
    assert list(m.predict(df.head(3)).columns) == [
        "f_mean", "f_std", "f_pred_std", "g_mean", "g_std", "g_pred_std"
    ]
    assert m.mode_correlation_["f"] is None


def test_leave_one_row_out_is_more_optimistic_with_replicates(fitted, shift_runs, make_model):
    # leaving one replicate out keeps its sibling in: the error is about the noise only
    rows = make_model(cv="row").fit(shift_runs)
    v_row, v_design = rows.validation.loc[("y", "all")], fitted.validation.loc[("y", "all")]
    assert v_row["n_designs"] == v_design["n_designs"] == 16
    assert v_row["rmse"] < v_design["rmse"]
