"""Nothing lost to a bad path, a torn file or a second process (issue 17 items 2, 3, 5, 6):
corrupt cache entries / bookkeeping files / torn journal lines count as missing, a lock per
results directory, relocatable directories, paths checked before any work, invalid analytic
design spaces refused, groups whose runs all fail get no recommendation."""
from __future__ import annotations

import copy
import json
import os
import shutil
import socket
import subprocess
import sys
import warnings
from pathlib import Path

import pandas as pd
import pytest

from studies.cache import CorruptFileWarning
from studies.config import parse_config
from studies.lock import LOCK_FILE, StudyLocked
from studies.runner import GROUP_FAILED, TIMING_COLUMNS, StudyRunner, resume_study, run_study

HERE = Path(__file__).parent
REPO = HERE.parent.parent

TINY = {
    "study": {"name": "tiny", "seed": 5},
    "design": {"continuous": {"barrel_ratio": [0.33, 0.95]},
               "categorical": {"loading_mode": ["ejection", "pushing"]}},
    "dem": {"evaluator": "analytic:bump"},
    "doe": {"n": 4},
    "surrogate": {"options": {"n_restarts": 0}},
    "optimise": {"n_trials": 16, "replicates": 1, "budget": 10, "max_iterations": 1,
                 "pareto": {"enabled": False}},
    "execution": {"jobs": 1, "retries": 0},
    "outputs": {"plots": False, "report": False},
}


def tiny(**patch) -> dict:  # noqa: ANN003
    d = copy.deepcopy(TINY)
    for dotted, v in patch.items():
        *path, key = dotted.split("__")
        t = d
        for p in path:
            t = t.setdefault(p, {})
        t[key] = v
    return d


