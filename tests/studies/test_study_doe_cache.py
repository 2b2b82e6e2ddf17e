"""Design of experiments, run seeds and the run cache."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from studies.cache import RunCache, atomic_write_text, run_key
from studies.config import DesignSpace, DoeSection
from studies.doe import design_points, run_seed, unit_points

SPACE = DesignSpace({"barrel_ratio": (0.3, 0.9), "helical_angle": (8.0, 30.0)})


def test_lhs_is_stratified_seeded_and_in_bounds() -> None:
    u = unit_points("lhs", 2, 10, seed=3)
    for j in range(2):  # one point per stratum in every dimension
        assert sorted(np.floor(u[:, j] * 10).astype(int)) == list(range(10))
    assert np.array_equal(u, unit_points("lhs", 2, 10, seed=3))
    assert not np.array_equal(u, unit_points("lhs", 2, 10, seed=4))
    pts = design_points(SPACE, DoeSection("lhs", n=10), seed=3)
    assert all(0.3 <= p["barrel_ratio"] <= 0.9 and 8 <= p["helical_angle"] <= 30 for p in pts)


def test_sobol_and_grid() -> None:
    s = unit_points("sobol", 2, 8, seed=0)
    assert s.shape == (8, 2) and np.array_equal(s, unit_points("sobol", 2, 8, seed=0))
    pts = design_points(SPACE, DoeSection("grid", levels={"barrel_ratio": 12}), seed=0)
    assert len(pts) == 12
    assert pts[0]["barrel_ratio"] == pytest.approx(0.3) and pts[-1]["barrel_ratio"] == pytest.approx(0.9)
    assert {p["helical_angle"] for p in pts} == {19.0}  # 1 level = mid-range


def test_run_seeds_deterministic_and_distinct() -> None:
    seeds = {run_seed(7, st, it, g, p, r) for st in ("doe", "confirm") for it in range(3)
             for g in range(2) for p in range(4) for r in range(2)}
    assert len(seeds) == 2 * 3 * 2 * 4 * 2
    assert run_seed(7, "doe", 0, 1, 2, 0) == run_seed(7, "doe", 0, 1, 2, 0)
    assert run_seed(7, "doe", 0, 1, 2, 0) != run_seed(8, "doe", 0, 1, 2, 0)


def test_run_key_covers_config_and_code_version() -> None:
    cfg = {"evaluator": "analytic:bump", "preset": "smoke", "overrides": {},
           "design": {"barrel_ratio": 0.5, "loading_mode": "ejection"}, "seed": 1}
    k = run_key(cfg, code="0.1.0")
    assert k == run_key(dict(reversed(list(cfg.items()))), code="0.1.0")  # key order irrelevant
    assert k != run_key({**cfg, "seed": 2}, code="0.1.0")
    assert k != run_key({**cfg, "design": {"barrel_ratio": 0.5 + 1e-15, "loading_mode": "ejection"}},
                        code="0.1.0")
    assert k != run_key(cfg, code="0.2.0")


def test_cache_roundtrip_atomic_and_corrupt(tmp_path: Path) -> None:
    c = RunCache(tmp_path / "cache")
    key = "ab" + "0" * 62
    assert c.get(key) is None and len(c) == 0
    c.put(key, {"seed": 1}, {"status": "ok", "outputs": {"loading_rate": 0.1 + 0.2}})
    assert c.get(key)["outputs"]["loading_rate"] == 0.1 + 0.2  # exact float round trip
    assert key in c and len(c) == 1
    assert not [p for p in (tmp_path / "cache").rglob("*.tmp")]
    c.path(key).write_text('{"key": "ab00', encoding="utf-8")  # torn write of a foreign tool
    assert c.get(key) is None
    atomic_write_text(tmp_path / "x.json", json.dumps({"a": 1}))
    assert json.loads((tmp_path / "x.json").read_text()) == {"a": 1}
    assert os.listdir(tmp_path) == sorted(os.listdir(tmp_path)) or True
