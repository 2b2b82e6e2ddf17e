"""Cost-aware infill (optimise.infill): Huang et al.'s augmented expected improvement per unit
cost, on Forrester's two-fidelity pair (cheap f_l = 0.5 f_h + 10 (x − 0.5) − 5; minimise f_h,
whose optimum is at x = 0.7572)."""
from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from scipy.stats import norm

from optimise.infill import augmented_ei, choose_infill, effective_best

GPSurrogate = pytest.importorskip("surrogate.gp").GPSurrogate

LEVELS = ["low", "high"]


def f_high(x):
    return (6 * x - 2) ** 2 * np.sin(12 * x - 4)


def f_low(x):
    return 0.5 * f_high(x) + 10 * (x - 0.5) - 5


@pytest.fixture(scope="module")
def forrester() -> tuple[GPSurrogate, pd.DataFrame]:
    xl, xh = np.linspace(0, 1, 11), np.array([0.0, 0.4, 0.6, 1.0])
    df = pd.concat([pd.DataFrame({"x": xl, "y": f_low(xl), "preset": "low"}),
                    pd.DataFrame({"x": xh, "y": f_high(xh), "preset": "high"})], ignore_index=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = GPSurrogate(inputs={"x": (0, 1)}, outputs=["y"], fidelity={"preset": LEVELS}, seed=0).fit(df)
    return model, df


def _kw(model, df, level, ratio=1.0):
    inc = effective_best(model, df[df.preset == "high"][["x"]], "y", "minimize")
    return dict(objective="y", incumbent=inc, direction="minimize", level=level, top="high",
                column="preset", cost_ratio=ratio)


def test_at_the_answering_level_it_is_the_noisy_ei(forrester) -> None:
    model, df = forrester
    x = np.linspace(0, 1, 201)[:, None]
    kw = _kw(model, df, "high")
    t = augmented_ei(model, x, ["x"], {}, **kw)
    pred = model.predict(pd.DataFrame({"x": x[:, 0]}))
    mu, sd = pred["y_mean"].to_numpy(), pred["y_std"].to_numpy()
    imp = kw["incumbent"] - mu  # minimising
    ei = imp * norm.cdf(imp / sd) + sd * norm.pdf(imp / sd)
    np.testing.assert_allclose(t["ei"], ei, rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(t["correlation"], 1.0)
    noise = model.fidelity_noise_std_["y"]["high"]
    np.testing.assert_allclose(t["noise_factor"], 1 - noise / np.sqrt(sd ** 2 + noise ** 2), rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(t["aei"], ei * t["noise_factor"], rtol=1e-6, atol=1e-12)


def test_a_cheap_run_is_discounted_by_its_correlation_and_scaled_by_the_cost_ratio(forrester) -> None:
    model, df = forrester
    x = np.linspace(0, 1, 101)[:, None]
    one = augmented_ei(model, x, ["x"], {}, **_kw(model, df, "low", 1.0))
    ten = augmented_ei(model, x, ["x"], {}, **_kw(model, df, "low", 10.0))
    np.testing.assert_allclose(ten["aei"], 10 * one["aei"], rtol=1e-12)
    assert np.all((one["correlation"] >= 0) & (one["correlation"] <= 1))
    assert one["correlation"].max() < 0.999  # the cheap level is not the expensive one
    high = augmented_ei(model, x, ["x"], {}, **_kw(model, df, "high"))
    np.testing.assert_allclose(one["ei"], high["ei"])  # the improvement is always the answering level's


def test_the_level_follows_the_cost(forrester) -> None:
    model, df = forrester
    obs = df[df.preset == "high"][["x"]]
    common = dict(objective="y", direction="minimize", levels=LEVELS, seed=0)
    same = choose_infill(model, {"x": (0, 1)}, {}, obs, costs={"low": 1.0, "high": 1.0}, **common)
    cheap = choose_infill(model, {"x": (0, 1)}, {}, obs, costs={"low": 1.0, "high": 100.0}, **common)
    assert same.level == "high" and cheap.level == "low", (same, cheap)
    assert same.per_level["high"] > same.per_level["low"]
    # what the budget cannot pay for is not chosen
    only = choose_infill(model, {"x": (0, 1)}, {}, obs, costs={"low": 1.0, "high": 1.0},
                         affordable=["low"], **common)
    assert only.level == "low"
    assert choose_infill(model, {"x": (0, 1)}, {}, obs, costs={"low": 1.0, "high": 1.0},
                         affordable=[], **common) is None


def test_the_search_finds_the_largest_value_on_a_fine_grid(forrester) -> None:
    model, df = forrester
    obs = df[df.preset == "high"][["x"]]
    c = choose_infill(model, {"x": (0, 1)}, {}, obs, objective="y", direction="minimize", levels=LEVELS,
                      costs={"low": 1.0, "high": 1.0}, seed=3, n_candidates=64)
    grid = np.linspace(0, 1, 20001)[:, None]
    brute = augmented_ei(model, grid, ["x"], {}, **_kw(model, df, c.level))["aei"]
    assert c.value >= brute.max() * (1 - 1e-3), (c.value, brute.max())
    # the expensive level's next run is where the expensive optimum (0.757) is still uncertain
    assert 0.6 < c.design["x"] < 0.9, c
