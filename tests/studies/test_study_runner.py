"""End to end on analytic evaluators (the real GPSurrogate): known optimum, retries, cache,
kill and resume, Dask, reproducibility, and the shipped ci.toml through the CLI."""
from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

import studies
from studies.cli import main as drumopt
from studies.config import parse_config
from studies.evaluators import BumpEvaluator
from studies.runner import TIMING_COLUMNS, StudyMismatch, run_study, resume_study

pytest.importorskip("surrogate", reason="the GP surrogate package is needed end to end")

HERE = Path(__file__).parent
REPO = HERE.parent.parent
STUDY_DIR = Path(studies.__file__).parent

SMALL = {
    "study": {"name": "small", "seed": 11},
    "design": {"continuous": {"barrel_ratio": [0.33, 0.95], "helical_angle": [8.0, 30.0]},
               "categorical": {"loading_mode": ["ejection", "pushing"]}},
    "dem": {"evaluator": "analytic:bump", "overrides": {"noise": 1.0}},
    "doe": {"n": 8},
    "surrogate": {"options": {"n_restarts": 1}},
    "optimise": {"n_trials": 40, "replicates": 2, "tolerance": 0.03, "budget": 30,
                 "max_iterations": 4, "pareto": {"enabled": False}},
    "execution": {"jobs": 1, "retries": 1},
    "outputs": {"plots": False, "report": False},
}


def small(**patch) -> dict:  # noqa: ANN003
    d = copy.deepcopy(SMALL)
    for dotted, v in patch.items():
        *path, key = dotted.split("__")
        t = d
        for p in path:
            t = t.setdefault(p, {})
        t[key] = v
    return d


def table(out: Path) -> pd.DataFrame:
    return pd.read_csv(out / "runs.csv").drop(columns=list(TIMING_COLUMNS))


# --------------------------------------------------------------------------- the shipped CI study


def test_ci_study_end_to_end(tmp_path: Path) -> None:
    """`drumopt study run studies/ci.toml`: converges near the known optimum, writes every
    output, and a second identical run executes nothing."""
    out = tmp_path / "ci"
    assert drumopt(["study", "run", str(STUDY_DIR / "ci.toml"), "--out", str(out), "--quiet"]) == 0
    for name in ("runs.csv", "recommendations.csv", "confirmations.csv", "iterations.csv",
                 "pareto.csv", "report.md", "manifest.json", "state.json", "study.toml",
                 "optuna.journal", "plots/slice_barrel_ratio.png", "plots/pareto.png",
                 "plots/convergence.png"):
        assert (out / name).exists(), name
    assert (out / "surrogate").exists()
    runs = pd.read_csv(out / "runs.csv")
    assert {"run", "stage", "seed", "status", "attempts", "wall_time_s", "barrel_ratio",
            "helical_angle", "loading_mode", "loading_rate", "axial_velocity"} <= set(runs.columns)
    assert (runs["status"] == "ok").all() and runs["seed"].is_unique
    # each run's cost as measured: its process's CPU time, at most all cores for its wall time
    assert (runs["cpu_time_s"] >= 0).all()
    assert (runs["cpu_time_s"] <= runs["wall_time_s"] * (os.cpu_count() or 1) + 0.05).all()
    recs = pd.read_csv(out / "recommendations.csv").set_index("group")
    # stated tolerance: within 0.05 of the known barrel ratio and 3° of the helical angle
    for mode in ("ejection", "pushing"):
        r, opt = recs.loc[mode], BumpEvaluator.optimum(mode)
        assert r["status"] == "converged"
        assert abs(r["barrel_ratio"] - opt["barrel_ratio"]) < 0.05, r
        assert abs(r["helical_angle"] - opt["helical_angle"]) < 3.0, r
        assert bool(r["agreement"]) and r["confirmed_n"] == 2
        assert r["interval_lo"] <= r["confirmed_mean"] <= r["interval_hi"]
    assert len(runs) <= 40  # the budget
    pareto = pd.read_csv(out / "pareto.csv")
    assert set(pareto["group"]) == {"ejection", "pushing"} and len(pareto) >= 10
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["analytic_evaluator"] and manifest["status"] == "complete"
    assert manifest["seeds"]["study"] == 7 and "drumopt" in manifest["versions"]
    assert "Analytic evaluator" in (out / "report.md").read_text()
    before = (out / "runs.csv").read_text()
    # a second identical study runs nothing and gives the same table
    res = run_study(STUDY_DIR / "ci.toml", out, progress=False)
    assert res.executed == 0 and res.from_cache == len(runs)
    assert (out / "runs.csv").read_text() == before
    assert drumopt(["study", "status", str(out)]) == 0
    assert drumopt(["study", "report", str(out)]) == 0


