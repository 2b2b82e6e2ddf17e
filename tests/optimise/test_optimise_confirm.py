"""The confirm–refit loop with injected fit/recommend (no surrogate, no DEM)."""
from __future__ import annotations

import math

import pandas as pd
import pytest

from optimise.confirm import ConfirmationLoop, LoopSettings, agreement_interval, moved_by
from optimise.search import Candidate

BOUNDS = {"x": (0.0, 1.0)}
GROUPS = [{"mode": "a"}, {"mode": "b"}]


class Scripted:
    """recommend() returns, per group, designs from a script, one per iteration."""

    def __init__(self, script: dict[str, list[float]], mean: float = 10.0, std: float = 1.0,
                 pred_std: float = 2.0) -> None:
        self.script, self.mean, self.std, self.pred_std = script, mean, std, pred_std
        self.fits = 0

    def fit(self, runs: pd.DataFrame) -> str:
        self.fits += 1
        return f"model{self.fits}"

    def recommend(self, model, group, iteration):  # noqa: ANN001
        xs = self.script[group["mode"]]
        x = xs[min(iteration - 1, len(xs) - 1)]
        return [Candidate(group, {"x": x}, self.mean,
                          {"y_mean": self.mean, "y_std": self.std, "y_pred_std": self.pred_std})]


def drive(loop: ConfirmationLoop, value, used: int = 10) -> list[int]:  # noqa: ANN001
    """Run the loop to the end; ``value(request)`` gives the 'DEM' output (None = failed)."""
    sizes = []
    while True:
        reqs = loop.ask(pd.DataFrame(), used)
        if not reqs:
            return sizes
        sizes.append(len(reqs))
        used += len(reqs)
        loop.tell([(r, None if value(r) is None else {"y": value(r)}) for r in reqs])


def test_interval_formula() -> None:
    lo, hi = agreement_interval(10.0, 1.0, math.sqrt(5.0), n=4, confidence=0.95)
    # std^2 + noise^2/n = 1 + 4/4 = 2
    assert hi - 10.0 == pytest.approx(1.959964 * math.sqrt(2.0), rel=1e-6)
    assert 10.0 - lo == pytest.approx(hi - 10.0)
    assert moved_by({"x": 0.2, "z": 5}, {"x": 0.25, "z": 6}, {"x": (0, 1), "z": (0, 100)}) == \
        pytest.approx(0.05)


def test_converges_when_stable_and_confirmed() -> None:
    s = Scripted({"a": [0.50, 0.51, 0.51], "b": [0.2, 0.6, 0.61, 0.61]})
    loop = ConfirmationLoop(GROUPS, BOUNDS, "y", LoopSettings(tolerance=0.02, replicates=2,
                                                               budget=100), s.fit, s.recommend)
    sizes = drive(loop, lambda r: 10.5)
    assert loop.done and loop.status() == {"a": "converged", "b": "converged"}
    # a: confirmed at round 1, stable at round 2 -> 1 round of runs; b: moved once -> 2 rounds
    assert sizes == [4, 2]
    final = loop.final()
    assert final["a"].design == {"x": 0.50} and final["a"].iteration == 1
    assert final["b"].design == {"x": 0.6} and final["b"].iteration == 2
    assert final["a"].n() == 2 and final["a"].mean() == pytest.approx(10.5)
    assert final["a"].agrees()
    h = loop.history_frame()
    assert list(h.loc[h.group == "a", "status"]) == ["active", "converged"]


def test_disagreement_keeps_confirming_until_budget() -> None:
    s = Scripted({"a": [0.5], "b": [0.5]}, mean=10.0, std=0.5, pred_std=0.6)
    loop = ConfirmationLoop(GROUPS, BOUNDS, "y", LoopSettings(replicates=2, budget=20),
                            s.fit, s.recommend)
    sizes = drive(loop, lambda r: 20.0, used=10)   # far outside the interval, every time
    assert sum(sizes) == 10 and sizes == [4, 4, 2]
    st = loop.status()
    assert st["a"] == "budget spent" or st["b"] == "budget spent"
    assert not any(c.agrees() for c in loop.confirmations)
    assert loop.final()["a"].mean() == 20.0


