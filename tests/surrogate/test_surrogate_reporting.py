"""Summary, notebook repr and plots."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402


def test_summary_and_fitted_attributes(fitted):
    s = fitted.summary()
    assert list(s.index) == ["y"]
    for col in ["n_runs", "noise_std", "signal_std", "mode_correlation", "ls[barrel_ratio]",
                "ls[helical_angle]", "q2_loo", "coverage_95"]:
        assert col in s.columns
    assert 0.0 < s.loc["y", "mode_correlation"] < 1.0
    assert s.loc["y", "noise_std"] == fitted.noise_std_["y"]
    assert "Exchangeable" in repr(fitted.kernels_["y"])
    html = fitted._repr_html_()
    assert "<table" in html and "Validation" in html and "barrel_ratio" in html
    assert fitted._repr_mimebundle_()["text/html"] == html


def test_score_matches_definition(fitted, held_out):
    pred = fitted.predict(held_out)["y_mean"]
    y = held_out["y"]
    expected = 1 - ((y - pred) ** 2).sum() / ((y - y.mean()) ** 2).sum()
    assert fitted.score(held_out) == pytest.approx(expected)


def test_plot_slice(fitted, tmp_path):
    fig = fitted.plot_slice("barrel_ratio", fixed={"helical_angle": 15})
    assert isinstance(fig, Figure)
    (ax,) = fig.axes
    assert ax.get_xlabel() == "barrel_ratio" and ax.get_ylabel() == "y"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["ejection", "pushing"]
    assert len(ax.collections) >= 2  # bands (plus data)
    mean_line = ax.lines[0].get_xydata()
    assert mean_line[0, 0] == pytest.approx(0.3) and mean_line[-1, 0] == pytest.approx(0.95)
    fig.savefig(tmp_path / "slice.png")
    one = fitted.plot_slice("helical_angle", fixed={"loading_mode": "pushing"}, show_pred=False)
    assert [t.get_text() for t in one.axes[0].get_legend().get_texts()] == ["pushing"]
    with pytest.raises(ValueError, match="input must be a continuous input"):
        fitted.plot_slice("loading_mode")
    with pytest.raises(ValueError, match="'speed' is not an input"):
        fitted.plot_slice("barrel_ratio", fixed={"speed": 3})


def test_plot_parity(fitted, tmp_path):
    fig = fitted.plot_parity()
    (ax,) = fig.axes
    assert "Q²=" in ax.get_title()
    assert ax.get_xlabel() == "observed y"
    markers = [ln for ln in ax.lines if ln.get_marker() == "o"]
    assert len(markers) == 2  # one per mode
    x = np.sort(np.concatenate([np.asarray(ln.get_xdata(), float) for ln in markers]))
    y = np.sort(np.concatenate([np.asarray(ln.get_ydata(), float) for ln in markers]))
    np.testing.assert_allclose(x, np.sort(fitted.loo_["y"]))
    np.testing.assert_allclose(y, np.sort(fitted.loo_["loo_mean"]))
    fig.savefig(tmp_path / "parity.png")
