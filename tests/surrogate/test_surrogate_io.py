"""Save -> load gives identical predictions; same data and seed give the same model; loading
runs no code from the file (crafted pickles and archives are refused, nothing executes)."""
from __future__ import annotations

import builtins
import json
import os
import pickle
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import surrogate.io as sio
from surrogate import GPSurrogate, load
from surrogate import synthetic as syn


def _assert_same_model(back, fitted, held_out):
    pd.testing.assert_frame_equal(back.predict(held_out), fitted.predict(held_out), check_exact=True)
    pd.testing.assert_frame_equal(back.validation, fitted.validation, check_exact=True)
    pd.testing.assert_frame_equal(back.loo_, fitted.loo_, check_exact=True)
    pd.testing.assert_frame_equal(back.training_data_, fitted.training_data_, check_exact=True)
    pd.testing.assert_frame_equal(back.summary(), fitted.summary(), check_exact=True)
    assert back.get_params() == fitted.get_params()
    for out in fitted.outputs_:
        a, b = back.estimators_[out], fitted.estimators_[out]
        assert a.kernel_ == b.kernel_ and a.kernel == b.kernel
        np.testing.assert_array_equal(a.L_, b.L_)
        np.testing.assert_array_equal(a.alpha_, b.alpha_)
        assert a.log_marginal_likelihood_value_ == b.log_marginal_likelihood_value_
        assert back.noise_std_[out] == fitted.noise_std_[out]
        assert back.mode_correlation_[out] == fitted.mode_correlation_[out]
        assert list(back.train_index_[out]) == list(fitted.train_index_[out])


@pytest.mark.parametrize("name", ["model_dir", "model.npz"])
def test_save_load_identical_predictions(fitted, held_out, tmp_path, name):
    path = tmp_path / name
    fitted.save(path)
    back = GPSurrogate.load(path)
    _assert_same_model(back, fitted, held_out)
    assert not list(path.parent.glob("**/*.tmp")), "temporary files left behind"


@pytest.mark.parametrize("treatment", ["additive", "onehot"])
def test_save_load_identical_other_treatments(shift_runs, make_model, held_out, tmp_path, treatment):
    model = make_model(treatment=treatment, n_restarts=0).fit(shift_runs)
    model.save(tmp_path / "m")
    _assert_same_model(load(tmp_path / "m"), model, held_out)


def test_save_load_no_categorical_two_outputs(tmp_path):
    runs = syn.make_runs(syn.shifted(0.0), n_designs=10, replicates=1, noise_std=0.1, seed=3)
    runs = runs[runs["loading_mode"] == "ejection"].reset_index(drop=True)
    runs["z"] = 2 * runs["y"] + runs["barrel_ratio"]
    model = GPSurrogate(inputs=syn.DRUM_INPUTS, categorical=None, outputs=["y", "z"], seed=1,
                        n_restarts=0).fit(runs)
    model.save(tmp_path / "m.npz")
    grid = syn.truth_grid(syn.shifted(0.0), 50)
    _assert_same_model(load(tmp_path / "m.npz"), model, grid[grid["loading_mode"] == "ejection"])


def test_directory_layout_and_metadata(fitted, tmp_path):
    fitted.save(tmp_path / "m")
    names = {p.name for p in (tmp_path / "m").iterdir()}
    assert names == {"model.npz", "meta.json", "training.csv", "validation.csv", "summary.csv"}
    meta = json.loads((tmp_path / "m" / "meta.json").read_text())
    assert meta["format"] == "drumopt.surrogate" and meta["format_version"] == sio.FORMAT_VERSION == 4
    assert set(meta["versions"]) >= {"python", "numpy", "scipy", "scikit-learn", "pandas", "drumopt"}
    assert meta["config"]["inputs"] == {"barrel_ratio": [0.3, 0.95], "helical_angle": [8.0, 30.0]}
    assert meta["config"]["categorical"] == {"loading_mode": ["ejection", "pushing"]}
    training = pd.read_csv(tmp_path / "m" / "training.csv", index_col=0)
    assert len(training) == 32 and "y" in training
    # the archive holds no pickled object: every entry loads with allow_pickle=False
    with np.load(tmp_path / "m" / "model.npz", allow_pickle=False) as npz:
        assert all(npz[k].dtype != object for k in npz.files)
    # module-level load() is the same one-call loader
    assert isinstance(load(tmp_path / "m"), GPSurrogate)


def test_resave_overwrites_atomically(fitted, shift_runs, make_model, tmp_path):
    fitted.save(tmp_path / "m")
    other = make_model(seed=7).fit(shift_runs.iloc[:20])
    other.save(tmp_path / "m")
    assert len(load(tmp_path / "m").training_data_) == 20


def test_load_warns_on_sklearn_version_mismatch(fitted, tmp_path, monkeypatch):
    fitted.save(tmp_path / "m.npz")
    real = sio.library_versions()
    monkeypatch.setattr(sio, "library_versions", lambda: {**real, "scikit-learn": "0.0.1"})
    with pytest.warns(UserWarning, match="scikit-learn"):
        load(tmp_path / "m.npz")


def test_load_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no saved surrogate"):
        load(tmp_path / "nothing")
    (tmp_path / "x.npz").write_bytes(b"garbage, not a zip")
    with pytest.raises(ValueError, match=r"x\.npz is not a drumopt surrogate file"):
        load(tmp_path / "x.npz")
    np.savez(tmp_path / "y.npz", a=np.arange(3))
    with pytest.raises(ValueError, match=r"y\.npz is not a drumopt surrogate file \(no model.json"):
        load(tmp_path / "y.npz")