def drumopt(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "NUMBA_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([str(HERE), str(REPO), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "studies.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def write_toml(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


TOML = '''[study]
name = "t"
seed = 5
[design.continuous]
barrel_ratio = {br}
[design.categorical]
loading_mode = {modes}
[dem]
evaluator = "analytic:{ev}"
overrides = {overrides}
[doe]
n = 4
[surrogate]
options = {{ n_restarts = 0 }}
[optimise]
budget = 8
n_trials = 16
pareto = {{ enabled = false }}
[execution]
jobs = 1
retries = 0
[outputs]
plots = false
report = false
'''


def toml(br="[0.33, 0.95]", modes='["ejection", "pushing"]', ev="bump", overrides="{}") -> str:
    return TOML.format(br=br, modes=modes, ev=ev, overrides=overrides)


# --------------------------------------------------------------------------- corruption


def test_corrupt_cache_entries_are_set_aside_and_redone(tmp_path: Path) -> None:
    out = tmp_path / "s"
    first = run_study(parse_config(tiny()), out, progress=False)
    entries = sorted((out / "cache").glob("??/*.json"))
    assert len(entries) == len(first.runs) >= 8
    entries[0].write_bytes(os.urandom(200) + b"\xff\xfe")           # random bytes
    entries[1].write_text("[1, 2, 3]")                             # a JSON list
    e = json.loads(entries[2].read_text())
    del e["result"]["status"]
    entries[2].write_text(json.dumps(e))                           # no result.status
    with pytest.warns(CorruptFileWarning) as caught:
        again = resume_study(out, progress=False)
    assert again.executed == 3 and again.from_cache == len(first.runs) - 3
    named = " ".join(str(w.message) for w in caught)
    for p in entries[:3]:
        assert str(p) in named
    assert len(list((out / "cache").glob("??/*.corrupt-*"))) == 3
    pd.testing.assert_frame_equal(again.runs.drop(columns=list(TIMING_COLUMNS)),
                                  first.runs.drop(columns=list(TIMING_COLUMNS)))


def test_torn_journal_line_is_repaired_on_every_resume(tmp_path: Path) -> None:
    out = tmp_path / "s"
    run_study(parse_config(tiny()), out, progress=False)
    journal = out / "optuna.journal"
    intact = journal.read_bytes()
    assert intact.endswith(b"\n")
    journal.write_bytes(intact + b'{"op_code": 4, "worker_id": "ab')  # a kill mid-write
    with pytest.warns(UserWarning, match="torn by a kill"):
        resume_study(out, progress=False)
    assert journal.read_bytes().endswith(b"\n")
    assert len(list(out.glob("optuna.journal.corrupt-*"))) == 1
    for line in journal.read_bytes().splitlines():
        json.loads(line)  # every line whole
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        resume_study(out, progress=False)  # the second resume: no repair needed, no error


def test_unreadable_bookkeeping_files_are_set_aside(tmp_path: Path) -> None:
    out = tmp_path / "s"
    run_study(parse_config(tiny()), out, progress=False)
    (out / "config.resolved.json").write_text("{not json")
    (out / "run.json").write_bytes(b"\x00\x01garbage")
    (out / "state.json").write_text('"a string"')
    r = drumopt("study", "status", "s", cwd=tmp_path)
    assert r.returncode == 2 and "state.json" in r.stderr and "Traceback" not in r.stderr
    with pytest.warns(CorruptFileWarning) as caught:
        again = resume_study(out, progress=False)
    assert again.executed == 0
    text = " ".join(str(w.message) for w in caught)
    assert "config.resolved.json" in text and "run.json" in text
    assert json.loads((out / "state.json").read_text())["status"] == "complete"


# --------------------------------------------------------------------------- lock, relocation


def test_moved_results_directory_resumes_from_its_own_cache(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    first = run_study(parse_config(tiny()), a, progress=False)
    info = json.loads((a / "run.json").read_text())
    assert info["cache_dir"] == "cache" and str(tmp_path) not in json.dumps(info)
    shutil.move(a, b)
    again = resume_study(b, progress=False)
    assert again.executed == 0 and again.from_cache == len(first.runs)
    assert not a.exists()


def test_live_lock_refuses_a_second_study(tmp_path: Path) -> None:
    out = tmp_path / "s"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / LOCK_FILE).write_text(json.dumps({"pid": holder.pid, "host": socket.gethostname(),
                                                 "started": "now"}))
        with pytest.raises(StudyLocked, match=rf"in use by process {holder.pid} on"):
            run_study(parse_config(tiny()), out, progress=False)
        assert not (out / "runs.csv").exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: the lock is stale, taken over with a warning
    with pytest.warns(CorruptFileWarning, match="stale lock"):
        res = run_study(parse_config(tiny()), out, progress=False)
    assert res.executed > 0 and not (out / LOCK_FILE).exists()  # released at the end


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc to tell a process's start")
def test_a_lock_whose_pid_was_reused_is_stale(tmp_path: Path) -> None:
    """Issue 17: a lock naming a live PID that now belongs to another process (a later one
    that reused it) is stale, not live."""
    from studies.lock import process_start

    out = tmp_path / "s"
    out.mkdir()
    me = os.getpid()
    assert process_start(me) is not None and process_start(me) == process_start(me)
    (out / LOCK_FILE).write_text(json.dumps({"pid": me, "host": socket.gethostname(), "started": "long ago",
                                             "pid_start": "another-boot:12345"}))
    with pytest.warns(CorruptFileWarning, match="now belongs to another process"):
        res = run_study(parse_config(tiny()), out, progress=False)
    assert res.executed > 0
    # the same PID with its own start recorded is live
    (out / LOCK_FILE).write_text(json.dumps({"pid": me, "host": socket.gethostname(), "started": "now",
                                             "pid_start": process_start(me)}))
    with pytest.raises(StudyLocked, match=f"in use by process {me}"):
        run_study(parse_config(tiny()), out, progress=False)


def test_lock_of_another_host_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "s"
    out.mkdir()
    (out / LOCK_FILE).write_text(json.dumps({"pid": 1, "host": "elsewhere.example", "started": "x"}))
    r = drumopt("study", "run", str(REPO / "studies" / "ci.toml"), "--out", "s", "--quiet", cwd=tmp_path)
    assert r.returncode == 2 and "elsewhere.example" in r.stderr and "delete" in r.stderr


# --------------------------------------------------------------------------- paths, before any work


def test_output_paths_are_checked_before_any_work(tmp_path: Path) -> None:
    study = write_toml(tmp_path / "s.toml", toml())
    (tmp_path / "file").write_text("mine")
    r = drumopt("study", "run", "s.toml", "--out", "file", "--quiet", cwd=tmp_path)
    assert r.returncode == 2 and "file exists and is not a directory" in r.stderr
    assert (tmp_path / "file").read_text() == "mine"
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "report.md").write_text("my notes")
    r = drumopt("study", "run", "s.toml", "--out", "mine", "--quiet", cwd=tmp_path)
    assert r.returncode == 2 and "not a study results directory" in r.stderr and "report.md" in r.stderr
    assert (mine / "report.md").read_text() == "my notes" and not (mine / "runs.csv").exists()
    r = drumopt("study", "run", "mine", cwd=tmp_path)
    assert r.returncode == 2 and "mine is a directory; give a study TOML file" in r.stderr
    r = drumopt("study", "resume", "s.toml", cwd=tmp_path)
    assert r.returncode == 2 and "is a file, not a results directory" in r.stderr
    assert "Traceback" not in r.stderr and study.exists()


# --------------------------------------------------------------------------- evaluators, failures


def test_analytic_evaluator_refuses_an_invalid_design_space(tmp_path: Path) -> None:
    write_toml(tmp_path / "s.toml", toml(br="[0.33, 1.5]", modes='["ejection", "sideways"]'))
    for cmd in (["study", "validate", "s.toml"], ["study", "run", "s.toml", "--out", "r", "--quiet"]):
        r = drumopt(*cmd, cwd=tmp_path)
        assert r.returncode == 2, r.stdout + r.stderr
        assert "design.continuous.barrel_ratio: [0.33, 1.5] leaves the allowed range (0, 0.95]" in r.stderr
        assert "'sideways' not allowed (allowed: ejection, pushing)" in r.stderr
    assert not (tmp_path / "r" / "runs.csv").exists()


def test_study_whose_runs_all_fail_exits_non_zero(tmp_path: Path) -> None:
    write_toml(tmp_path / "s.toml", toml(ev="flaky", overrides="{ fail_rate = 1.0 }"))
    r = drumopt("study", "run", "s.toml", "--out", "r", "--quiet", cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    assert "every one of the 8 design-of-experiments runs failed" in r.stderr
    assert json.loads((tmp_path / "r" / "state.json").read_text())["status"] == "failed"
    assert not (tmp_path / "r" / "recommendations.csv").exists()


def test_a_group_whose_runs_all_fail_gets_no_recommendation(tmp_path: Path, monkeypatch) -> None:  # noqa: ANN001
    cfg = parse_config(tiny(dem__evaluator="python:study_test_evaluators:fails_pushing"))
    monkeypatch.syspath_prepend(str(HERE))
    res = run_study(cfg, tmp_path / "r", progress=False, allow_python_evaluator=True)
    recs = res.recommendations.set_index("group")
    assert recs.loc["pushing", "status"] == GROUP_FAILED
    assert pd.isna(recs.loc["pushing"].get("predicted_mean", float("nan")))
    assert recs.loc["ejection", "confirmed_mean"] == recs.loc["ejection", "confirmed_mean"]  # not NaN
    confirm = res.runs[res.runs["stage"] == "confirm"]
    assert len(confirm) and (confirm["group"] == "ejection").all()  # no budget spent on pushing


def test_cache_key_hashes_the_resolved_config(tmp_path: Path) -> None:
    from studies.evaluators import ShearerEvaluator

    resolved = ShearerEvaluator("smoke").resolved_config(
        {"barrel_ratio": 0.6, "loading_mode": "pushing", "seed": 3})
    drum = resolved["config"]["drum"]
    assert drum["barrel_ratio"] == 0.6 and "vane_diameter" in drum and resolved["seed"] == 3

    class Ev:  # stands in for an evaluator whose preset value was edited
        def __init__(self, v: float) -> None:
            self.v = v

        def resolved_config(self, point: dict) -> dict:
            return {"vane_diameter": self.v, **point}

    runner = StudyRunner(parse_config(tiny()), tmp_path / "k", progress=False)
    design = {"barrel_ratio": 0.5, "loading_mode": "ejection"}
    preset = runner.cfg.dem.preset
    runner._evs = {preset: Ev(0.30)}
    a = runner._spec("doe", 0, 0, 0, 0, design)
    runner._evs = {preset: Ev(0.31)}
    b = runner._spec("doe", 0, 0, 0, 0, design)
    assert a.seed == b.seed and a.key != b.key and a.config["resolved"]["vane_diameter"] == 0.30


def test_without_a_bar_each_finished_run_is_one_line(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    """Issue 18 item 6: a log (no terminal) shows the study moving, one line per run with its
    design, status and outputs; a resume says which runs came from the cache."""
    out = tmp_path / "log"
    first = run_study(parse_config(tiny()), out, progress=False)
    lines = [l for l in capsys.readouterr().out.splitlines() if l.startswith("tiny: run ")]
    n = len(first.runs)
    assert len(lines) == n
    assert lines[0].startswith("tiny: run 1/") and lines[-1].startswith(f"tiny: run {n}/{n} ")
    row = first.runs.sort_values("run").iloc[0]
    assert f"barrel_ratio {row['barrel_ratio']:.4g}" in lines[0] and ": ok" in lines[0]
    objective = parse_config(tiny()).surrogate.outputs[0]
    assert f"{objective} {row[objective]:.4g}" in lines[0]
    resume_study(out, progress=False)
    again = [l for l in capsys.readouterr().out.splitlines() if l.startswith("tiny: run ")]
    assert len(again) == n and all("(cached)" in l for l in again)
    run_study(parse_config(tiny()), tmp_path / "quiet", progress=False, log_runs=False)
    assert not [l for l in capsys.readouterr().out.splitlines() if l.startswith("tiny: run ")]


def test_a_malformed_scheduler_address_is_refused_before_any_work(tmp_path: Path) -> None:
    """Issue 17: ``--scheduler notanaddress`` used to print an error, hang 40 s and print a
    Dask traceback; the address is now checked with the rest of the study."""
    write_toml(tmp_path / "s.toml", toml())
    for address in ("notanaddress", "tcp://host:99999", "http://x:1"):
        r = drumopt("study", "run", "s.toml", "--out", "r", "--scheduler", address, "--quiet", cwd=tmp_path)
        assert r.returncode == 2, r.stderr
        assert "execution.scheduler" in r.stderr and "HOST:PORT" in r.stderr and "Traceback" not in r.stderr
        assert not (tmp_path / "r").exists()
    from studies.config import _scheduler_problem

    for ok in ("", "tcp://10.0.0.5:8786", "127.0.0.1:8786", "tls://sched.example.org:8786", "inproc://a/b",
               "tcp://[::1]:8786"):
        assert _scheduler_problem(ok) is None, ok


def test_the_resolved_config_holds_the_named_coals_values(monkeypatch) -> None:  # noqa: ANN001
    """Issue 17: the cache key hashed the coal's *name*; a recalibrated coal reused old runs."""
    import dem.coals
    from studies.evaluators import ShearerEvaluator

    point = {"barrel_ratio": 0.6, "loading_mode": "pushing", "seed": 3}
    before = ShearerEvaluator("smoke").resolved_config(point)
    coal = dem.coals.load_coal(before["config"]["coal"]["model"])
    assert before["coal_model"]["coal_coal"]["sliding_friction"] == coal.coal_coal.sliding_friction
    assert before["coal_model"]["bulk_solid_fraction"] == coal.calibration["bulk_solid_fraction"]
    refit = coal.with_friction(coal.name, mu_r=coal.coal_coal.rolling_friction + 0.01)
    monkeypatch.setattr(dem.coals, "load_coal", lambda name, *a, **k: refit)
    after = ShearerEvaluator("smoke").resolved_config(point)
    assert after["config"] == before["config"] and after["coal_model"] != before["coal_model"]


def test_ctrl_c_stops_a_study_cleanly_and_it_resumes(tmp_path: Path) -> None:
    """Issue 17: Ctrl-C printed a KeyboardInterrupt traceback. Now: one line, exit 130, the
    state says 'interrupted', the finished runs are kept and a resume runs only the rest."""
    text = toml().replace('evaluator = "analytic:bump"', 'evaluator = "python:study_test_evaluators:killable"')
    write_toml(tmp_path / "s.toml", text)
    markers = tmp_path / "markers"
    env = {"DRUMOPT_TEST_MARKERS": str(markers), "DRUMOPT_TEST_INTERRUPT_AFTER": "3"}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        r = drumopt("study", "run", "s.toml", "--out", "r", "--allow-python-evaluator", "--quiet", cwd=tmp_path)
    finally:
        for k, v in old.items():
            os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)
    assert r.returncode == 130, r.stderr
    assert "drumopt: interrupted" in r.stderr and "Traceback" not in r.stderr
    assert json.loads((tmp_path / "r" / "state.json").read_text())["status"] == "interrupted"
    assert len(pd.read_csv(tmp_path / "r" / "runs.csv").query("status == 'ok'")) == 3
    os.environ["DRUMOPT_TEST_MARKERS"] = str(markers)
    try:
        r = drumopt("study", "resume", "r", "--allow-python-evaluator", "--quiet", cwd=tmp_path)
    finally:
        del os.environ["DRUMOPT_TEST_MARKERS"]
    assert r.returncode == 0, r.stderr
    runs = pd.read_csv(tmp_path / "r" / "runs.csv")
    assert len(list(markers.glob("*.run"))) == len(runs)  # each run executed once over both
