"""``drumopt calibrate fit`` (studies/calibration.py) on a cheap stand-in for the repose heap.

The stand-in angle, 15° + 40° μr + 8° μs plus seeded Gaussian noise (sd 0.5°), has a known
ridge of solutions; the loop must end on it (within the tolerance, checked on the noiseless
function), near the base coal's μs (the prior term), confirm with fresh seeds, cache its
evaluations and write its outputs.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from dem.coals import load_coal
from studies.calibration import fit_coal


def _true_angle(mu_s: float, mu_r: float) -> float:
    return 15.0 + 40.0 * mu_r + 8.0 * mu_s


class StandIn:
    """A picklable evaluator with a ``config`` (so it is cached like the heap evaluator)."""

    def __init__(self) -> None:
        self.calls = 0

    def config(self, p):
        return {"test": "stand-in", "mu_s": p["mu_s"], "mu_r": p["mu_r"], "seed": int(p["seed"])}

    def __call__(self, p):
        self.calls += 1
        noise = np.random.default_rng(int(p["seed"])).normal(0.0, 0.5)
        return {"angle_deg": _true_angle(p["mu_s"], p["mu_r"]) + noise}


def test_fit_reaches_the_target_on_a_stand_in(tmp_path):
    ev = StandIn()
    r = fit_coal("table1", target=37.8, tolerance=1.5, doe=8, rounds=6, seeds=3, evaluate=ev,
                 cache_dir=tmp_path / "cache", out=tmp_path / "out", progress=None)
    coal, s = r["coal"], r["summary"]
    mu_s, mu_r = coal.coal_coal.sliding_friction, coal.coal_coal.rolling_friction
    assert abs(_true_angle(mu_s, mu_r) - 37.8) < 1.5
    assert s["confirmed"] and abs(s["angle_deg"] - 37.8) < 1.5
    assert len(r["confirm"]) == 3
    # the prior keeps μs near the base's 0.80 (the ridge admits μs from 0.3 to 1.0)
    assert abs(mu_s - 0.8) < 0.15
    # coal–steel and the particle are the base's
    base = load_coal("table1")
    assert coal.coal_steel == base.coal_steel and coal.shape == base.shape and coal.rolling_model == "edem"
    for f in ("runs.csv", "confirm.csv", "fit.json", "coal.json", "fit.png"):
        assert (tmp_path / "out" / f).stat().st_size > 0
    stored = json.loads((tmp_path / "out" / "coal.json").read_text())
    assert stored["coal-calibrated"]["coal_coal"]["rolling_friction"] == pytest.approx(mu_r)
    # a re-run evaluates nothing new: every heap comes from the cache, same answer
    calls = ev.calls
    r2 = fit_coal("table1", target=37.8, tolerance=1.5, doe=8, rounds=6, seeds=3, evaluate=ev,
                  cache_dir=tmp_path / "cache", progress=None)
    assert ev.calls == calls
    assert r2["coal"] == coal


@pytest.mark.parametrize("kwargs,name", [
    ({"doe": 1}, "doe"), ({"tolerance": 0}, "tolerance"), ({"bounds": {"mu_s": (0.5, 0.4), "mu_r": (0, 1)}}, "bounds.mu_s"),
    ({"bounds": {"mu_s": (0.1, 0.4)}}, "bounds"), ({"particles": 5}, "particles"), ({"target": 90}, "target"),
])
def test_fit_rejects_bad_options_before_any_heap(kwargs, name):
    ev = StandIn()
    with pytest.raises(ValueError, match=name):
        fit_coal("table1", evaluate=ev, progress=None, **kwargs)
    assert ev.calls == 0


def test_unknown_base_coal_is_named():
    with pytest.raises(ValueError, match="unknown coal 'nope'"):
        fit_coal("nope", evaluate=StandIn(), progress=None)


class TwoBranches(StandIn):
    """A ridge with two solutions at the base's μs 0.8: μr 0.164, where the stand-in heap is not
    a cone (sector scatter 11.4°), and μr 0.836, where it is (4°)."""

    @staticmethod
    def angle(mu_s: float, mu_r: float) -> float:
        return 24.0 + 100.0 * mu_r * (1.0 - mu_r) + 5.0 * (mu_s - 0.8)

    @staticmethod
    def scatter(mu_r: float) -> float:
        return 4.0 + 40.0 * max(0.35 - mu_r, 0.0)

    def __call__(self, p):
        self.calls += 1
        e = np.random.default_rng(int(p["seed"])).normal(0.0, 0.5, 2)
        return {"angle_deg": self.angle(p["mu_s"], p["mu_r"]) + e[0],
                "sector_std_deg": self.scatter(p["mu_r"]) + e[1]}


@pytest.mark.parametrize("max_sector_std", [8.0, 0.0])
def test_the_fit_keeps_to_heaps_that_are_cones(tmp_path, max_sector_std):
    """With the cone rule the fit takes the far solution whose heap is a cone; without it, the
    solution nearest the base coal (the prior), whose heap is not."""
    r = fit_coal("table1", target=37.8, tolerance=1.5, bounds={"mu_s": (0.3, 1.0), "mu_r": (0.05, 0.95)},
                 max_sector_std=max_sector_std, evaluate=TwoBranches(), cache_dir=tmp_path / "c", progress=None)
    coal, s = r["coal"], r["summary"]
    mu_s, mu_r = coal.coal_coal.sliding_friction, coal.coal_coal.rolling_friction
    assert s["confirmed"] and abs(TwoBranches.angle(mu_s, mu_r) - 37.8) < 1.5
    if max_sector_std:
        assert mu_r > 0.6 and s["sector_std_deg"] <= 8.0 and s["max_sector_std_deg"] == 8.0
    else:
        assert mu_r < 0.35 and s["max_sector_std_deg"] is None