def test_max_iterations_and_failed_runs() -> None:
    s = Scripted({"a": [0.1, 0.5, 0.9, 0.1], "b": [0.5]})
    loop = ConfirmationLoop(GROUPS, BOUNDS, "y", LoopSettings(replicates=1, max_iterations=3,
                                                               budget=1000), s.fit, s.recommend)
    drive(loop, lambda r: None if r.group["mode"] == "b" else 10.0)  # b's runs all fail
    assert loop.status() == {"a": "max iterations", "b": "max iterations"}
    b = loop.final()["b"]
    assert b.n() == 0 and b.n_failed == 1 and not b.agrees() and math.isnan(b.mean())


def test_top_k_and_budget_trimming() -> None:
    class TopK(Scripted):
        def recommend(self, model, group, iteration):  # noqa: ANN001
            return [Candidate(group, {"x": x}, 1.0, {"y_mean": 10.0, "y_std": 1.0, "y_pred_std": 2.0})
                    for x in (0.5, 0.2, 0.8)]

    s = TopK({})
    loop = ConfirmationLoop(GROUPS, BOUNDS, "y", LoopSettings(replicates=2, top_k=3, budget=18),
                            s.fit, s.recommend)
    reqs = loop.ask(pd.DataFrame(), used=10)
    # group a gets all 3 x 2 runs; b only its best candidate's 2 replicates (8 left)
    assert [(r.group["mode"], r.rank) for r in reqs] == \
        [("a", 0), ("a", 0), ("a", 1), ("a", 1), ("a", 2), ("a", 2), ("b", 0), ("b", 0)]
    with pytest.raises(RuntimeError):
        loop.ask(pd.DataFrame(), used=18)
    loop.tell([(r, {"y": 10.0}) for r in reqs])
    assert len(loop.confirmations) == 4
    assert loop.ask(pd.DataFrame(), used=18) == [] and loop.done


def _wandering(gain_mean: float, gain_sd: float, margin: float):
    """Group a's recommendation jumps across the range every round; gain() is scripted."""
    s = Scripted({"a": [0.1, 0.9] * 5, "b": [0.5]})
    calls = []

    def gain(model, new, old):  # noqa: ANN001
        calls.append((new["x"], old["x"], new["mode"]))
        return gain_mean, gain_sd

    loop = ConfirmationLoop(GROUPS, BOUNDS, "y", LoopSettings(replicates=1, max_iterations=5,
                                                               budget=1000, indifference=margin),
                            s.fit, s.recommend, gain=gain)
    sizes = drive(loop, lambda r: 10.0)  # every confirmation agrees
    return loop, sizes, calls


def test_indifference_stops_a_wandering_group_once_the_gain_is_surely_small() -> None:
    loop, sizes, calls = _wandering(gain_mean=0.2, gain_sd=0.3, margin=1.0)  # 0.2 + 1.645·0.3 < 1
    assert loop.status()["a"] == "converged"
    assert loop.final()["a"].design == {"x": 0.1} and loop.final()["a"].iteration == 1
    assert calls == [(0.9, 0.1, "a")]  # asked once, for the group that moved; b was stable
    h = loop.history_frame()
    row = h[(h.group == "a") & (h.status == "converged")].iloc[0]
    assert row["reason"] == "indifferent" and row["gain"] == 0.2 and row["gain_std"] == 0.3
    assert h[(h.group == "b") & (h.status == "converged")].iloc[0]["reason"] == "stable"


def test_an_uncertain_model_does_not_stop_the_loop() -> None:
    # a small predicted gain with a large uncertainty is not evidence of a flat response
    loop, sizes, calls = _wandering(gain_mean=0.2, gain_sd=2.0, margin=1.0)
    assert loop.status()["a"] == "max iterations" and len(calls) == 5  # asked every round


def test_without_a_margin_the_gain_is_never_asked() -> None:
    loop, sizes, calls = _wandering(gain_mean=0.0, gain_sd=0.0, margin=0.0)
    assert loop.status()["a"] == "max iterations" and calls == []
    with pytest.raises(ValueError, match="indifference needs a gain"):
        ConfirmationLoop(GROUPS, BOUNDS, "y", LoopSettings(indifference=1.0), lambda r: None,
                         lambda m, g, i: [])
