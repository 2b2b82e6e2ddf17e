"""A two-fidelity DEM study against its one-fidelity peer (issue #20 item 5, on the DEM).

Reads two finished results directories, ``studies/fidelity_dem.toml``'s (``smoke`` + ``lab``)
and ``studies/fidelity_dem_lab_only.toml``'s (``lab`` alone, about the same stated
core-seconds), and reports for each: runs and measured CPU time (``runs.csv``'s
``cpu_time_s``, core-s) per preset, the recommendation per loading mode with its predicted
and confirmed loading rate, and how good that recommendation is on a *reference* model: a
GPSurrogate fitted to every ``lab`` run of both studies (no study sees the other's runs, the
reference sees them all). The CPU time is also given without each run's build (``build_s``),
which holds the one-off settling of a wall packing on a machine that has not cached it. Regret = the reference's best mean over the design range less its
mean at the recommendation, in points of loading rate, with the reference's standard
deviation there.

    python benchmarks/fidelity_dem_compare.py results/fidelity_dem results/fidelity_dem_lab_only \
        --out benchmarks/results/fidelity_dem_compare_DATE.json
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from surrogate import GPSurrogate

MODES = ["ejection", "pushing"]
LO, HI = 0.33, 0.90  # the studies' barrel_ratio range


def _lab_runs(runs: pd.DataFrame) -> pd.DataFrame:
    runs = runs[runs["status"] == "ok"]
    if "preset" in runs:
        runs = runs[runs["preset"] == "lab"]
    return runs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", type=Path, nargs="+", help="results directories, the two-fidelity study first")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    all_runs = {d: pd.read_csv(d / "runs.csv") for d in a.dirs}
    lab = pd.concat([_lab_runs(r) for r in all_runs.values()], ignore_index=True)
    ref = GPSurrogate(inputs={"barrel_ratio": (LO, HI)}, categorical={"loading_mode": MODES},
                      outputs=["loading_rate"], seed=0).fit(lab)
    grid = pd.DataFrame([{"barrel_ratio": r, "loading_mode": m, "helical_angle": 15.0}
                         for m in MODES for r in np.linspace(LO, HI, 115)])
    pg = ref.predict(grid)
    grid["mean"], grid["std"] = pg["loading_rate_mean"].to_numpy(), pg["loading_rate_std"].to_numpy()
    best = {m: grid[grid["loading_mode"] == m].sort_values("mean").iloc[-1] for m in MODES}
    out = {"reference": {"n_lab_runs": int(len(lab)),
                         "q2_loo": {m: float(ref.validation.loc[("loading_rate", m), "q2"]) for m in MODES},
                         "noise_std": float(ref.noise_std_["loading_rate"]),
                         "optimum": {m: {"barrel_ratio": float(best[m]["barrel_ratio"]),
                                         "loading_rate": float(best[m]["mean"]), "std": float(best[m]["std"])}
                                     for m in MODES}},
           "studies": {}}
    for d, runs in all_runs.items():
        presets = runs["preset"] if "preset" in runs else pd.Series(["lab"] * len(runs))
        # a run's build includes settling its wall packing the first time a machine needs it
        # (cached after: the second study reuses the first one's), so the cost is also given
        # without the builds
        run_cpu = runs["cpu_time_s"] - runs["build_s"].fillna(0.0)
        cost = {p: {"runs": int((presets == p).sum()),
                    "cpu_core_s": float(runs.loc[presets == p, "cpu_time_s"].sum()),
                    "cpu_core_s_without_builds": float(run_cpu[presets == p].sum()),
                    "median_cpu_core_s_without_build": float(run_cpu[presets == p].median())}
                for p in presets.unique()}
        recs = pd.read_csv(d / "recommendations.csv")
        rec = {}
        for _, r in recs.iterrows():
            m = r["loading_mode"]
            at = ref.predict(pd.DataFrame([{"barrel_ratio": r["barrel_ratio"], "loading_mode": m,
                                            "helical_angle": 15.0}]))
            rec[m] = {"barrel_ratio": float(r["barrel_ratio"]), "status": str(r["status"]),
                      "predicted": float(r["predicted_mean"]), "confirmed": float(r["confirmed_mean"]),
                      "confirmed_n": int(r["confirmed_n"]),
                      "reference": float(at["loading_rate_mean"].iloc[0]),
                      "reference_std": float(at["loading_rate_std"].iloc[0]),
                      "regret": float(best[m]["mean"] - at["loading_rate_mean"].iloc[0])}
        man = json.loads((d / "manifest.json").read_text())
        out["studies"][d.name] = {"cost": cost, "cpu_core_s": float(runs["cpu_time_s"].sum()),
                                  "cpu_core_s_without_builds": float(run_cpu.sum()),
                                  "stated_core_s": man.get("stated_cost_core_s"), "recommendations": rec}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
