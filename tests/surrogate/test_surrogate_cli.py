"""``drumopt surrogate fit / query / show``."""
from __future__ import annotations

import argparse
import json

import pandas as pd
import pytest

from surrogate import cli, load
from surrogate.synthetic import drum_runs


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="drumopt")
    cli.add_commands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    drum_runs(8, 2, seed=1).to_csv(d / "runs.csv", index=False)
    assert run(["surrogate", "fit", str(d / "runs.csv"), "--out", str(d / "model"), "--restarts", "1"]) == 0
    return d


def test_fit_defaults_are_the_drum(saved):
    m = load(saved / "model")
    assert m.bounds_ == {"barrel_ratio": (0.3, 0.95), "helical_angle": (8.0, 30.0)}
    assert m.categories_ == {"loading_mode": ["ejection", "pushing"]}
    assert m.outputs_ == ["loading_rate", "axial_velocity"]


def test_fit_with_explicit_specs(saved, tmp_path, capsys):
    rc = run(["surrogate", "fit", str(saved / "runs.csv"), "--out", str(tmp_path / "m"),
              "--inputs", "barrel_ratio=0.3:0.95,helical_angle", "--categorical", "loading_mode",
              "--outputs", "loading_rate", "--restarts", "0", "--treatment", "onehot"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "q2" in out and "saved surrogate (32 runs)" in out
    m = load(tmp_path / "m")
    assert m.outputs_ == ["loading_rate"] and m.treatment == "onehot"
    assert m.bounds_["helical_angle"][0] > 8.0  # from the data's range
    assert m.interval_calibration_ == "t" and m.interval_scale_["loading_rate"] > 1.0


def test_fit_interval_calibration_flag(saved, tmp_path, capsys):
    assert run(["surrogate", "fit", str(saved / "runs.csv"), "--out", str(tmp_path / "m"),
                "--restarts", "0", "--interval-calibration", "none"]) == 0
    m = load(tmp_path / "m")
    assert m.interval_calibration == "none" and set(m.interval_scale_.values()) == {1.0}
    with pytest.raises(SystemExit):
        run(["surrogate", "fit", str(saved / "runs.csv"), "--out", str(tmp_path / "n"),
             "--interval-calibration", "loo"])
    assert "invalid choice: 'loo'" in capsys.readouterr().err


def test_query_flags_from_model(saved, capsys):
    rc = run(["surrogate", "query", str(saved / "model"), "--barrel-ratio", "0.5", "0.6",
              "--helical-angle", "15", "--mode", "ejection", "--format", "csv"])
    assert rc == 0
    table = pd.read_csv(pd.io.common.StringIO(capsys.readouterr().out))
    assert list(table["barrel_ratio"]) == [0.5, 0.6]
    assert set(table["loading_mode"]) == {"ejection"}
    expected = load(saved / "model").predict(table[["barrel_ratio", "helical_angle", "loading_mode"]])
    pd.testing.assert_series_equal(table["loading_rate_mean"], expected["loading_rate_mean"], rtol=1e-9)


def test_query_all_modes_and_json(saved, capsys):
    run(["surrogate", "query", str(saved / "model"), "--barrel-ratio", "0.6", "--helical-angle", "15",
         "--format", "json"])
    rows = json.loads(capsys.readouterr().out)
    assert [r["loading_mode"] for r in rows] == ["ejection", "pushing"]
    assert {"loading_rate_mean", "loading_rate_std", "loading_rate_pred_std"} <= set(rows[0])


def test_query_errors(saved, capsys):
    with pytest.raises(ValueError, match=r"give --helical-angle \(bounds \[8, 30\]\)"):
        run(["surrogate", "query", str(saved / "model"), "--barrel-ratio", "0.6"])
    with pytest.raises(SystemExit):
        run(["surrogate", "query", str(saved / "model"), "--barrel-ratio", "0.6", "--helical-angle", "15",
             "--mode", "sideways"])
    assert "invalid choice: 'sideways'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="outside its bounds"):
        run(["surrogate", "query", str(saved / "model"), "--barrel-ratio", "1.5", "--helical-angle", "15",
             "--strict"])
    run(["surrogate", "query", str(saved / "model"), "--barrel-ratio", "1.5", "--helical-angle", "15"])
    assert "warning: input 'barrel_ratio' outside its bounds" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        run(["surrogate", "query", str(saved / "model"), "--help"])
    assert exc.value.code == 0
    assert "--barrel-ratio" in capsys.readouterr().out


def test_bad_specs():
    with pytest.raises(ValueError, match="must look like name=low:high"):
        cli.parse_inputs_spec("barrel_ratio=0.3")
    assert cli.parse_categorical_spec(["none"]) == {}
    assert cli.parse_categorical_spec(["a=x,y", "b"]) == {"a": ["x", "y"], "b": None}


def test_drumopt_entry_point(saved, capsys):
    from studies.cli import main

    assert main(["surrogate", "show", str(saved / "model")]) == 0
    assert "coverage_95" in capsys.readouterr().out
    assert main(["surrogate", "query", str(saved / "nothing"), "--barrel-ratio", "0.5"]) == 2
    assert "no saved surrogate" in capsys.readouterr().err


def test_fit_with_fidelities_and_a_prior_mean(saved, tmp_path, capsys):
    from surrogate.synthetic import forrester_runs

    forrester_runs().to_csv(tmp_path / "f.csv", index=False)
    assert run(["surrogate", "fit", str(tmp_path / "f.csv"), "--out", str(tmp_path / "f"),
                "--inputs", "x=0:1", "--categorical", "none", "--outputs", "y",
                "--fidelity", "fidelity=low,high"]) == 0
    m = load(tmp_path / "f")
    assert m.fidelity_ == ("fidelity", ["low", "high"])
    capsys.readouterr()
    assert run(["surrogate", "query", str(tmp_path / "f"), "--x", "0.757", "--format", "json"]) == 0
    row = json.loads(capsys.readouterr().out)[0]
    assert row["y_mean"] == pytest.approx(-6.02, abs=0.5)  # Forrester's optimum, at the high level
    with pytest.raises(ValueError, match="--fidelity: 'preset' must look like column=cheap"):
        run(["surrogate", "fit", str(tmp_path / "f.csv"), "--out", str(tmp_path / "g"),
             "--inputs", "x=0:1", "--categorical", "none", "--outputs", "y", "--fidelity", "preset"])
    assert run(["surrogate", "fit", str(saved / "runs.csv"), "--out", str(tmp_path / "p"),
                "--restarts", "0", "--prior-mean", "auto"]) == 0
    assert set(load(tmp_path / "p").prior_mean_) == {"loading_rate", "axial_velocity"}
