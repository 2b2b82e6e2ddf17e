"""Degenerate and bad input: each raises (or warns) with a message naming field and range/values."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from sklearn.exceptions import NotFittedError

from surrogate import GPSurrogate


def test_fewer_rows_than_inputs_plus_one(shift_runs, make_model):
    with pytest.raises(ValueError, match=r"output 'y': only 3 usable rows.*needs at least 4 \(inputs \+ 1\)"):
        make_model().fit(shift_runs.iloc[:3])


def test_constant_output(shift_runs, make_model):
    with pytest.raises(ValueError, match=r"output 'y' is constant \(2\.5\)"):
        make_model().fit(shift_runs.assign(y=2.5))


def test_nan_output_names_column_and_rows(shift_runs, make_model):
    runs = shift_runs.copy()
    runs.loc[[4, 9], "y"] = np.nan
    with pytest.raises(ValueError, match=r"output 'y' has missing \(NaN\) values in rows \[4, 9\].*missing='drop'"):
        make_model().fit(runs)
    m = make_model(missing="drop").fit(runs)
    assert m.validation.loc[("y", "all"), "n_runs"] == 30
    assert 4 not in m.train_index_["y"]


def test_nan_input(shift_runs, make_model):
    runs = shift_runs.copy()
    runs.loc[2, "helical_angle"] = np.nan
    with pytest.raises(ValueError, match=r"input 'helical_angle' has missing \(NaN/inf\) values in rows \[2\]"):
        make_model().fit(runs)


def test_non_numeric_output(shift_runs, make_model):
    runs = shift_runs.astype({"y": object})
    runs.loc[5, "y"] = "n/a"
    with pytest.raises(ValueError, match=r"output 'y' has non-numeric values \['n/a'\] in rows \[5\]"):
        make_model().fit(runs)


def test_unknown_mode_in_training_and_prediction(shift_runs, make_model, fitted):
    runs = shift_runs.copy()
    runs.loc[3, "loading_mode"] = "sideways"
    with pytest.raises(ValueError, match=r"'loading_mode' has unknown value\(s\) \['sideways'\] in rows \[3\]; "
                                         r"allowed values are \['ejection', 'pushing'\]"):
        make_model().fit(runs)
    q = {"barrel_ratio": 0.6, "helical_angle": 15, "loading_mode": "sideways"}
    with pytest.raises(ValueError, match=r"allowed values are \['ejection', 'pushing'\]"):
        fitted.predict(q)


def test_out_of_bounds_prediction_warns_or_errors(fitted, shift_runs, make_model):
    q = pd.DataFrame({"barrel_ratio": [0.6, 1.2], "helical_angle": [15, 15], "loading_mode": "ejection"})
    with pytest.warns(UserWarning, match=r"input 'barrel_ratio' outside its bounds \[0\.3, 0\.95\] when predicting.*rows \[1\]"):
        p = fitted.predict(q)
    assert np.isfinite(p.to_numpy()).all()
    with pytest.raises(ValueError, match=r"'barrel_ratio' outside its bounds \[0\.3, 0\.95\]"):
        fitted.predict(q, out_of_bounds="error")
    strict = make_model(out_of_bounds="error").fit(shift_runs)
    with pytest.raises(ValueError, match="outside its bounds"):
        strict.predict(q)
    strict.predict(q.iloc[:1])  # in bounds: fine


def test_missing_columns(shift_runs, make_model, fitted):
    with pytest.raises(ValueError, match=r"no column 'loading_rate' \(needed as an output\)"):
        make_model(outputs=["loading_rate"]).fit(shift_runs)
    with pytest.raises(ValueError, match=r"no column 'loading_mode' \(a categorical input, one of \['ejection', 'pushing'\]\)"):
        fitted.predict({"barrel_ratio": 0.5, "helical_angle": 10})


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"treatment": "magic"}, r"treatment must be one of \['onehot', 'exchangeable', 'additive'\], got 'magic'"),
        ({"n_restarts": -1}, r"n_restarts must be an integer >= 0"),
        ({"missing": "ignore"}, r"missing must be one of \['error', 'drop'\]"),
        ({"length_scale_bounds": (1.0, 0.1)}, r"length_scale_bounds must satisfy 0 < low < high"),
        ({"inputs": {"barrel_ratio": (0.95, 0.3)}}, r"inputs\['barrel_ratio'\]: bounds must be finite with low < high"),
        ({"inputs": {}}, r"inputs: give at least one continuous input"),
        ({"outputs": []}, r"outputs: give at least one output"),
        ({"categorical": {"loading_mode": "ejection"}}, r"categorical\['loading_mode'\]: levels must be a non-empty list"),
        ({"outputs": ["y", "barrel_ratio"]}, r"column 'barrel_ratio' is used more than once"),
    ],
)
def test_bad_parameters(shift_runs, make_model, kw, message):
    with pytest.raises(ValueError, match=message):
        make_model(**kw).fit(shift_runs)


def test_not_fitted():
    with pytest.raises(NotFittedError):
        GPSurrogate(inputs={"a": (0, 1)}, outputs=["y"]).predict({"a": 0.5})


def test_levels_and_bounds_inferred_from_data(shift_runs):
    m = GPSurrogate(inputs=["barrel_ratio", "helical_angle"], categorical=["loading_mode"], outputs="y",
                    n_restarts=0).fit(shift_runs)
    assert m.categories_ == {"loading_mode": ["ejection", "pushing"]}
    assert m.bounds_["barrel_ratio"] == (shift_runs.barrel_ratio.min(), shift_runs.barrel_ratio.max())


def test_absent_level_warns(shift_runs, make_model):
    with pytest.warns(UserWarning, match=r"no runs with loading_mode in \['pushing'\]"):
        make_model().fit(shift_runs[shift_runs.loading_mode == "ejection"])


def test_two_categoricals(shift_runs, make_model):
    runs = shift_runs.assign(vanes=np.where(np.arange(len(shift_runs)) % 3 == 0, "2", "3"))
    m = make_model(categorical={"loading_mode": ["ejection", "pushing"], "vanes": ["2", "3"]}).fit(runs)
    assert ("y", "vanes=3") in m.validation.index
    assert m.predict(runs.head(4)).shape == (4, 3)
