"""The screw-conveyor prior mean against a constant mean, on DEM runs (issue #20 item 2).

Fits ``GPSurrogate`` with ``prior_mean="constant"`` and ``"screw_conveyor"`` to a study's
runs table (default: the 0.5.0 quickstart's 32 `smoke` runs, kept in
``benchmarks/results/quickstart_runs_0.5.0.csv``) and prints each output's leave-one-design-out
Q² within each loading mode, and which one ``"auto"`` chooses.

    python benchmarks/prior_compare.py [RUNS.csv]
"""
from __future__ import annotations

import sys
import warnings
from pathlib import Path

import pandas as pd

from surrogate import GPSurrogate

RUNS = Path(__file__).parent / "results" / "quickstart_runs_0.5.0.csv"


def main(path: Path = RUNS) -> None:
    warnings.simplefilter("ignore")
    runs = pd.read_csv(path)
    runs = runs[runs["status"] == "ok"]
    kw = dict(inputs={"barrel_ratio": (0.33, 0.9), "helical_angle": (8.0, 30.0)},
              categorical={"loading_mode": ["ejection", "pushing"]},
              outputs=["loading_rate", "axial_velocity"], seed=0)
    print(f"{path}: {len(runs)} runs")
    print("| output | mode | Q² constant mean | Q² screw-conveyor prior |")
    print("|---|---|---|---|")
    fits = {pm: GPSurrogate(prior_mean=pm, **kw).fit(runs) for pm in ("constant", "screw_conveyor")}
    for out in kw["outputs"]:
        for mode in ("ejection", "pushing"):
            q = [fits[pm].validation.loc[(out, mode), "q2"] for pm in fits]
            print(f"| {out} | {mode} | {q[0]:.2f} | {q[1]:.2f} |")
    auto = GPSurrogate(prior_mean="auto", **kw).fit(runs)
    print("auto chooses:", auto.prior_mean_)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else RUNS)