def test_save_refuses_pickle_names_and_files_in_the_way(fitted, tmp_path):
    with pytest.raises(ValueError, match=r"not a\s+pickle"):
        fitted.save(tmp_path / "m.pkl")
    (tmp_path / "file").write_text("mine")
    with pytest.raises(ValueError, match="exists and is not a directory"):
        sio.check_save_target(tmp_path / "file")
    assert (tmp_path / "file").read_text() == "mine"


# ------------------------------------------------------------------ untrusted files


class _Payload:
    """Unpickling this creates ``marker`` (stands in for arbitrary code)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (builtins.open, (self.marker, "w"))


def _crafted_pickle(marker) -> bytes:
    return pickle.dumps({"format": "drumopt.surrogate", "format_version": 1, "meta": {},
                         "model": _Payload(marker)})


def test_old_pickle_is_refused_unread(tmp_path):
    marker = tmp_path / "EXECUTED"
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "model.pkl").write_bytes(_crafted_pickle(marker))
    (tmp_path / "p.pkl").write_bytes(_crafted_pickle(marker))
    for target in (tmp_path / "m", tmp_path / "p.pkl"):
        with pytest.raises(ValueError, match=r"(?s)pickle from drumopt 0\.3.*runs code.*surrogate fit"):
            load(target)
    assert not marker.exists()


def test_pickle_disguised_as_npz_is_refused_unread(tmp_path):
    marker = tmp_path / "EXECUTED"
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "model.npz").write_bytes(_crafted_pickle(marker))
    with pytest.raises(ValueError, match="pickle"):
        load(tmp_path / "m")
    assert not marker.exists()


def test_archive_with_pickled_object_array_is_refused(fitted, tmp_path):
    marker = tmp_path / "EXECUTED"
    fitted.save(tmp_path / "good.npz")
    with np.load(tmp_path / "good.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["gp0.X"] = np.array([_Payload(marker)], dtype=object)  # np.savez pickles this entry
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ValueError, match="not a readable drumopt surrogate"):
        load(tmp_path / "bad.npz")
    assert not marker.exists()


def _edit_json(src, dst, edit):
    with np.load(src) as npz:
        arrays = {k: npz[k] for k in npz.files}
    doc = json.loads(str(arrays["model.json"]))
    edit(doc)
    arrays["model.json"] = np.array(json.dumps(doc))
    np.savez(dst, **arrays)


def test_a_file_of_format_3_loads_as_one_fidelity(fitted, held_out, tmp_path):
    """Surrogates saved by 0.5.0 (format 3, before fidelities) load and predict as they did."""
    fitted.save(tmp_path / "new.npz")

    def as_format_3(doc):
        doc["format_version"] = 3
        params = sio.decode(doc["params"], "test")
        params.pop("fidelity")
        params.pop("prior_mean")
        doc["params"] = sio.encode(params)
        for name in ("fidelity_correlation_", "fidelity_noise_std_", "level_mean_", "prior_mean_", "prior_q2_"):
            doc["fitted"].pop(name)

    _edit_json(tmp_path / "new.npz", tmp_path / "old.npz", as_format_3)
    back = load(tmp_path / "old.npz")
    pd.testing.assert_frame_equal(back.predict(held_out), fitted.predict(held_out), check_exact=True)
    assert back.fidelity is None and back.level_mean_ == {"y": None}
    assert back.prior_mean == "constant" and back.prior_mean_ == {"y": "constant"}


def test_archive_naming_other_classes_builds_nothing(fitted, tmp_path):
    fitted.save(tmp_path / "good.npz")

    def evil_kernel(doc):
        doc["gps"]["y"]["kernel"] = {"__kernel__": "system", "params": {"command": "touch x"}}

    _edit_json(tmp_path / "good.npz", tmp_path / "k.npz", evil_kernel)
    with pytest.raises(ValueError, match=r"k\.npz.*kernel 'system' is not one a drumopt surrogate uses"):
        load(tmp_path / "k.npz")

    def bad_shape(doc):
        doc["gps"]["y"]["index"] = 5

    _edit_json(tmp_path / "good.npz", tmp_path / "s.npz", bad_shape)
    with pytest.raises(ValueError, match=r"s\.npz: missing array 'gp5.X'"):
        load(tmp_path / "s.npz")


def _drumopt(*args, cwd):
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "studies.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def test_cli_query_and_show_of_crafted_pickle_run_nothing(tmp_path):
    marker = tmp_path / "EXECUTED"
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "model.pkl").write_bytes(_crafted_pickle(marker))
    for cmd in (["surrogate", "show", "m"],
                ["surrogate", "query", "m", "--barrel-ratio", "0.5", "--helical-angle", "15"]):
        r = _drumopt(*cmd, cwd=tmp_path)
        assert r.returncode == 2, r.stderr
        assert "drumopt: error:" in r.stderr and "re-fit" in r.stderr.lower().replace("re-fits", "re-fit")
        assert "Traceback" not in r.stderr
    assert not marker.exists()


def test_same_data_and_seed_same_model(shift_runs, make_model, held_out):
    a = make_model().fit(shift_runs)
    b = make_model().fit(shift_runs.copy())
    np.testing.assert_array_equal(a.kernels_["y"].theta, b.kernels_["y"].theta)
    pd.testing.assert_frame_equal(a.predict(held_out), b.predict(held_out), check_exact=True)
    pd.testing.assert_frame_equal(a.validation, b.validation, check_exact=True)
