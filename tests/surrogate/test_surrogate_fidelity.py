"""Several fidelities in one GPSurrogate (issue #20 item 1), against known truth.

Forrester, Sóbester & Keane's (2007) two-fidelity function is the standard analytic check: 11
cheap runs of a function with a different trend and 4 expensive ones. A single-fidelity GP on
the 4 expensive runs cannot know the function; the two-fidelity model must recover it.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from surrogate import GPSurrogate
from surrogate import synthetic as syn
from surrogate.validation import q2

FID = {"fidelity": ["low", "high"]}
X_TEST = pd.DataFrame({"x": np.linspace(0.0, 1.0, 201)})


def _model(**kw) -> GPSurrogate:
    return GPSurrogate(inputs={"x": (0.0, 1.0)}, outputs=["y"], seed=0, n_restarts=3, **kw)


@pytest.fixture(scope="module")
def forrester_fit():
    runs = syn.forrester_runs(n_low=11, n_high=4)
    return runs, _model(fidelity=FID).fit(runs)


def test_two_fidelities_recover_the_expensive_function_from_four_runs(forrester_fit):
    runs, mf = forrester_fit
    truth = syn.forrester(X_TEST["x"].to_numpy())
    single = _model().fit(runs[runs.fidelity == "high"])
    q_mf = q2(truth, mf.predict(X_TEST)["y_mean"].to_numpy())
    q_sf = q2(truth, single.predict(X_TEST)["y_mean"].to_numpy())
    assert q_mf > 0.95, q_mf
    assert q_sf < 0.5, q_sf  # 4 points do not determine the function
    # its minimum within 1 % of the range of the known optimum x = 0.757
    x_best = X_TEST["x"].to_numpy()[np.argmin(mf.predict(X_TEST)["y_mean"].to_numpy())]
    assert abs(x_best - syn.FORRESTER_OPTIMUM[0]) < 0.01, x_best


def test_a_frame_without_the_fidelity_is_predicted_at_the_highest_level(forrester_fit):
    _, mf = forrester_fit
    top = mf.predict(X_TEST)
    pd.testing.assert_frame_equal(top, mf.predict(X_TEST.assign(fidelity="high")))
    low = mf.predict(X_TEST.assign(fidelity="low"))["y_mean"].to_numpy()
    # noiseless cheap runs on an 11-point grid: the low level interpolates its function
    assert q2(syn.forrester(X_TEST["x"].to_numpy(), "low"), low) > 0.99


def test_the_fidelity_terms_are_reported(forrester_fit):
    _, mf = forrester_fit
    corr = mf.fidelity_correlation_["y"]
    assert set(corr) == {"low", "high"} and corr["high"] == pytest.approx(1.0)
    # the cheap and expensive functions' own correlation over [0, 1] is 0.737
    x = np.linspace(0.0, 1.0, 1001)
    true = np.corrcoef(syn.forrester(x, "low"), syn.forrester(x))[0, 1]
    assert corr["low"] == pytest.approx(true, abs=0.1), (corr["low"], true)
    assert set(mf.fidelity_noise_std_["y"]) == {"low", "high"}
    assert mf.noise_std_["y"] == mf.fidelity_noise_std_["y"]["high"]
    s = mf.summary()
    assert "fidelity_correlation[low]" in s.columns
    assert {"low", "high"} <= set(mf.validation.loc["y"].index)
    assert "fidelity" in repr(mf.describe())


def _drum_fidelity_runs(low_truth, n_low=12, n_high=4, seed=0, noise=0.3):
    """Runs of a two-mode drum-like truth: many cheap, few expensive, 2 replicates each."""
    def high(u, mode):
        return syn.drum_like(u, mode)[0] / 10.0

    low = syn.make_runs(lambda u, m: low_truth(u, m, high), n_designs=n_low, replicates=2,
                        noise_std=noise, seed=seed).assign(preset="smoke")
    top = syn.make_runs(high, n_designs=n_high, replicates=2, noise_std=noise,
                        seed=seed + 1).assign(preset="paper")
    return pd.concat([low, top], ignore_index=True), high


@pytest.mark.parametrize("related", [True, False])
def test_the_learned_correlation_follows_how_related_the_levels_are(make_model, related):
    def low_truth(u, mode, high):
        if related:  # a scaled, shifted copy of the expensive function
            return 0.7 * high(u, mode) - 1.0
        return 2.0 * np.sin(7.0 * u[:, 1] + 3.0 * u[:, 0])  # unrelated

    runs, high = _drum_fidelity_runs(low_truth, seed=3)
    mf = make_model(fidelity={"preset": ["smoke", "paper"]}).fit(runs)
    rho = mf.fidelity_correlation_["y"]["smoke"]
    if related:
        assert rho > 0.8, rho
        held = syn.truth_grid(lambda u, m: high(u, m), 200)
        single = make_model().fit(runs[runs.preset == "paper"])
        assert mf.score(held) > single.score(held) + 0.2, (mf.score(held), single.score(held))
    else:
        assert rho < 0.5, rho


def test_save_and_load_keep_a_multi_fidelity_model_bit_identical(forrester_fit, tmp_path):
    _, mf = forrester_fit
    mf.save(tmp_path / "m")
    back = GPSurrogate.load(tmp_path / "m")
    pd.testing.assert_frame_equal(back.predict(X_TEST), mf.predict(X_TEST), check_exact=True)
    pd.testing.assert_frame_equal(back.validation, mf.validation, check_exact=True)
    assert back.fidelity_correlation_ == mf.fidelity_correlation_
    assert back.fidelity_noise_std_ == mf.fidelity_noise_std_
    # several fidelities: the default interval is the cross-validated one
    assert mf.interval_calibration == "auto" and back.interval_calibration_ == mf.interval_calibration_ == "cv"
    assert back.interval_scale_ == mf.interval_scale_


@pytest.mark.parametrize("fidelity, match", [
    ("preset", "fidelity must be None or one"),
    ({"a": ["x"], "b": ["y"]}, "fidelity must be None or one"),
    ({"preset": "smoke"}, r"fidelity\['preset'\] must be a non-empty list"),
    ({"preset": ["smoke", "smoke"]}, "distinct"),
])
def test_a_bad_fidelity_parameter_is_refused_naming_it(fidelity, match):
    with pytest.raises(ValueError, match=match):
        _model(fidelity=fidelity).fit(syn.forrester_runs())


def test_runs_of_an_unknown_fidelity_or_without_the_column_are_refused():
    runs = syn.forrester_runs()
    with pytest.raises(ValueError, match=r"fidelity 'fidelity' has unknown value\(s\) \['high'\]"):
        _model(fidelity={"fidelity": ["low", "mid"]}).fit(runs)
    with pytest.raises(ValueError, match="no column 'preset'"):
        _model(fidelity={"preset": ["low", "high"]}).fit(runs)
    fitted = _model(fidelity=FID).fit(runs)
    with pytest.raises(ValueError, match="unknown value"):
        fitted.predict(X_TEST.assign(fidelity="paper"))


def test_predict_cov_is_the_joint_of_predict(fitted, held_out):
    """The latent covariance's diagonal is ``<output>_std``²; nearby designs correlate."""
    rows = held_out.iloc[:5]
    mean, cov = fitted.predict_cov(rows, "y")
    p = fitted.predict(rows)
    np.testing.assert_allclose(mean, p["y_mean"].to_numpy(), rtol=1e-12)
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), p["y_std"].to_numpy(), rtol=1e-6)
    np.testing.assert_allclose(cov, cov.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(cov) > -1e-9)
    twins = pd.concat([rows.iloc[[0]], rows.iloc[[0]].assign(barrel_ratio=rows.iloc[0]["barrel_ratio"] + 1e-4)])
    _, c2 = fitted.predict_cov(twins, "y")
    assert c2[0, 1] / np.sqrt(c2[0, 0] * c2[1, 1]) > 0.99
    with pytest.raises(ValueError, match="not modelled"):
        fitted.predict_cov(rows, "z")