# --------------------------------------------------------------------------- reproducibility, Dask


def test_same_seeds_same_results_and_dask(tmp_path: Path) -> None:
    cfg = parse_config(small())
    a = run_study(cfg, tmp_path / "a", progress=False)
    b = run_study(cfg, tmp_path / "b", progress=False)
    assert a.executed == b.executed == len(a.runs) > 16
    pd.testing.assert_frame_equal(table(tmp_path / "a"), table(tmp_path / "b"))
    assert (tmp_path / "a/recommendations.csv").read_text() == (tmp_path / "b/recommendations.csv").read_text()
    other = run_study(parse_config(small(study__seed=12)), tmp_path / "c", progress=False)
    assert not table(tmp_path / "c")["seed"].isin(table(tmp_path / "a")["seed"]).any()
    assert other.executed > 0

    distributed = pytest.importorskip("distributed", reason="dask[distributed] not installed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        d = run_study(cfg, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert d.executed == a.executed
    pd.testing.assert_frame_equal(table(tmp_path / "dask"), table(tmp_path / "a"))


# --------------------------------------------------------------------------- failures and retries


def test_flaky_runs_are_retried_and_recorded(tmp_path: Path) -> None:
    cfg = parse_config(small(dem__evaluator="analytic:flaky",
                             dem__overrides={"noise": 1.0, "fail_rate": 0.3}))
    res = run_study(cfg, tmp_path / "f", progress=False)
    runs = res.runs
    for r in runs.itertuples():  # each run's fate follows from its seed
        first = BumpEvaluator.failure_draw(r.seed, 0) < 0.3
        second = BumpEvaluator.failure_draw(r.seed, 1) < 0.3
        assert r.attempts == (2 if first else 1)
        assert r.status == ("failed" if first and second else "ok")
        if r.status == "failed":
            assert "simulated failure" in r.error and pd.isna(r.loading_rate)
    assert (runs["attempts"] == 2).any()
    assert (runs["status"] == "failed").any(), "pick a study seed that exercises a failure"
    # the study still finishes, with a recommendation per mode
    assert set(res.recommendations["group"]) == {"ejection", "pushing"}
    assert res.recommendations["confirmed_mean"].notna().all()
    # resuming does not rerun the recorded failures (unless asked to)
    again = resume_study(tmp_path / "f", progress=False)
    assert again.executed == 0


# --------------------------------------------------------------------------- kill and resume


def test_killed_study_resumes_losing_nothing_repeating_nothing(tmp_path: Path) -> None:
    study = small(dem__evaluator="python:study_test_evaluators:killable",
                  study__name="killed")
    cfg = parse_config(study)
    out, markers = tmp_path / "killed", tmp_path / "markers"
    (tmp_path / "killed.json").write_text(json.dumps(study))
    env = {**os.environ, "DRUMOPT_TEST_MARKERS": str(markers), "DRUMOPT_TEST_KILL_AFTER": "19",
           "PYTHONPATH": os.pathsep.join([str(HERE), str(REPO), os.environ.get("PYTHONPATH", "")])}
    script = ("import json, sys; from studies.config import parse_config; "
              "from studies.runner import run_study; "
              f"run_study(parse_config(json.load(open({str(tmp_path / 'killed.json')!r}))), "
              f"{str(out)!r}, progress=False, allow_python_evaluator=True)")
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == -9, proc.stderr  # SIGKILL in the middle of run 20
    killed = pd.read_csv(out / "runs.csv")
    assert len(killed) == 19 and (killed["stage"] == "confirm").any()  # killed mid-confirmation
    assert json.loads((out / "state.json").read_text())["status"] == "running"  # no clean-up

    os.environ["DRUMOPT_TEST_MARKERS"] = str(markers)
    try:
        res = resume_study(out, progress=False, allow_python_evaluator=True)
    finally:
        del os.environ["DRUMOPT_TEST_MARKERS"]
    assert res.from_cache == 19 and res.executed == len(res.runs) - 19
    # every run executed exactly once, over both sessions
    seeds = sorted(int(p.name.split("-")[0]) for p in markers.glob("*.run"))
    assert seeds == sorted(res.runs["seed"])
    # and the final table equals an uninterrupted study's
    os.environ["DRUMOPT_TEST_MARKERS"] = str(tmp_path / "markers2")
    try:
        ref = run_study(cfg, tmp_path / "ref", progress=False, allow_python_evaluator=True)
    finally:
        del os.environ["DRUMOPT_TEST_MARKERS"]
    pd.testing.assert_frame_equal(table(out), table(tmp_path / "ref"))
    assert ref.status == res.status


def test_other_study_in_same_dir_is_refused(tmp_path: Path) -> None:
    run_study(parse_config(small(optimise__budget=16)), tmp_path / "s", progress=False)
    with pytest.raises(StudyMismatch, match="holds a different study"):
        run_study(parse_config(small(optimise__budget=18)), tmp_path / "s", progress=False)


def test_constraints_from_the_config_bind(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    cfg = parse_config(small(optimise__constraints=[{"output": "axial_velocity", "min": 0.42}],
                             optimise__budget=20))
    res = run_study(cfg, tmp_path / "c", progress=True)  # the progress bar must not get in the way
    recs = res.recommendations.set_index("group")
    for mode in ("ejection", "pushing"):
        assert recs.loc[mode, "axial_velocity_predicted_mean"] >= 0.42 - 1e-3
    # it binds: the unconstrained ejection optimum has a lower axial velocity
    opt = BumpEvaluator.optimum("ejection")
    assert BumpEvaluator.truth(opt["barrel_ratio"], opt["helical_angle"])["axial_velocity"] < 0.42
    assert recs.loc["ejection", "helical_angle"] > opt["helical_angle"] + 2
    assert "DEM runs" in capsys.readouterr().err


def test_report_says_what_scale_the_answer_holds_for_and_how_many_runs_were_steady():
    from types import SimpleNamespace

    import pandas as pd

    from dem.shearer.config import PRESET_SCOPE
    from studies.report import _scale_lines

    def cfg(preset, modes=("ejection",), overrides=None):
        return SimpleNamespace(dem=SimpleNamespace(preset=preset, evaluator="dem:shearer", overrides=overrides or {}),
                               design=SimpleNamespace(groups=[{"loading_mode": m} for m in modes], fixed={}))

    runs = pd.DataFrame({"status": ["ok", "ok", "failed", "ok"], "steady": [True, False, None, True]})
    text = "\n".join(_scale_lines(cfg("smoke"), runs))
    assert PRESET_SCOPE["smoke"] in text and "not read its recommendation as a design answer" in text
    assert "2 of 3 finished runs" in text
    paper = "\n".join(_scale_lines(cfg("paper"), runs.iloc[:0]))
    assert "design answers" in paper and "Steady cut" not in paper and "cowl" not in paper
    # pushing mode: the report says what a missing cowl does, unless the study builds one
    both = "\n".join(_scale_lines(cfg("paper", ("ejection", "pushing")), runs.iloc[:0]))
    assert "Pushing mode without a cowl" in both and "cowl.enabled = true" in both
    for overrides in ({"cowl.enabled": True}, {"cowl": {"enabled": True}}):  # dotted or nested, as the scene reads them
        cowl = "\n".join(_scale_lines(cfg("paper", ("pushing",), overrides), runs.iloc[:0]))
        assert "without a cowl" not in cowl


def test_a_sweep_whose_budget_is_its_design_writes_every_output(tmp_path: Path) -> None:
    """A validation sweep (`paper_sweep.toml`): the budget is the design of experiments, so no
    group gets a recommendation; the report and the plots are still written, and say so."""
    cfg = parse_config(small(optimise__budget=16, outputs__plots=True, outputs__report=True))
    res = run_study(cfg, tmp_path / "sweep", progress=False)
    out = tmp_path / "sweep"
    assert len(pd.read_csv(out / "runs.csv")) == 16
    assert (out / "report.md").stat().st_size > 0
    assert (out / "plots" / "slice_barrel_ratio.png").stat().st_size > 0
    assert json.loads((out / "state.json").read_text())["status"] != "failed"
    assert "**ejection**: budget spent" in (out / "report.md").read_text()
    assert res is not None
