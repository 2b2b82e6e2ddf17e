"""The evaluator registry, the analytic evaluators and the executors (retries, threads)."""
from __future__ import annotations

import os

import pytest

from studies.evaluators import (BumpEvaluator, EvaluationError, Evaluator, FlakyEvaluator, check_available,
                                make_evaluator)
from studies.executors import LocalExecutor, SerialExecutor, Task, make_executor


def test_bump_truth_and_optimum() -> None:
    for mode in ("ejection", "pushing"):
        opt = BumpEvaluator.optimum(mode)
        best = BumpEvaluator.truth(opt["barrel_ratio"], opt["helical_angle"], mode)["loading_rate"]
        for dx, da in ((0.05, 0), (-0.05, 0), (0, 2), (0, -2)):
            near = BumpEvaluator.truth(opt["barrel_ratio"] + dx, opt["helical_angle"] + da, mode)
            assert near["loading_rate"] < best
    # modes differ: the ejection optimum is a poor pushing design
    assert BumpEvaluator.optimum("ejection")["barrel_ratio"] != BumpEvaluator.optimum("pushing")["barrel_ratio"]
    with pytest.raises(EvaluationError, match="unknown loading_mode"):
        BumpEvaluator.truth(0.5, 15, "sideways")


def test_bump_noise_is_seeded() -> None:
    ev = make_evaluator("analytic:bump", overrides={"noise": 2.0})
    assert isinstance(ev, Evaluator)
    p = {"barrel_ratio": 0.5, "helical_angle": 15.0, "loading_mode": "pushing"}
    a, b, c = ev([{**p, "seed": 1}, {**p, "seed": 1}, {**p, "seed": 2}])
    assert a == b and a["loading_rate"] != c["loading_rate"]
    assert abs(a["loading_rate"] - a["loading_rate_true"]) < 10
    with pytest.raises(ValueError, match="unknown option"):
        make_evaluator("analytic:bump", overrides={"nosie": 1})


def test_flaky_fails_reproducibly() -> None:
    ev = FlakyEvaluator(overrides={"fail_rate": 0.5})
    p = {"barrel_ratio": 0.5, "helical_angle": 15.0, "loading_mode": "ejection"}
    outcomes = []
    for seed in range(40):
        fails = BumpEvaluator.failure_draw(seed, 0) < 0.5
        try:
            ev([{**p, "seed": seed, "attempt": 0}])
            outcomes.append(False)
        except EvaluationError:
            outcomes.append(True)
        assert outcomes[-1] == fails
    assert 5 < sum(outcomes) < 35


def test_dem_evaluator_passes_the_point_and_returns_metrics(monkeypatch) -> None:
    import dem.shearer

    over = {"run.duration": 3.0, "metrics.steady_window_end": 3.0}
    ev = make_evaluator("dem:shearer", "smoke", over)  # building imports nothing
    point = {"barrel_ratio": 0.5, "helical_angle": 12.0, "loading_mode": "pushing", "seed": 3, "attempt": 1}
    cfg = ev.scenario_config(point)
    assert cfg == {"preset": "smoke", **over, "barrel_ratio": 0.5, "helical_angle": 12.0,
                   "loading_mode": "pushing", "seed": 3}
    resolved, seed, _ = dem.shearer.scenario_config(cfg)  # the scenario understands it
    assert (resolved.drum.barrel_ratio, resolved.drum.helical_angle, resolved.loading_mode, seed,
            resolved.run.duration) == (0.5, 12.0, "pushing", 3, 3.0)
    seen = []

    def fake(config):
        seen.append(config)
        return {"loading_rate": 40.0, "axial_velocity": 0.3, "zone_mass": {"conveyor": 1.0},
                "config": resolved.to_dict(), "build": {}, "versions": {}, "seed": 3}

    monkeypatch.setattr(dem.shearer, "run_scenario", fake)
    (out,) = ev([point])
    assert seen == [{**cfg, "attempt": 1}]  # a retry: the scenario draws another drum start phase
    assert out == {"loading_rate": 40.0, "axial_velocity": 0.3, "zone_mass": {"conveyor": 1.0}}
    check_available("dem:shearer")  # the scenario exists in this version


def _tasks(n: int, spec: str = "analytic:flaky", overrides: dict | None = None) -> list[Task]:
    return [Task(f"k{i}", spec, "smoke", overrides or {"fail_rate": 0.5},
                 {"barrel_ratio": 0.5, "helical_angle": 15.0, "loading_mode": "ejection", "seed": i},
                 allow_python=spec.startswith("python:"))
            for i in range(n)]


def _expected_attempts(seed: int, retries: int) -> tuple[str, int]:
    for k in range(retries + 1):
        if BumpEvaluator.failure_draw(seed, k) >= 0.5:
            return "ok", k + 1
    return "failed", retries + 1


def test_serial_retries_then_records_failure() -> None:
    out = dict((t.key, o) for t, o in SerialExecutor(retries=1).run(_tasks(30)))
    assert len(out) == 30
    for i in range(30):
        status, attempts = _expected_attempts(i, 1)
        assert (out[f"k{i}"].status, out[f"k{i}"].attempts) == (status, attempts)
        if attempts > 1:
            assert "simulated failure" in out[f"k{i}"].error
    assert any(o.status == "failed" for o in out.values())
    assert any(o.status == "ok" and o.attempts > 1 for o in out.values())


def test_local_processes_match_serial_and_pin_threads() -> None:
    tasks = _tasks(12)
    serial = {t.key: (o.status, o.attempts, o.outputs) for t, o in SerialExecutor(retries=1).run(tasks)}
    with LocalExecutor(jobs=2, numba_threads=1, retries=1) as ex:
        local = {t.key: (o.status, o.attempts, o.outputs) for t, o in ex.run(tasks)}
        assert local == serial
        env = [o.outputs for _, o in ex.run(_tasks(4, "python:study_test_evaluators:environment", {}))]
    assert {e["env"] for e in env} == {"1"} and {e["numba_threads"] for e in env} == {1}
    assert all(e["pid"] != os.getpid() for e in env)


def test_make_executor_choice() -> None:
    assert isinstance(make_executor(jobs=1), SerialExecutor)
    ex = make_executor(jobs=2)
    assert isinstance(ex, LocalExecutor) and ex.threads == max(1, (os.cpu_count() or 1) // 2)


def test_dem_design_space_is_checked_before_any_run(tmp_path) -> None:
    """A design space that holds drums the scenario refuses stops the study up front,
    naming the input and the scenario's reason."""
    from studies.config import parse_config
    from studies.runner import run_study

    cfg = parse_config({
        "study": {"name": "bad", "seed": 1},
        "design": {"continuous": {"barrel_ratio": [0.4, 0.97]}, "categorical": {"loading_mode": ["ejection"]}},
        "dem": {"evaluator": "dem:shearer", "preset": "smoke"},
        "doe": {"n": 4}, "optimise": {"budget": 4},
    })
    with pytest.raises(ValueError, match=r"(?s)design.continuous.*barrel_ratio = 0.97.*drum.barrel_ratio"):
        run_study(cfg, tmp_path / "bad", progress=False)
    assert not (tmp_path / "bad" / "runs.csv").exists()
