"""Plots (PNG) and ``report.md`` of a study results directory.

Plots use matplotlib's object API (no pyplot state, no backend switch):

- ``plots/slice_<input>.png`` - each surrogate output against one continuous input, per
  group (loading mode), other inputs at that group's recommendation: mean and 95 % band
  of the surrogate, the DEM runs (design of experiments, confirmations) and the confirmed
  recommendation;
- ``plots/pareto.png`` - the Pareto set of the two Pareto objectives per group, with runs;
- ``plots/convergence.png`` - the recommendation and its predicted / confirmed objective
  over the confirmation rounds.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from studies.config import StudyConfig, load_config
from studies.results import SURROGATE_DIR, load_surrogate, read_state

__all__ = ["write_plots", "write_report", "regenerate", "markdown_table"]

Z95 = 1.959963984540054
# a DEM run counts as on a slice when each other continuous input lies within this fraction
# of its range of the slice's value (the group's recommendation)
SLICE_HALF_WIDTH = 0.15
# axis labels with units for the shearer's names; any other name is shown as it is
AXIS_LABELS = {
    "barrel_ratio": "barrel ratio Dg/Dy [-]",
    "helical_angle": "helical angle α [deg]",
    "loading_rate": "loading rate [%]",
    "loading_rate_mass": "loading rate by mass [%]",
    "loading_rate_cumulative": "cumulative loading rate [%]",
    "axial_velocity": "axial velocity [m/s]",
    "filling_rate": "filling rate [%]",
    "drum_torque": "drum torque [N m]",
    "haulage_speed": "haulage speed [m/min]",
    "rotation_speed": "rotation speed [rpm]",
}


def axis_label(name: str) -> str:
    """``name`` with its unit where the shearer's vocabulary knows it."""
    return AXIS_LABELS.get(name, name)


def near_slice(runs: pd.DataFrame, at: dict[str, float], x: str,
               ranges: dict[str, tuple[float, float]]) -> np.ndarray:
    """Mask of ``runs`` whose other continuous inputs lie within ``SLICE_HALF_WIDTH`` of
    their range of ``at`` (the slice through ``at`` along ``x``)."""
    mask = np.ones(len(runs), dtype=bool)
    for k, (lo, hi) in ranges.items():
        if k != x and k in runs:
            mask &= np.abs(runs[k].to_numpy(float) - at[k]) <= SLICE_HALF_WIDTH * (hi - lo)
    return mask


COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]


def _group_rows(df: pd.DataFrame, label: str) -> pd.DataFrame:
    if df is None or not len(df) or "group" not in df:
        return pd.DataFrame()
    return df[df["group"] == label]


def _rec_design(cfg: StudyConfig, recs: pd.DataFrame, label: str) -> dict[str, float]:
    mid = {k: (lo + hi) / 2 for k, (lo, hi) in cfg.design.continuous.items()}
    r = _group_rows(recs, label)
    if len(r):
        for k in mid:
            if k in r and pd.notna(r[k].iloc[0]):
                mid[k] = float(r[k].iloc[0])
    return mid


