"""Interval calibration (``interval_calibration``, issue #20 item 4): the factors' definitions,
their effect on predictions, their persistence, and the coverage they buy on synthetic truth."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from surrogate import GPSurrogate, load
from surrogate import synthetic as syn
from surrogate.validation import MAX_INTERVAL_SCALE, Z95, consistency_scale, student_t_scale

KW = dict(inputs=syn.DRUM_INPUTS, categorical={"loading_mode": syn.DRUM_MODES}, outputs=["y"],
          seed=0, n_restarts=2)


def test_student_t_scale_is_the_t_over_normal_quantile():
    # 16 designs, 5 hyper-parameters: nu = 11, t_0.975(11) = 2.2010 (tables)
    assert student_t_scale(16, 5) == pytest.approx(2.2010 / 1.95996, rel=1e-4)
    assert student_t_scale(10_000, 5) == pytest.approx(1.0, abs=1e-3)
    assert student_t_scale(3, 5) == pytest.approx(stats.t.ppf(0.975, 1) / Z95)  # nu floored at 1


def test_consistency_scale_solves_unit_variance():
    # latent variance 1, no noise: mean(r^2 / c^2) = 1 -> c = rms(r) = 2
    assert consistency_scale([2.0, -2.0, 2.0, -2.0], [1.0] * 4, [0.0] * 4) == pytest.approx(2.0, rel=1e-6)
    # latent 1, noise of the mean 0.25: mean(r^2) / (c^2 + 0.25) = 1
    assert consistency_scale([3.0, -3.0], [1.0, 1.0], [0.25, 0.25]) == pytest.approx(np.sqrt(8.75), rel=1e-6)
    # never narrows; capped where the latent part cannot explain the residuals
    assert consistency_scale([0.1, -0.2, 0.3], [1.0] * 3, [0.0] * 3) == 1.0
    assert consistency_scale([50.0, -50.0], [1e-6, 1e-6], [1.0, 1.0]) == MAX_INTERVAL_SCALE


@pytest.fixture(scope="module")
def runs():
    """8 designs x 2 runs per mode of the choking rate (noise 1.5): a dataset where both widen."""
    return syn.make_runs(syn.drum_choking, 8, 2, 1.5, seed=0)


@pytest.fixture(scope="module")
def fits(runs):
    return {c: GPSurrogate(interval_calibration=c, **KW).fit(runs) for c in ("t", "cv", "none")}


def test_default_is_student_t_with_the_fitted_hyper_parameters(fits, runs):
    t = fits["t"]
    assert GPSurrogate().interval_calibration == "auto"
    auto = GPSurrogate(**KW).fit(runs)  # one fidelity: "auto" is the Student-t factor
    assert auto.interval_calibration_ == "t" and auto.interval_scale_ == t.interval_scale_
    n_hyper = len(t.estimators_["y"].kernel_.theta)
    assert n_hyper == 5  # two length scales, signal, mode correlation, noise
    assert t.interval_scale_["y"] == pytest.approx(student_t_scale(16, 5))


@pytest.mark.parametrize("calibration", ["t", "cv"])
def test_calibration_scales_only_the_latent_part(fits, held_out, calibration):
    cal, plain = fits[calibration], fits["none"]
    c = cal.interval_scale_["y"]
    assert plain.interval_scale_["y"] == 1.0 and c > 1.0
    a, b = cal.predict(held_out), plain.predict(held_out)
    np.testing.assert_array_equal(a["y_mean"], b["y_mean"])
    np.testing.assert_allclose(a["y_std"], c * b["y_std"], rtol=1e-12)
    noise = plain.noise_std_["y"]
    np.testing.assert_allclose(a["y_pred_std"], np.sqrt((c * b["y_std"]) ** 2 + noise ** 2), rtol=1e-10)
    assert cal.summary().loc["y", "interval_scale"] == c
    # the validation table describes the fitted GP itself, before the factor
    pd.testing.assert_frame_equal(cal.validation, plain.validation)


def test_cv_scale_is_the_consistency_of_refitted_folds(fits, runs):
    # by hand: 5 folds of the 16 designs, each predicted by a model fitted without it
    designs = runs.groupby(["barrel_ratio", "helical_angle", "loading_mode"], sort=False).ngroup().to_numpy()
    ids = np.unique(designs)
    np.random.default_rng(0).shuffle(ids)
    r, a, b = [], [], []
    for fold in np.array_split(ids, 5):
        test = np.isin(designs, fold)
        m = GPSurrogate(**{**KW, "interval_calibration": "none"}).fit(runs[~test])
        for d in fold:
            rows = runs[designs == d]
            p = m.predict(rows.head(1))
            r.append(rows["y"].mean() - p["y_mean"].iloc[0])
            a.append(p["y_std"].iloc[0] ** 2)
            b.append(m.noise_std_["y"] ** 2 / len(rows))
    assert fits["cv"].interval_scale_["y"] == pytest.approx(consistency_scale(r, a, b), rel=1e-9)


def test_bad_calibration_is_named():
    with pytest.raises(ValueError, match=r"interval_calibration must be one of \['auto', 't', 'cv', 'none'\]"):
        GPSurrogate(inputs=syn.DRUM_INPUTS, outputs=["y"], interval_calibration="loo").fit(
            syn.make_runs(syn.shifted(0.0), 6, 1, 0.1))


def test_coverage_of_small_designs_rises_into_the_target(make_model):
    # the choking function (not the one the defaults were chosen on), 8 designs x 2 runs per
    # mode, noise 1.5, 4 datasets x 800 held-out points: the plain GP covered 0.894 of the
    # truth on 10 datasets (benchmarks/interval_coverage.py), t 0.924, cv 0.932; a pooled
    # tolerance of 0.88 (t) and a rise over the plain GP on every dataset
    pooled = {"none": [], "t": []}
    for ds in range(4):
        data = syn.make_runs(syn.drum_choking, 8, 2, 1.5, seed=ds)
        test = syn.truth_grid(syn.drum_choking, 400, seed=10_000 + ds)
        for c in pooled:
            p = make_model(interval_calibration=c, seed=ds, n_restarts=5).fit(data).predict(test)
            pooled[c].append(np.mean(np.abs(p["y_mean"] - test["y"]) <= Z95 * p["y_std"]))
    assert all(t >= n for t, n in zip(pooled["t"], pooled["none"]))
    assert np.mean(pooled["t"]) >= 0.88, pooled


def test_scale_is_saved_and_a_format_2_file_loads_uncalibrated(fits, held_out, tmp_path):
    cal = fits["cv"]
    cal.save(tmp_path / "m.npz")
    back = load(tmp_path / "m.npz")
    assert back.interval_scale_ == cal.interval_scale_ and back.interval_calibration == "cv"
    pd.testing.assert_frame_equal(back.predict(held_out), cal.predict(held_out), check_exact=True)
    # a file as 0.4.x wrote it: format 2, no interval_calibration parameter, no scale
    with np.load(tmp_path / "m.npz", allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    doc = json.loads(str(arrays["model.json"]))
    doc["format_version"] = 2
    del doc["params"]["__dict__"]["interval_calibration"]
    del doc["fitted"]["interval_scale_"]
    arrays["model.json"] = np.array(json.dumps(doc))
    np.savez_compressed(tmp_path / "old.npz", **arrays)
    old = load(tmp_path / "old.npz")
    assert old.interval_calibration == "none" and old.interval_scale_ == {"y": 1.0}
    np.testing.assert_allclose(old.predict(held_out)["y_std"], fits["none"].predict(held_out)["y_std"],
                               rtol=1e-12)
