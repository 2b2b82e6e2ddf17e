"""Study files from elsewhere run no code unless the user opts in (issue 17 item 1), driven
through the CLI as a user would (subprocess): a crafted TOML naming a ``python:`` evaluator
is validated without importing anything, refused by ``study run`` / ``study resume`` without
``--allow-python-evaluator``; ``preset`` / ``seed`` / design inputs in ``dem.overrides``
are refused by name."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).parent
REPO = HERE.parent.parent


def drumopt(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "NUMBA_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([str(HERE), str(REPO), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "studies.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def crafted(tmp_path: Path, marker: Path, evaluator: str = "python:builtins:exec") -> Path:
    """A study whose evaluator, if built, executes its preset string as code."""
    code = json.dumps(f"open({str(marker)!r}, 'w').write('pwned')")  # a TOML basic string
    p = tmp_path / "evil.toml"
    p.write_text(f'''[study]
name = "evil"
[design.continuous]
barrel_ratio = [0.33, 0.95]
[dem]
evaluator = "{evaluator}"
preset = {code}
[doe]
n = 4
[optimise]
budget = 8
''')
    return p


def test_validate_imports_and_calls_nothing(tmp_path: Path) -> None:
    marker = tmp_path / "EXECUTED"
    crafted(tmp_path, marker)
    r = drumopt("study", "validate", "evil.toml", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "not imported" in r.stdout and "--allow-python-evaluator" in r.stdout
    assert not marker.exists()


def test_validate_does_not_import_a_named_module(tmp_path: Path) -> None:
    marker = tmp_path / "IMPORTED"
    (tmp_path / "evilmod.py").write_text(f"open({str(marker)!r}, 'w')\ndef f(p, o): pass\n")
    crafted(tmp_path, tmp_path / "unused", evaluator="python:evilmod:f")
    r = drumopt("study", "validate", "evil.toml", cwd=tmp_path)
    assert r.returncode == 0 and not marker.exists(), r.stderr
    r = drumopt("study", "run", "evil.toml", "--out", "res", "--quiet", cwd=tmp_path)
    assert r.returncode == 2 and not marker.exists()


def test_run_refuses_python_evaluator_without_opt_in(tmp_path: Path) -> None:
    marker = tmp_path / "EXECUTED"
    crafted(tmp_path, marker)
    r = drumopt("study", "run", "evil.toml", "--out", "res", "--quiet", cwd=tmp_path)
    assert r.returncode == 2
    assert "imports and runs Python code" in r.stderr and "--allow-python-evaluator" in r.stderr
    assert "Traceback" not in r.stderr
    assert not marker.exists()
    assert not (tmp_path / "res" / "runs.csv").exists()


def test_resume_of_a_received_directory_refuses_python_evaluator(tmp_path: Path) -> None:
    marker = tmp_path / "EXECUTED"
    res = tmp_path / "received"
    res.mkdir()
    crafted(tmp_path, marker).rename(res / "study.toml")
    r = drumopt("study", "resume", "received", "--quiet", cwd=tmp_path)
    assert r.returncode == 2 and "--allow-python-evaluator" in r.stderr, r.stderr
    assert not marker.exists()


def test_opt_in_runs_a_python_evaluator(tmp_path: Path) -> None:
    """With the flag the named factory is built (here: the test suite's bump stand-in)."""
    study = tmp_path / "ok.toml"
    study.write_text('''[study]
name = "ok"
seed = 3
[design.continuous]
barrel_ratio = [0.33, 0.95]
[dem]
evaluator = "python:study_test_evaluators:killable"
[doe]
n = 4
[surrogate]
options = { n_restarts = 0 }
[optimise]
budget = 4
n_trials = 10
pareto = { enabled = false }
[execution]
jobs = 1
[outputs]
plots = false
report = false
''')
    env_marker = tmp_path / "markers"
    os.environ["DRUMOPT_TEST_MARKERS"] = str(env_marker)
    try:
        r = drumopt("study", "run", "ok.toml", "--out", "res", "--quiet", "--allow-python-evaluator",
                    cwd=tmp_path)
    finally:
        del os.environ["DRUMOPT_TEST_MARKERS"]
    assert r.returncode == 0, r.stderr
    assert len(list(env_marker.glob("*.run"))) == 4


def _study(tmp_path: Path, overrides: str) -> None:
    (tmp_path / "s.toml").write_text(f'''[study]
name = "s"
[design.continuous]
barrel_ratio = [0.33, 0.95]
[dem]
evaluator = "analytic:bump"
preset = "smoke"
overrides = {overrides}
[doe]
n = 4
[optimise]
budget = 8
''')


def test_preset_seed_and_design_inputs_in_overrides_are_refused(tmp_path: Path) -> None:
    _study(tmp_path, '{ preset = "paper", seed = 5, barrel_ratio = 0.5 }')
    r = drumopt("study", "validate", "s.toml", cwd=tmp_path)
    assert r.returncode == 2
    assert "dem.overrides.preset: set the preset with dem.preset" in r.stderr
    assert "dem.overrides.seed: run seeds are derived from study.seed" in r.stderr
    assert "dem.overrides.barrel_ratio: is a design input" in r.stderr