def write_plots(out: Path, cfg: StudyConfig, runs: pd.DataFrame, model: Any,
                recs: pd.DataFrame, hist: pd.DataFrame, pareto: pd.DataFrame) -> list[Path]:
    """Write every plot of the study; returns the paths written."""
    from optimise.search import group_label

    pdir = Path(out) / "plots"
    pdir.mkdir(parents=True, exist_ok=True)
    written = []
    ok = runs[runs["status"] == "ok"] if len(runs) else runs
    if cfg.fidelities and len(ok) and "preset" in ok:
        ok = ok[ok["preset"] == cfg.dem.preset]  # the curves are at the answering preset
    groups = cfg.design.groups
    outputs = list(cfg.surrogate.outputs)

    # slices
    for x in cfg.design.continuous:
        lo, hi = cfg.design.continuous[x]
        fig = Figure(figsize=(7.0, 2.8 * len(outputs)), layout="constrained")
        axes = fig.subplots(len(outputs), 1, squeeze=False)[:, 0]
        grid = np.linspace(lo, hi, 121)
        for gi, group in enumerate(groups):
            label = group_label(group)
            colour = COLOURS[gi % len(COLOURS)]
            at = _rec_design(cfg, recs, label)
            df = pd.DataFrame({**{k: v for k, v in at.items() if k != x}, x: grid, **group})
            pred = model.predict(df[list(cfg.design.continuous) + list(cfg.design.categorical)]) \
                if model is not None else None
            g_runs = _group_rows(ok, label)
            rec = _group_rows(recs, label)
            for ax, o in zip(axes, outputs):
                if pred is not None:
                    m, s = pred[f"{o}_mean"].to_numpy(), pred[f"{o}_std"].to_numpy()
                    ax.plot(grid, m, color=colour, label=f"{label}: surrogate")
                    ax.fill_between(grid, m - Z95 * s, m + Z95 * s, color=colour, alpha=0.2,
                                    lw=0, label=f"{label}: 95 % band")
                if len(g_runs):
                    near = near_slice(g_runs, at, x, cfg.design.continuous)
                    on, off = g_runs[near], g_runs[~near]
                    doe = on[on["stage"] == "doe"]
                    conf = on[on["stage"] == "confirm"]
                    ax.plot(doe[x], doe[o], "o", ms=4, color=colour, mfc="none",
                            label=f"{label}: DEM (design)")
                    ax.plot(conf[x], conf[o], "^", ms=5, color=colour,
                            label=f"{label}: DEM (confirmation)")
                    if len(off):
                        ax.plot(off[x], off[o], ".", ms=3, color=colour, alpha=0.25,
                                label=f"{label}: DEM off the slice")
                if len(rec) and x in rec and pd.notna(rec[x].iloc[0]):
                    cm = rec.get(f"{o}_confirmed_mean", pd.Series([np.nan])).iloc[0]
                    cs = rec.get(f"{o}_confirmed_std", pd.Series([np.nan])).iloc[0]
                    if pd.notna(cm):
                        ax.errorbar([rec[x].iloc[0]], [cm], yerr=[0 if pd.isna(cs) else cs],
                                    fmt="*", ms=12, color=colour, mec="k",
                                    label=f"{label}: recommendation (confirmed)")
                ax.set_ylabel(axis_label(o))
        axes[-1].set_xlabel(axis_label(x))
        others = [k for k in cfg.design.continuous if k != x]
        note = (f"\n{', '.join(others)} at each group's recommendation;\nmarked: DEM runs within "
                f"{SLICE_HALF_WIDTH:.0%} of the range of it, faint: the rest") if others else ""
        if cfg.fidelities:
            note += f"\nat preset {cfg.dem.preset} (surrogate and runs; the cheaper levels' runs are not drawn)"
        axes[0].set_title(f"{cfg.study.name}: outputs vs {x}{note}", fontsize=9)
        axes[0].legend(fontsize=7, ncol=2)
        path = pdir / f"slice_{x}.png"
        fig.savefig(path, dpi=110)
        written.append(path)

    # Pareto set
    if pareto is not None and len(pareto):
        o1, o2 = cfg.optimise.pareto.objectives[:2]
        fig = Figure(figsize=(6.5, 4.5), layout="constrained")
        ax = fig.subplots()
        for gi, group in enumerate(groups):
            label = group_label(group)
            colour = COLOURS[gi % len(COLOURS)]
            p = _group_rows(pareto, label).sort_values(f"{o1}_mean")
            ax.plot(p[f"{o1}_mean"], p[f"{o2}_mean"], "-o", ms=3, color=colour,
                    label=f"{label}: Pareto set (surrogate)")
            g_runs = _group_rows(ok, label)
            if len(g_runs):
                ax.plot(g_runs[o1], g_runs[o2], ".", color=colour, alpha=0.4,
                        label=f"{label}: DEM runs")
        ax.set_xlabel(f"{axis_label(o1)} (predicted mean)")
        ax.set_ylabel(f"{axis_label(o2)} (predicted mean)")
        ax.set_title(f"{cfg.study.name}: Pareto set", fontsize=9)
        ax.legend(fontsize=7)
        path = pdir / "pareto.png"
        fig.savefig(path, dpi=110)
        written.append(path)

    # convergence
    if hist is not None and len(hist):
        h = hist[hist["rank"] == 0]
        fig = Figure(figsize=(7.0, 6.0), layout="constrained")
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        for gi, group in enumerate(groups):
            label = group_label(group)
            colour = COLOURS[gi % len(COLOURS)]
            g = h[h["group"] == label]
            for k, ls in zip(cfg.design.continuous, ["-", "--", ":", "-."]):
                lo, hi = cfg.design.continuous[k]
                ax1.plot(g["iteration"], (g[k] - lo) / (hi - lo), ls, marker="o", color=colour,
                         label=f"{label}: {k}")
            ax2.errorbar(g["iteration"] - 0.05, g["predicted_mean"], yerr=Z95 * g["predicted_std"],
                         fmt="o", color=colour, mfc="none", capsize=3, label=f"{label}: predicted")
            if "confirmed_mean" in g:
                ax2.errorbar(g["iteration"] + 0.05, g["confirmed_mean"],
                             yerr=g["confirmed_std"].fillna(0), fmt="s", color=colour, capsize=3,
                             label=f"{label}: confirmed (DEM)")
        ax1.set_ylabel("recommended design\n(fraction of range)")
        ax1.set_ylim(-0.05, 1.05)
        ax1.legend(fontsize=7, ncol=2)
        ax2.set_ylabel(axis_label(cfg.optimise.objective))
        ax2.set_xlabel("confirmation round")
        ax2.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax2.legend(fontsize=7, ncol=2)
        ax1.set_title(f"{cfg.study.name}: convergence of the recommendation", fontsize=9)
        path = pdir / "convergence.png"
        fig.savefig(path, dpi=110)
        written.append(path)

    # parity of the surrogate's cross-validation, if it offers one
    if model is not None and hasattr(model, "plot_parity"):
        try:
            fig = model.plot_parity()
            path = pdir / "parity.png"
            fig.savefig(path, dpi=110)
            written.append(path)
        except Exception:  # the surrogate's own plot is optional here
            pass
    return written


