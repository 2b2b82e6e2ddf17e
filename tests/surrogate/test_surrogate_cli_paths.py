"""``drumopt surrogate fit`` driven as a user would (subprocess): bad ``--out`` and bad
tables are named errors before any fitting, with no traceback."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from surrogate.synthetic import drum_runs


def drumopt(*args, cwd):
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "studies.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


@pytest.fixture()
def runs_csv(tmp_path):
    drum_runs(6, 1, seed=1).to_csv(tmp_path / "runs.csv", index=False)
    return tmp_path / "runs.csv"


def test_fit_out_existing_file_fails_before_reading_the_runs(tmp_path):
    (tmp_path / "taken").write_text("user's file")
    # the runs table does not even exist: the --out error must come first (no work done)
    r = drumopt("surrogate", "fit", "missing.csv", "--out", "taken", cwd=tmp_path)
    assert r.returncode == 2
    assert "taken exists and is not a directory" in r.stderr and "Traceback" not in r.stderr
    assert (tmp_path / "taken").read_text() == "user's file"


def test_fit_out_pickle_name_refused(tmp_path, runs_csv):
    r = drumopt("surrogate", "fit", "runs.csv", "--out", "m.pkl", cwd=tmp_path)
    assert r.returncode == 2 and ".npz" in r.stderr and not (tmp_path / "m.pkl").exists()


def test_fit_header_only_csv(tmp_path):
    (tmp_path / "runs.csv").write_text("barrel_ratio,helical_angle,loading_mode,loading_rate,axial_velocity\n")
    r = drumopt("surrogate", "fit", "runs.csv", "--out", "m", cwd=tmp_path)
    assert r.returncode == 2 and "runs.csv has a header but no rows" in r.stderr
    assert "Traceback" not in r.stderr


def test_fit_directory_as_table(tmp_path):
    r = drumopt("surrogate", "fit", ".", "--out", "m", cwd=tmp_path)
    assert r.returncode == 2 and "is a directory" in r.stderr


def test_fit_nan_hint_names_the_cli_flag(tmp_path, runs_csv):
    import pandas as pd

    df = pd.read_csv(runs_csv)
    df.loc[0, "loading_rate"] = float("nan")
    df.to_csv(runs_csv, index=False)
    r = drumopt("surrogate", "fit", "runs.csv", "--out", "m", "--restarts", "0", cwd=tmp_path)
    assert r.returncode == 2 and "--drop-missing" in r.stderr and "missing='drop'" not in r.stderr
