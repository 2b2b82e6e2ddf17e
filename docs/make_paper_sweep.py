"""The full-scale barrel-ratio sweep against Dg/Dy, per loading mode (issue #16 items 4 and 6).

Reads the ``runs.csv`` of a `paper` sweep (`studies/paper_sweep.toml`, finished or still
running: the rows there so far) and, optionally, of the same sweep at a smaller preset, and
draws the loading rate (each run with its 95 % interval, and the mean over seeds at each
point) and the axial velocity against the barrel ratio; prints markdown tables of every run
(finished or not, with its crushed mass and run time: issue #19 item 5), of each point's mean
and seed-to-seed spread, and, where both presets have runs at the same barrel ratios, the rank
correlation (Spearman) of the smaller preset's trend (point means) with `paper`'s per mode.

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
from scipy.stats import pearsonr, spearmanr  # noqa: E402

MODES = ("ejection", "pushing")


def _runs(path: Path) -> pd.DataFrame:
    return pd.read_csv(path)


def _ok(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"] == "ok"].copy()


def _num(r: pd.Series, key: str) -> float:
    v = r.get(key, np.nan)
    return float(v) if pd.notna(v) else np.nan


def _run_table(df: pd.DataFrame, preset: str) -> list[str]:
    """One row per run, finished or not."""
    lines = []
    for _, r in df.sort_values(["loading_mode", "barrel_ratio", "seed"]).iterrows():
        done = r["status"] == "ok"
        lo, hi = _num(r, "loading_rate_interval.0"), _num(r, "loading_rate_interval.1")
        crushed, exc = _num(r, "crushed_mass"), _num(r, "excavated_mass")
        share = f"{100 * crushed / exc:.2f} % of {exc:.0f} kg" if done and exc > 0 else "—"
        events = r.get("crush_events.n", np.nan)
        lines.append(
            f"| `{preset}` | {r['loading_mode']} | {r['barrel_ratio']:.3f} | {int(r['seed'])} | "
            f"{'finished' if done else r['status']} | "
            + (f"{r['loading_rate']:.1f} [{lo:.1f}, {hi:.1f}] | {bool(r['steady'])} | {r['axial_velocity']:.3f} | "
               f"{int(events) if pd.notna(events) else '—'} ({crushed:.2f} kg, {share}) | {int(_num(r, 'steps')):,} | "
               if done else "— | — | — | — | — | ")
            + f"{_num(r, 'wall_time_s'):.0f} |")
    return lines


def _points(df: pd.DataFrame) -> pd.DataFrame:
    """Each (mode, barrel ratio) point of the finished runs: mean, seed-to-seed standard
    deviation and number of seeds of the loading rate and axial velocity."""
    ok = _ok(df).assign(key=lambda d: d["barrel_ratio"].round(3))
    g = ok.groupby(["loading_mode", "key"])
    return pd.DataFrame({"loading_rate": g["loading_rate"].mean(), "loading_rate_sd": g["loading_rate"].std(),
                         "axial_velocity": g["axial_velocity"].mean(), "axial_velocity_sd": g["axial_velocity"].std(),
                         "n": g["loading_rate"].size(), "wall_time_s": g["wall_time_s"].mean()}).reset_index()


def _point_table(pts: pd.DataFrame, preset: str) -> list[str]:
    def sd(v, digits=2):
        return f"{v:.{digits}f}" if pd.notna(v) else "—"

    return [f"| `{preset}` | {r['loading_mode']} | {r['key']:.3f} | {int(r['n'])} | {r['loading_rate']:.1f} | "
            f"{sd(r['loading_rate_sd'])} | {r['axial_velocity']:.3f} | {sd(r['axial_velocity_sd'], 4)} | "
            f"{r['wall_time_s']:.0f} |" for _, r in pts.iterrows()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paper", type=Path)
    ap.add_argument("--other", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("docs/paper_sweep.png"))
    args = ap.parse_args()
    paper_all = _runs(args.paper)
    other_all = _runs(args.other) if args.other else None
    paper = _ok(paper_all)
    other = _ok(other_all) if other_all is not None else None
    other_name = str(other["preset"].iloc[0]) if other is not None and "preset" in other and len(other) else "other"
    pts_p = _points(paper_all)
    pts_o = _points(other_all) if other_all is not None else None
    seeds = int(pts_p["n"].max()) if len(pts_p) else 0
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for i, mode in enumerate(MODES):
        colour = f"C{i}"
        for df, pts, name, mark, dx in ((paper, pts_p, "paper", "o", 0.0), (other, pts_o, other_name, "s", 0.008)):
            if df is None:
                continue
            p = df[df["loading_mode"] == mode].sort_values("barrel_ratio")
            if not len(p):
                continue
            err = np.vstack([p["loading_rate"] - p["loading_rate_interval.0"],
                             p["loading_rate_interval.1"] - p["loading_rate"]])
            axes[0].errorbar(p["barrel_ratio"] + dx, p["loading_rate"], yerr=err, fmt=mark, color=colour,
                             mfc="none" if name != "paper" else colour, ms=4, alpha=0.6, capsize=2)
            axes[1].plot(p["barrel_ratio"] + dx, p["axial_velocity"], mark, color=colour, ms=4, alpha=0.6,
                         mfc="none" if name != "paper" else colour)
            q = pts[pts["loading_mode"] == mode]
            style = "-" if name == "paper" else "--"
            axes[0].plot(q["key"] + dx, q["loading_rate"], style, color=colour, label=f"{mode}, {name} (mean)")
            axes[1].plot(q["key"] + dx, q["axial_velocity"], style, color=colour, label=f"{mode}, {name} (mean)")
    axes[0].set_ylabel("loading rate [%] (95 % interval of each run)")
    axes[1].set_ylabel("axial velocity in the blade envelope [m/s]")
    for ax in axes:
        ax.set_xlabel("barrel ratio Dg/Dy [-]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Barrel-ratio sweep, helical angle 15°, up to {seeds} seed(s) per point", fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}\n")
    print("| preset | mode | Dg/Dy | seed | status | loading rate [95 %] | steady | axial velocity [m/s] | "
          "crush events (crushed mass, share of excavated) | steps | wall time [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(_run_table(paper_all, "paper") + (_run_table(other_all, other_name) if other_all is not None else [])))
    print("\n| preset | mode | Dg/Dy | seeds | loading rate, mean [%] | seed sd | axial velocity, mean [m/s] | seed sd | "
          "mean wall time [s] |")
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(_point_table(pts_p, "paper") + (_point_table(pts_o, other_name) if pts_o is not None else [])))
    if pts_o is not None:
        # Spearman: does the order carry? Pearson: does the shape (a choke, say) carry? With
        # three or four points and a flat segment inside the noise, the ranks of the flat part
        # are noise and the Pearson r is the one to read.
        print(f"\n| mode | common Dg/Dy | {other_name} vs paper, loading rate: Spearman ρ / Pearson r | "
              "axial velocity: Spearman ρ / Pearson r |")
        print("|---|---|---|---|")
        for mode in MODES:
            p = pts_p[pts_p["loading_mode"] == mode]
            o = pts_o[pts_o["loading_mode"] == mode]
            both = p.merge(o, on="key", suffixes=("_p", "_o"))
            if len(both) >= 3:
                r = [f(both[f"{v}_p"], both[f"{v}_o"]).statistic for v in ("loading_rate", "axial_velocity")
                     for f in (spearmanr, pearsonr)]
                print(f"| {mode} | {', '.join(f'{k:.3f}' for k in both['key'])} | {r[0]:.2f} / {r[1]:.2f} | "
                      f"{r[2]:.2f} / {r[3]:.2f} |")
            else:
                print(f"| {mode} | {len(both)} in common | — | — |")


if __name__ == "__main__":
    main()
