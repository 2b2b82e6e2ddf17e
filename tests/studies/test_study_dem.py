"""The study pipeline on the real DEM: `drumopt study run studies/ci_dem.toml` (smoke preset,
0.4 s runs), its outputs checked, and a repeat that runs nothing (every run is cached)."""
from __future__ import annotations

import math
import os
from pathlib import Path

import pandas as pd
import pytest

import studies
from studies.cli import main as drumopt
from studies.runner import run_study

STUDY = Path(studies.__file__).parent / "ci_dem.toml"


@pytest.fixture()
def packing_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("DRUMOPT_CACHE", os.environ.get("DRUMOPT_TEST_CACHE", str(tmp_path_factory.mktemp("cache"))))


def test_dem_study_end_to_end(tmp_path: Path, packing_cache) -> None:
    out = tmp_path / "ci_dem"
    assert drumopt(["study", "run", str(STUDY), "--out", str(out), "--quiet"]) == 0
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 10 and (runs["status"] == "ok").all()
    assert set(runs["loading_mode"]) == {"ejection", "pushing"}
    for col in ("loading_rate", "loading_rate_cumulative", "axial_velocity", "excavated_mass", "zone_mass.conveyor",
                "steady", "section_share.0", "filling_rate.input", "fate.run.count.conveyor", "n_particles", "dt"):
        assert col in runs.columns, col
    lr = runs["loading_rate_cumulative"]
    assert ((lr >= 0) & (lr <= 100)).all()
    assert (runs["excavated_mass"] > 0).all()
    zone_sum = runs[[f"zone_mass.{z}" for z in ("conveyor", "gap", "drum_track", "other")]].sum(axis=1)
    assert ((zone_sum - runs["excavated_mass"]).abs() <= 1e-9 * runs["excavated_mass"]).all()
    assert "config.drum.barrel_ratio" not in runs.columns  # metrics, not the echo of the config
    recs = pd.read_csv(out / "recommendations.csv")
    assert set(recs["group"]) == {"ejection", "pushing"}
    assert all(0.35 <= b <= 0.85 for b in recs["barrel_ratio"])
    assert all(math.isfinite(v) for v in recs["loading_rate_cumulative_predicted_mean"])
    for name in ("report.md", "manifest.json", "confirmations.csv"):
        assert (out / name).exists(), name
    # a second identical study runs no DEM and gives the same table
    before = (out / "runs.csv").read_text()
    res = run_study(STUDY, out, progress=False)
    assert res.executed == 0 and res.from_cache == len(runs)
    assert (out / "runs.csv").read_text() == before
