"""Measure: DEM runs to a confirmed recommendation vs a dense grid, on the analytic case.

    python benchmarks/study_measure.py [--seeds 10] [--out results/measure] [--indifference MARGIN]

Two cases, both modes, ``analytic:bump`` with 1 % loading-rate noise:

- ``barrel`` - the seed's question: barrel ratio only (helical angle fixed at 15°); the grid
  is the seed's 24 runs (12 barrel diameters 300-850 mm of a 900 mm drum x 2 modes);
- ``barrel+angle`` - the quickstart's question (barrel ratio and helical angle); the grid
  is 6 x 4 per mode = 48 runs.

For each study seed it runs the surrogate study and the grid (each grid point once, the
best observed point per mode is the grid's answer) and reports runs used, the distance of
the answer from the true optimum and the true loading-rate regret (percentage points).
Nothing here needs the DEM; the same comparison on the smoke scenario waits for it.
"""
from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from studies.config import parse_config
from studies.evaluators import BumpEvaluator
from studies.runner import run_study

BASE: dict[str, Any] = {
    "study": {"name": "measure"},
    "design": {"categorical": {"loading_mode": ["ejection", "pushing"]}},
    "dem": {"evaluator": "analytic:bump", "overrides": {"noise": 1.0}},
    "surrogate": {"options": {"n_restarts": 2}},
    "optimise": {"n_trials": 60, "replicates": 2, "tolerance": 0.03, "max_iterations": 6,
                 "pareto": {"enabled": False}},
    "execution": {"jobs": 1},
    "outputs": {"plots": False, "report": False},
}

CASES: dict[str, dict[str, Any]] = {
    "barrel": {"continuous": {"barrel_ratio": [300 / 900, 850 / 900]},
               "fixed": {"helical_angle": 15.0}, "doe_n": 5, "budget": 24,
               "grid": {"barrel_ratio": 12}},
    "barrel+angle": {"continuous": {"barrel_ratio": [300 / 900, 850 / 900],
                                    "helical_angle": [8.0, 30.0]},
                     "fixed": {}, "doe_n": 8, "budget": 40,
                     "grid": {"barrel_ratio": 6, "helical_angle": 4}},
}


def _config(case: str, seed: int, grid: bool) -> dict[str, Any]:
    c = CASES[case]
    d = copy.deepcopy(BASE)
    d["study"] = {"name": f"measure-{case.replace('+', '-')}-{'grid' if grid else 'sm'}-{seed}",
                  "seed": seed}
    d["design"]["continuous"] = c["continuous"]
    if c["fixed"]:
        d["design"]["fixed"] = c["fixed"]
    if grid:
        d["doe"] = {"method": "grid", "levels": c["grid"]}
        n = int(np.prod(list(c["grid"].values()))) * 2
        d["optimise"].update({"budget": n})  # design of experiments only: no confirmation
    else:
        d["doe"] = {"method": "lhs", "n": c["doe_n"]}
        d["optimise"]["budget"] = c["budget"]
    return d


def _truth(mode: str, design: dict[str, float]) -> float:
    return BumpEvaluator.truth(design["barrel_ratio"], design.get("helical_angle", 15.0),
                               mode)["loading_rate"]


def _optimum(case: str, mode: str) -> dict[str, float]:
    return BumpEvaluator.optimum(mode, 15.0 if case == "barrel" else None)


def measure(seeds: int, out: Path) -> pd.DataFrame:
    rows = []
    for case in CASES:
        for seed in range(seeds):
            # the surrogate study
            t0 = time.perf_counter()
            res = run_study(parse_config(_config(case, seed, grid=False)),
                            out / f"{case}-sm-{seed}", progress=False)
            wall = time.perf_counter() - t0
            for _, r in res.recommendations.iterrows():
                mode = r["group"]
                design = {k: float(r[k]) for k in CASES[case]["continuous"]}
                opt = _optimum(case, mode)
                rows.append({"case": case, "method": "surrogate", "seed": seed, "mode": mode,
                             "runs": len(res.runs), "status": r["status"],
                             "converged": r["status"] == "converged",
                             "d_barrel_ratio": abs(design["barrel_ratio"] - opt["barrel_ratio"]),
                             "regret_pp": opt["loading_rate"] - _truth(mode, design),
                             "wall_s": wall})
            # the grid
            t0 = time.perf_counter()
            g = run_study(parse_config(_config(case, seed, grid=True)), out / f"{case}-grid-{seed}",
                          progress=False)
            wall = time.perf_counter() - t0
            runs = g.runs
            for mode, sub in runs.groupby("group"):
                best = sub.loc[sub["loading_rate"].idxmax()]
                design = {k: float(best[k]) for k in CASES[case]["continuous"]}
                opt = _optimum(case, mode)
                rows.append({"case": case, "method": "grid", "seed": seed, "mode": mode,
                             "runs": len(runs), "status": "grid", "converged": True,
                             "d_barrel_ratio": abs(design["barrel_ratio"] - opt["barrel_ratio"]),
                             "regret_pp": opt["loading_rate"] - _truth(mode, design),
                             "wall_s": wall})
    return pd.DataFrame(rows)


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    per_study = df.groupby(["case", "method", "seed"]).agg(
        runs=("runs", "first"), converged=("converged", "all"), wall_s=("wall_s", "first"),
        d_br_max=("d_barrel_ratio", "max"), regret_max=("regret_pp", "max"))
    return per_study.groupby(["case", "method"]).agg(
        studies=("runs", "size"), runs_mean=("runs", "mean"), runs_max=("runs", "max"),
        converged=("converged", "mean"), d_barrel_ratio_mean=("d_br_max", "mean"),
        d_barrel_ratio_worst=("d_br_max", "max"), regret_pp_mean=("regret_max", "mean"),
        regret_pp_worst=("regret_max", "max"), wall_s_mean=("wall_s", "mean"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", type=Path, default=Path("results/measure"))
    ap.add_argument("--indifference", type=float, default=0.0,
                    help="optimise.indifference margin [points of loading rate] (0: off)")
    args = ap.parse_args(argv)
    BASE["optimise"]["indifference"] = args.indifference
    df = measure(args.seeds, args.out)
    args.out.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out / "measure_runs.csv", index=False)
    s = summarise(df)
    s.to_csv(args.out / "measure_summary.csv")
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(s.round(3))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