def _fmt(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        if math.isnan(v):
            return "–"
        return f"{v:.4g}"
    return str(v)


def markdown_table(df: pd.DataFrame, columns: list[str] | None = None) -> str:
    """A GitHub-flavoured markdown table (no extra dependency)."""
    if df is None or not len(df):
        return "_(none)_\n"
    cols = [c for c in (columns or list(df.columns)) if c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in df[cols].iterrows():
        lines.append("| " + " | ".join(_fmt(row[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"


def _scale_lines(cfg: StudyConfig, runs: pd.DataFrame) -> list[str]:
    """What the DEM preset's answers hold for, and how many runs measured a steady cut."""
    from dem.shearer.config import PRESET_SCOPE

    lines = []
    scope = PRESET_SCOPE.get(cfg.dem.preset)
    if scope:
        lines.append(f"> **Scale**: preset `{cfg.dem.preset}` — {scope}.")
    if len(runs) and "steady" in runs:
        ok = runs[runs["status"] == "ok"] if "status" in runs else runs
        n_steady = int(ok["steady"].astype(str).str.lower().isin(["true", "1", "1.0"]).sum())
        lines.append(f"> **Steady cut**: {n_steady} of {len(ok)} finished runs passed the steadiness test "
                     "(`steady` in `runs.csv`; the loading rate of a run that did not is its fate-based rate "
                     "over the window all the same, with a wider interval).")
    if cfg.dem.evaluator == "dem:shearer" and _pushing_without_cowl(cfg):
        lines.append("> **Pushing mode without a cowl**: in this model most of the coal a pushing drum cuts leaves "
                     "its back bottom into the cut track (3–11 % loaded at every preset); behind a cowl "
                     "(`cowl.enabled = true` in `[dem] overrides`) it loads 40–60 % (`docs/shearer.md`). "
                     "Set it to match the machine the drum is for.")
    return lines + [""] if lines else []


def _pushing_without_cowl(cfg: StudyConfig) -> bool:
    """Whether a group of the study runs pushing mode without a cowl, as the scenario resolves its
    preset, overrides (dotted or nested), fixed inputs and group values."""
    from dem.shearer.run import scenario_config

    for group in cfg.design.groups:
        scene, _, _ = scenario_config({"preset": cfg.dem.preset, **cfg.dem.overrides, **cfg.design.fixed, **group})
        if scene.loading_mode == "pushing" and not scene.cowl.enabled:
            return True
    return False


def _doe_points_text(cfg: StudyConfig) -> str:
    if not cfg.fidelities:
        return f"{cfg.doe_points_per_group} points"
    return " + ".join(f"{f.doe_n} `{f.preset}`" for f in cfg.fidelities) + " points (nested)"


# the stages of a study's runs, in the order they happen (runs.csv `stage`)
_STAGE_NAMES = {"doe": "design", "infill": "infill", "confirm": "confirmation"}


def _fidelity_lines(cfg: StudyConfig, runs: pd.DataFrame, model: Any) -> list[str]:
    """The fidelity levels: runs, stated and measured cost, how the model relates them."""
    if not cfg.fidelities:
        return []
    corr = (getattr(model, "fidelity_correlation_", None) or {}).get(cfg.optimise.objective) or {}
    lines = ["", "### Fidelities", "",
             f"The surrogate fits every level at once (`fidelity = {{\"preset\": {cfg.presets}}}`) and "
             f"predicts at `{cfg.dem.preset}`, where every confirmation runs. Correlation: of each "
             f"level's predicted `{cfg.optimise.objective}` with `{cfg.dem.preset}`'s over the design "
             "space (1: the same trends up to scale and offset).", "",
             "| preset | runs | runs by stage | stated cost per run [core-s] | stated cost [core-s] | measured CPU time per run [core-s] | measured wall time per run [s] | correlation |",
             "|---|---|---|---|---|---|---|---|"]
    total = 0.0
    for f in cfg.fidelities:
        sub = runs[runs["preset"] == f.preset] if len(runs) and "preset" in runs else runs.iloc[0:0]
        wall, cpu = (float(sub[col].median()) if len(sub) and col in sub else float("nan")
                     for col in ("wall_time_s", "cpu_time_s"))
        c = corr.get(f.preset)
        total += len(sub) * f.cost
        stages = (sub["stage"].value_counts() if len(sub) and "stage" in sub else {})
        by_stage = ", ".join(f"{name} {int(stages[k])}" for k, name in _STAGE_NAMES.items() if k in stages) or "—"
        lines.append(f"| `{f.preset}` | {len(sub)} | {by_stage} | {f.cost:g} | {len(sub) * f.cost:g} | {cpu:.3g} | {wall:.3g} | "
                     f"{'—' if c is None else f'{c:.2f}'} |")
    budget = (f" of the {cfg.optimise.budget_core_s:g} budgeted" if cfg.optimise.budget_core_s else "")
    lines += ["", f"Stated cost of all runs: {total:g} core-seconds{budget}."]
    return lines


def _infill_lines(cfg: StudyConfig, runs: pd.DataFrame) -> list[str]:
    """The cost-aware infill runs: how many, at which level (the choices: ``infill.csv``)."""
    if cfg.optimise.infill <= 0:
        return []
    sub = runs[runs["stage"] == "infill"] if len(runs) and "stage" in runs else runs.iloc[0:0]
    per = (sub["preset"].value_counts().to_dict() if len(sub) and "preset" in sub else {})
    if cfg.fidelities:
        where = ", ".join(f"{per.get(p, 0)} at `{p}`" for p in cfg.presets)
        rule = "design and fidelity of the largest expected improvement per stated core-second"
    else:
        where, rule = f"all at `{cfg.dem.preset}`", "design of the largest expected improvement"
    return ["", "### Infill", "",
            f"{len(sub)} infill runs in up to {cfg.optimise.infill} rounds ({where}), each at the {rule} "
            "(Huang et al.'s augmented EI, `optimise.infill`); each choice and its terms are in `infill.csv`."]


def write_report(out: Path, cfg: StudyConfig, runs: pd.DataFrame, model: Any,
                 recs: pd.DataFrame, hist: pd.DataFrame, pareto: pd.DataFrame,
                 status: dict[str, str], manifest: dict[str, Any] | None = None) -> Path:
    """Write ``report.md`` tying the tables and plots together."""
    out = Path(out)
    o = cfg.optimise.objective
    n = len(runs)
    n_ok = int((runs["status"] == "ok").sum()) if n else 0
    n_doe = int((runs["stage"] == "doe").sum()) if n else 0
    lines = [f"# Study `{cfg.study.name}`", ""]
    if cfg.study.description:
        lines += [cfg.study.description, ""]
    if cfg.dem.evaluator.startswith("analytic:"):
        lines += [f"> **Analytic evaluator** (`{cfg.dem.evaluator}`): these numbers come from a "
                  "test function with a known optimum, not from the DEM.", ""]
    else:
        lines += _scale_lines(cfg, runs)
    cont = ", ".join(f"{k} ∈ [{lo:g}, {hi:g}]" for k, (lo, hi) in cfg.design.continuous.items())
    cat = ", ".join(f"{k} ∈ {v}" for k, v in cfg.design.categorical.items()) or "none"
    fixed = ", ".join(f"{k} = {v}" for k, v in cfg.design.fixed.items()) or "none"
    lines += [
        "## Set-up", "",
        f"- evaluator `{cfg.dem.evaluator}`, preset `{cfg.dem.preset}`, "
        f"overrides {json.dumps(cfg.dem.overrides) if cfg.dem.overrides else 'none'}",
        f"- design: {cont}; categorical: {cat}; fixed: {fixed}",
        f"- design of experiments: {cfg.doe.method}, {_doe_points_text(cfg)} per group "
        f"× {len(cfg.design.groups)} groups × {cfg.doe.replicates} replicate(s) = {cfg.doe_runs} runs",
        f"- objective: {cfg.optimise.direction} `{o}` (acquisition `{cfg.optimise.acquisition}`), "
        f"confirmation with {cfg.optimise.replicates} replicate(s); stable when the "
        f"recommendation moves < {cfg.optimise.tolerance:g} of each range and the confirmation "
        f"lies in the {100 * cfg.optimise.confidence:g} % predicted interval",
        f"- budget {cfg.optimise.budget} DEM runs"
        + (f" and {cfg.optimise.budget_core_s:g} stated core-seconds" if cfg.optimise.budget_core_s else "")
        + f", at most {cfg.optimise.max_iterations} rounds",
    ]
    lines += _fidelity_lines(cfg, runs, model)
    lines += _infill_lines(cfg, runs)
    if cfg.optimise.constraints:
        cons = "; ".join(f"{c.output} ∈ [{'' if c.min is None else c.min}, "
                         f"{'' if c.max is None else c.max}]" for c in cfg.optimise.constraints)
        lines.append(f"- constraints (predicted means): {cons}")
    lines += ["", "## Outcome", "",
              f"DEM runs: {n} ({n_doe} design of experiments, {n - n_doe} confirmations); "
              f"{n - n_ok} failed. See `runs.csv`.", ""]
    for label, st in status.items():
        lines.append(f"- **{label}**: {st}")
    lines += ["", "### Recommendations (`recommendations.csv`)", "",
              f"Predicted = the surrogate that proposed the design (mean ± latent std); "
              f"interval = {100 * cfg.optimise.confidence:g} % interval for the mean of the "
              f"confirmation runs; confirmed = DEM mean ± std over the replicates."
              + (f" converged_by: *stable* = the new recommendation moved < {cfg.optimise.tolerance:g} of "
                 f"each range; *indifferent* = the surrogate is {100 * cfg.optimise.confidence:g} % sure "
                 f"that moving gains less than {cfg.optimise.indifference:g} (`optimise.indifference`, "
                 f"`{o}` units): the response is flat there within that margin."
                 if cfg.optimise.indifference > 0 else ""), ""]
    cols = ["group", "status", "converged_by", *cfg.design.continuous, "iteration", "predicted_mean",
            "predicted_std", "interval_lo", "interval_hi", "confirmed_mean", "confirmed_std",
            "confirmed_n", "agreement"]
    lines.append(markdown_table(recs, cols))
    other = [x for x in cfg.surrogate.outputs if x != o]
    if other and len(recs):
        ocols = ["group"] + [f"{x}_{s}" for x in other for s in
                             ("predicted_mean", "predicted_std", "confirmed_mean", "confirmed_std")]
        lines += ["Other outputs at the recommendation:", "", markdown_table(recs, ocols)]
    lines += ["### Surrogate (`surrogate/`)", ""]
    val = getattr(model, "validation", None) if model is not None else None
    if isinstance(val, pd.DataFrame) and len(val):
        lines += ["Leave-one-design-out validation of the final model:", "",
                  markdown_table(val.reset_index())]
    scales = getattr(model, "interval_scale_", None) if model is not None else None
    if isinstance(scales, dict) and scales:
        lines += ["Interval calibration (the table above is of the fitted GP itself; its "
                  "predictions multiply the latent standard deviation by the factor of "
                  f"`interval_calibration = {getattr(model, 'interval_calibration_', getattr(model, 'interval_calibration', '?'))!r}`, "
                  "`docs/surrogate.md`): "
                  + ", ".join(f"{k} ×{v:.2f}" for k, v in scales.items()) + ".", ""]
    lines += ["![slices](plots/slice_" + next(iter(cfg.design.continuous)) + ".png)", ""]
    for x in list(cfg.design.continuous)[1:]:
        lines += [f"![slice {x}](plots/slice_{x}.png)", ""]
    lines += ["### Convergence (`iterations.csv`, `confirmations.csv`)", "",
              "![convergence](plots/convergence.png)", ""]
    h = hist[hist["rank"] == 0] if hist is not None and len(hist) else pd.DataFrame()
    hcols = ["iteration", "group", *cfg.design.continuous, "predicted_mean", "predicted_std",
             "moved", "confirmed_mean", "confirmed_std", "agree", "status"]
    lines.append(markdown_table(h, hcols))
    if pareto is not None and len(pareto):
        p1, p2 = cfg.optimise.pareto.objectives[:2]
        lines += ["### Pareto set (`pareto.csv`)", "",
                  f"{p1} vs {p2}, predicted means, per group ({len(pareto)} designs); "
                  "not confirmed by DEM runs.", "", "![pareto](plots/pareto.png)", ""]
    lines += ["## Reproduce", "", "```", f"drumopt study run {out}/study.toml --out {out}",
              "```", "", "Runs are cached by the hash of their resolved config and the code "
              "version, so rerunning into the same directory runs nothing new; "
              "`drumopt study resume` continues an interrupted study."]
    if manifest:
        lines += ["", "## Manifest", "",
                  f"- config hash `{manifest.get('config_hash', '')[:16]}`, results hash "
                  f"`{manifest.get('results_hash', '')[:16]}`",
                  f"- seeds: {json.dumps({k: v for k, v in manifest.get('seeds', {}).items() if k != 'runs'})}",
                  f"- versions: {', '.join(f'{k} {v}' for k, v in manifest.get('versions', {}).items())}",
                  f"- host: {manifest.get('host', {}).get('name')} "
                  f"({manifest.get('host', {}).get('cpus')} CPUs), "
                  f"git {manifest.get('git', {}).get('commit', 'unknown')[:12]}"
                  f"{' (dirty)' if manifest.get('git', {}).get('dirty') else ''}"]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _read_csv(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path)
    except (FileNotFoundError, pd.errors.EmptyDataError):
        return pd.DataFrame()


def regenerate(out: str | Path) -> Path:
    """Rebuild the plots and ``report.md`` of a results directory from its files."""
    out = Path(out)
    cfg = load_config(out / "study.toml")
    runs = _read_csv(out / "runs.csv")
    if not len(runs):
        raise FileNotFoundError(f"{out}: no runs.csv with runs yet")
    recs = _read_csv(out / "recommendations.csv")
    hist = _read_csv(out / "iterations.csv")
    pareto = _read_csv(out / "pareto.csv")
    model = load_surrogate(out / SURROGATE_DIR) if (out / SURROGATE_DIR).exists() else None
    manifest = json.loads((out / "manifest.json").read_text()) if (out / "manifest.json").exists() else None
    status = read_state(out).get("groups", {})
    write_plots(out, cfg, runs, model, recs, hist, pareto)
    return write_report(out, cfg, runs, model, recs, hist, pareto, status, manifest)
