"""The full-scale barrel-ratio sweep against Dg/Dy, per loading mode (issue #16 items 4 and 6).

Reads the ``runs.csv`` of a `paper` sweep (`studies/paper_sweep.toml`, finished or still
running: the rows there so far) and, optionally, of the same sweep at a smaller preset, and
draws the loading rate (with each run's 95 % interval) and the axial velocity against the
barrel ratio; prints a markdown table of the runs and, where both presets have runs at the
same barrel ratios, the rank correlation (Spearman) of the smaller preset's trend with
`paper`'s per mode.

    python docs/make_paper_sweep.py results/paper_sweep/runs.csv [--other results/smoke_sweep/runs.csv]
        [--out docs/paper_sweep.png]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

MODES = ("ejection", "pushing")


def _ok(path: Path) -> pd.DataFrame:
    df = pd.read_csv(path)
    return df[df["status"] == "ok"].copy()


def _table(df: pd.DataFrame, preset: str) -> list[str]:
    lines = []
    for _, r in df.sort_values(["loading_mode", "barrel_ratio"]).iterrows():
        lo, hi = r.get("loading_rate_interval.0", np.nan), r.get("loading_rate_interval.1", np.nan)
        lines.append(f"| `{preset}` | {r['loading_mode']} | {r['barrel_ratio']:.3f} | {r['loading_rate']:.1f} "
                     f"[{lo:.1f}, {hi:.1f}] | {bool(r['steady'])} | {r['axial_velocity']:.3f} | "
                     f"{r['wall_time_s']:.0f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paper", type=Path)
    ap.add_argument("--other", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("docs/paper_sweep.png"))
    args = ap.parse_args()
    paper = _ok(args.paper)
    other = _ok(args.other) if args.other else None
    other_name = str(other["preset"].iloc[0]) if other is not None and "preset" in other and len(other) else "other"
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for i, mode in enumerate(MODES):
        colour = f"C{i}"
        p = paper[paper["loading_mode"] == mode].sort_values("barrel_ratio")
        if len(p):
            err = np.vstack([p["loading_rate"] - p["loading_rate_interval.0"],
                             p["loading_rate_interval.1"] - p["loading_rate"]])
            axes[0].errorbar(p["barrel_ratio"], p["loading_rate"], yerr=err, fmt="o-", color=colour,
                             capsize=3, label=f"{mode}, paper")
            axes[1].plot(p["barrel_ratio"], p["axial_velocity"], "o-", color=colour, label=f"{mode}, paper")
        if other is not None:
            o = other[other["loading_mode"] == mode].sort_values("barrel_ratio")
            if len(o):
                oerr = np.vstack([o["loading_rate"] - o["loading_rate_interval.0"],
                                  o["loading_rate_interval.1"] - o["loading_rate"]])
                axes[0].errorbar(o["barrel_ratio"] + 0.008, o["loading_rate"], yerr=oerr, fmt="s--",
                                 color=colour, mfc="none", capsize=3, label=f"{mode}, {other_name}")
                axes[1].plot(o["barrel_ratio"], o["axial_velocity"], "s--", color=colour, mfc="none",
                             label=f"{mode}, {other_name}")
    axes[0].set_ylabel("loading rate [%] (95 % interval of each run)")
    axes[1].set_ylabel("axial velocity in the blade envelope [m/s]")
    for ax in axes:
        ax.set_xlabel("barrel ratio Dg/Dy [-]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Barrel-ratio sweep, helical angle 15°, one seed per point", fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}\n")
    print("| preset | mode | Dg/Dy | loading rate [95 %] | steady | axial velocity [m/s] | wall time [s] |")
    print("|---|---|---|---|---|---|---|")
    print("\n".join(_table(paper, "paper") + (_table(other, other_name) if other is not None else [])))
    if other is not None:
        print(f"\n| mode | common Dg/Dy | Spearman ρ, {other_name} vs paper (loading rate) | (axial velocity) |")
        print("|---|---|---|---|")
        for mode in MODES:
            p = paper[paper["loading_mode"] == mode].assign(key=lambda d: d["barrel_ratio"].round(3))
            o = other[other["loading_mode"] == mode].assign(key=lambda d: d["barrel_ratio"].round(3))
            both = p.merge(o, on="key", suffixes=("_p", "_o"))
            if len(both) >= 3:
                r_lr = spearmanr(both["loading_rate_p"], both["loading_rate_o"]).statistic
                r_av = spearmanr(both["axial_velocity_p"], both["axial_velocity_o"]).statistic
                print(f"| {mode} | {', '.join(f'{k:.3f}' for k in both['key'])} | {r_lr:.2f} | {r_av:.2f} |")
            else:
                print(f"| {mode} | {len(both)} in common | — | — |")


if __name__ == "__main__":
    main()
