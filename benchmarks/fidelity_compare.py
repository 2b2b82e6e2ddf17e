"""Two fidelities against one, on functions with known truth (issue #20 item 1).

For each case: a few expensive runs alone (single fidelity) against the same expensive runs
plus many cheap ones of a related function (``GPSurrogate(fidelity=...)``). Measured on
held-out truth at the expensive level: Q², the 95 % interval coverage of the latent mean, and
the learned ``fidelity_correlation_`` against the truth's own correlation (on ``drum`` also the
two-fidelity model with the Student-t interval, ``interval_calibration="t"``, against the
default, which is ``"cv"`` for several fidelities).

Cases:
- ``forrester``: Forrester, Sóbester & Keane's (2007) 1-D pair, 11 cheap noiseless runs on a
  grid, 3–6 expensive ones nested in it;
- ``drum``: the notional two-mode drum function of ``surrogate.synthetic`` (not DEM-derived)
  as the expensive level, a cheap level ``0.7·f + 0.15·sin(5u₁) − 1`` (scaled, shifted, with a
  trend of its own), 12 cheap and 4 expensive designs per mode, 2 replicates each, noise 0.3,
  10 data seeds.

    python benchmarks/fidelity_compare.py [--seeds 10] [--out benchmarks/results/fidelity_compare.json]
"""
from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from surrogate import GPSurrogate
from surrogate import synthetic as syn
from surrogate.validation import Z95, q2


def _coverage(pred: pd.DataFrame, truth: np.ndarray) -> float:
    return float(np.mean(np.abs(truth - pred["y_mean"].to_numpy()) <= Z95 * pred["y_std"].to_numpy()))


def forrester_case(n_high: int) -> dict:
    runs = syn.forrester_runs(n_low=11, n_high=n_high)
    test = pd.DataFrame({"x": np.linspace(0.0, 1.0, 401)})
    truth = syn.forrester(test["x"].to_numpy())
    kw = dict(inputs={"x": (0.0, 1.0)}, outputs=["y"], seed=0)
    mf = GPSurrogate(fidelity={"fidelity": ["low", "high"]}, **kw).fit(runs)
    mf_t = GPSurrogate(fidelity={"fidelity": ["low", "high"]}, interval_calibration="t", **kw).fit(runs)
    sf = GPSurrogate(**kw).fit(runs[runs.fidelity == "high"])
    out = {"case": "forrester", "n_low": 11, "n_high": n_high}
    for tag, model in (("single", sf), ("multi", mf), ("multi_t", mf_t)):
        p = model.predict(test)
        x_best = float(test["x"].to_numpy()[np.argmin(p["y_mean"].to_numpy())])
        out.update({f"q2_{tag}": q2(truth, p["y_mean"].to_numpy()), f"coverage_{tag}": _coverage(p, truth),
                    f"argmin_{tag}": x_best})
    x = np.linspace(0.0, 1.0, 1001)
    out["correlation_true"] = float(np.corrcoef(syn.forrester(x, "low"), syn.forrester(x))[0, 1])
    out["correlation_learned"] = mf.fidelity_correlation_["y"]["low"]
    return out


def _high(u: np.ndarray, mode: str) -> np.ndarray:
    return syn.drum_like(u, mode)[0] / 10.0


def _low(u: np.ndarray, mode: str) -> np.ndarray:
    return 0.7 * _high(u, mode) + 0.15 * np.sin(5.0 * u[:, 1]) - 1.0


def drum_case(seed: int) -> dict:
    low = syn.make_runs(_low, n_designs=12, replicates=2, noise_std=0.3, seed=seed).assign(preset="cheap")
    high = syn.make_runs(_high, n_designs=4, replicates=2, noise_std=0.3, seed=seed + 1000).assign(preset="full")
    runs = pd.concat([low, high], ignore_index=True)
    test = syn.truth_grid(_high, 400, seed=seed + 2000)
    kw = dict(inputs=syn.DRUM_INPUTS, categorical={"loading_mode": syn.DRUM_MODES}, outputs=["y"], seed=0)
    mf = GPSurrogate(fidelity={"preset": ["cheap", "full"]}, **kw).fit(runs)
    mf_t = GPSurrogate(fidelity={"preset": ["cheap", "full"]}, interval_calibration="t", **kw).fit(runs)
    sf = GPSurrogate(**kw).fit(high)
    out = {"case": "drum", "seed": seed}
    for tag, model in (("single", sf), ("multi", mf), ("multi_t", mf_t)):
        p = model.predict(test)
        out.update({f"q2_{tag}": q2(test["y"].to_numpy(), p["y_mean"].to_numpy()),
                    f"coverage_{tag}": _coverage(p, test["y"].to_numpy())})
    grid = syn.truth_grid(_high, 400, seed=seed + 3000)
    u = np.column_stack([(grid[n] - lo) / (hi - lo) for n, (lo, hi) in syn.DRUM_INPUTS.items()])
    out["correlation_true"] = float(np.mean([np.corrcoef(_low(u[grid.loading_mode == m], m),
                                                         _high(u[grid.loading_mode == m], m))[0, 1]
                                             for m in syn.DRUM_MODES]))
    out["correlation_learned"] = mf.fidelity_correlation_["y"]["cheap"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", default="benchmarks/results/fidelity_compare.json")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    rows = [forrester_case(n) for n in (3, 4, 5, 6)] + [drum_case(s) for s in range(args.seeds)]
    df = pd.DataFrame(rows)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(df.round(3).to_string(index=False))
        d = df[df.case == "drum"]
        print("\ndrum, mean over seeds:", d[["q2_single", "q2_multi", "coverage_single", "coverage_multi",
                                              "coverage_multi_t", "correlation_true",
                                              "correlation_learned"]].mean().round(3).to_dict())
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
