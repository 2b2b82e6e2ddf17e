"""Save -> load gives identical predictions; same data and seed give the same model."""
from __future__ import annotations

import json
import pickle

import numpy as np
import pandas as pd
import pytest

import surrogate.io as sio
from surrogate import GPSurrogate, load


@pytest.mark.parametrize("name", ["model_dir", "model.pkl"])
def test_save_load_identical_predictions(fitted, held_out, tmp_path, name):
    path = tmp_path / name
    fitted.save(path)
    back = GPSurrogate.load(path)
    pd.testing.assert_frame_equal(back.predict(held_out), fitted.predict(held_out), check_exact=True)
    pd.testing.assert_frame_equal(back.validation, fitted.validation, check_exact=True)
    pd.testing.assert_frame_equal(back.training_data_, fitted.training_data_)
    assert back.get_params() == fitted.get_params()
    assert not list(path.parent.glob("**/*.tmp")), "temporary files left behind"


def test_directory_layout_and_metadata(fitted, tmp_path):
    fitted.save(tmp_path / "m")
    names = {p.name for p in (tmp_path / "m").iterdir()}
    assert names == {"model.pkl", "meta.json", "training.csv", "validation.csv", "summary.csv"}
    meta = json.loads((tmp_path / "m" / "meta.json").read_text())
    assert meta["format"] == "drumopt.surrogate"
    assert set(meta["versions"]) >= {"python", "numpy", "scipy", "scikit-learn", "pandas", "drumopt"}
    assert meta["config"]["inputs"] == {"barrel_ratio": [0.3, 0.95], "helical_angle": [8.0, 30.0]}
    assert meta["config"]["categorical"] == {"loading_mode": ["ejection", "pushing"]}
    training = pd.read_csv(tmp_path / "m" / "training.csv", index_col=0)
    assert len(training) == 32 and "y" in training
    # module-level load() is the same one-call loader
    assert isinstance(load(tmp_path / "m"), GPSurrogate)


def test_resave_overwrites_atomically(fitted, shift_runs, make_model, tmp_path):
    fitted.save(tmp_path / "m")
    other = make_model(seed=7).fit(shift_runs.iloc[:20])
    other.save(tmp_path / "m")
    assert len(load(tmp_path / "m").training_data_) == 20


def test_load_warns_on_sklearn_version_mismatch(fitted, tmp_path, monkeypatch):
    fitted.save(tmp_path / "m.pkl")
    real = sio.library_versions()
    monkeypatch.setattr(sio, "library_versions", lambda: {**real, "scikit-learn": "0.0.1"})
    with pytest.warns(UserWarning, match="scikit-learn"):
        load(tmp_path / "m.pkl")


def test_load_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no saved surrogate"):
        load(tmp_path / "nothing")
    (tmp_path / "x.pkl").write_bytes(pickle.dumps({"a": 1}))
    with pytest.raises(ValueError, match="not a drumopt surrogate"):
        load(tmp_path / "x.pkl")


def test_same_data_and_seed_same_model(shift_runs, make_model, held_out):
    a = make_model().fit(shift_runs)
    b = make_model().fit(shift_runs.copy())
    np.testing.assert_array_equal(a.kernels_["y"].theta, b.kernels_["y"].theta)
    pd.testing.assert_frame_equal(a.predict(held_out), b.predict(held_out), check_exact=True)
    pd.testing.assert_frame_equal(a.validation, b.validation, check_exact=True)
