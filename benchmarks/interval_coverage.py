"""How often the surrogate's 95 % interval of the mean covers the truth (issue #20 item 4).

On the synthetic test functions of :mod:`surrogate.synthetic` (known truth, Gaussian noise
standing in for DEM seeds), for each scenario and each of ``--datasets`` random datasets:
fit ``GPSurrogate`` to ``designs`` designs per loading mode x ``replicates`` runs, predict
``--points`` random held-out points per mode, and count the points whose noiseless truth lies
in ``mean ± 1.96 std`` (the latent 95 % interval). Each interval calibration
(``GPSurrogate(interval_calibration=...)``) is fitted to the same datasets.

Reported per scenario and calibration: the coverage (mean over datasets, and its 10th
percentile: a study sees one dataset, not the average), the median interval scale the
calibration chose, and the held-out Q². Deterministic for given arguments.

    python benchmarks/interval_coverage.py [--datasets 10] [--points 400] [--json FILE] [--png FILE]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from surrogate import GPSurrogate  # noqa: E402
from surrogate import synthetic as syn  # noqa: E402
from surrogate.gp import INTERVAL_CALIBRATIONS  # noqa: E402
from surrogate.validation import Z95, q2  # noqa: E402


def _drum_rate(u: np.ndarray, mode: str) -> np.ndarray:
    return syn.drum_like(u, mode)[0]


# name -> (truth, designs per mode, replicates, noise sd); the first is issue #20's check
SCENARIOS = {
    "drum-like rate, 14x3, sd 1.5": (_drum_rate, 14, 3, 1.5),
    "drum-like rate, 8x2, sd 1.5": (_drum_rate, 8, 2, 1.5),
    "choking rate, 14x3, sd 1.5": (syn.drum_choking, 14, 3, 1.5),
    "choking rate, 8x2, sd 1.5": (syn.drum_choking, 8, 2, 1.5),
    "shift, 14x2, sd 0.1": (syn.shifted(0.8), 14, 2, 0.1),
    "shift + wiggle, 14x2, sd 0.1": (syn.shifted(0.8, 0.3), 14, 2, 0.1),
    "shift + wiggle, 8x2, sd 0.1": (syn.shifted(0.8, 0.3), 8, 2, 0.1),
    "independent, 14x2, sd 0.1": (syn.independent, 14, 2, 0.1),
}


def one(truth, designs: int, replicates: int, noise: float, dataset: int, points: int,
        calibration: str) -> dict:
    """Coverage, Q² and interval scale of one fit."""
    runs = syn.make_runs(truth, designs, replicates, noise, seed=dataset)
    test = syn.truth_grid(truth, points, seed=10_000 + dataset)
    model = GPSurrogate(inputs=syn.DRUM_INPUTS, categorical={"loading_mode": syn.DRUM_MODES},
                        outputs=["y"], seed=dataset, interval_calibration=calibration)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(runs)
    p = model.predict(test)
    err = np.abs(test["y"].to_numpy() - p["y_mean"].to_numpy())
    return {"coverage": float(np.mean(err <= Z95 * p["y_std"].to_numpy())),
            "q2": q2(test["y"].to_numpy(), p["y_mean"].to_numpy()),
            "scale": float(model.interval_scale_["y"])}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--datasets", type=int, default=10)
    ap.add_argument("--points", type=int, default=400)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--png", type=Path)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    results: dict[str, dict[str, list[dict]]] = {}
    for name, (truth, d, r, sd) in SCENARIOS.items():
        results[name] = {c: [one(truth, d, r, sd, k, args.points, c) for k in range(args.datasets)]
                         for c in INTERVAL_CALIBRATIONS}
    print(f"{'scenario':32s} {'calibration':12s} {'coverage':>8s} {'p10':>6s} {'scale':>6s} {'Q2':>6s}")
    summary = {}
    for name, by_cal in results.items():
        for cal, rows in by_cal.items():
            cov = np.array([x["coverage"] for x in rows])
            s = {"coverage_mean": float(cov.mean()), "coverage_p10": float(np.percentile(cov, 10)),
                 "scale_median": float(np.median([x["scale"] for x in rows])),
                 "q2_mean": float(np.mean([x["q2"] for x in rows]))}
            summary[f"{name} | {cal}"] = s
            print(f"{name:32s} {cal:12s} {s['coverage_mean']:8.3f} {s['coverage_p10']:6.3f} "
                  f"{s['scale_median']:6.2f} {s['q2_mean']:6.3f}")
    wall = time.perf_counter() - t0
    print(f"{wall:.0f} s")
    if args.json:
        args.json.write_text(json.dumps({"datasets": args.datasets, "points": args.points, "wall_s": wall,
                                         "summary": summary, "runs": results}, indent=1))
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        names = list(results)
        fig, ax = plt.subplots(figsize=(8, 0.55 * len(names) + 1.5))
        for j, cal in enumerate(INTERVAL_CALIBRATIONS):
            for i, name in enumerate(names):
                cov = [x["coverage"] for x in results[name][cal]]
                y = i + (j - (len(INTERVAL_CALIBRATIONS) - 1) / 2) * 0.25
                ax.plot(cov, np.full(len(cov), y), "o", ms=4, alpha=0.6, color=f"C{j}",
                        label=cal if i == 0 else None)
                ax.plot([np.mean(cov)], [y], "|", ms=14, mew=2.5, color=f"C{j}")
        ax.axvspan(0.90, 0.98, color="0.9", zorder=0, label="target 90–98 %")
        ax.axvline(0.95, color="0.5", lw=0.8)
        ax.set_yticks(range(len(names)), names)
        ax.set_xlabel("coverage of the held-out truth by the 95 % interval of the mean")
        ax.set_title(f"GPSurrogate interval coverage, {args.datasets} datasets per scenario "
                     f"(dots: datasets, bars: mean)", fontsize=9)
        ax.legend(loc="lower left", fontsize=8)
        fig.tight_layout()
        fig.savefig(args.png, dpi=120)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
