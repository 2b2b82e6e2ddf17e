"""Plots of a fitted surrogate: 1-D slices with bands, and leave-one-out parity.

Figures are made by pyplot (so a notebook's inline backend is loaded and knows how to show
them) and closed at once: pyplot keeps no reference, the returned figure displays exactly once
as a cell's value, and ``fig.savefig`` works as usual.
"""
from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .validation import Z95


def _outputs(model, outputs) -> list[str]:
    if outputs is None:
        return list(model.outputs_)
    outputs = [outputs] if isinstance(outputs, str) else list(outputs)
    for o in outputs:
        if o not in model.outputs_:
            raise ValueError(f"output {o!r} is not modelled; outputs are {model.outputs_}")
    return outputs


def _grid(n: int, width: float = 4.2, height: float = 3.4) -> tuple[Figure, list]:
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(width * cols, height * rows), layout="constrained")
    plt.close(fig)
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(n)]
    return fig, axes


def plot_slice(
    model,
    input: str,
    fixed: Mapping | None = None,
    *,
    outputs: str | Sequence[str] | None = None,
    n_points: int = 101,
    show_pred: bool = True,
    data_window: float = 0.15,
) -> Figure:
    """Each output against continuous ``input``, one curve per mode, with 95 % bands.

    Other continuous inputs take ``fixed`` values or their mid-range; categoricals other than
    the first take ``fixed`` or their first level; fixing the first categorical shows that level
    only. Shaded: 95 % band of the latent mean (``_std``); dashed, with ``show_pred``: 95 % band
    of one new run (``_pred_std``). Training runs whose other continuous inputs lie within
    ``data_window`` (fraction of each range) of the slice are drawn solid, others faint (with
    several fidelities, only runs of the highest level, at which the curves are, are solid).
    """
    if input not in model.bounds_:
        raise ValueError(f"input must be a continuous input, one of {list(model.bounds_)}, got {input!r}")
    fixed = dict(fixed or {})
    unknown = [k for k in fixed if k not in model.bounds_ and k not in model.categories_]
    if unknown:
        raise ValueError(
            f"fixed: {unknown[0]!r} is not an input; inputs are {list(model.bounds_) + list(model.categories_)}"
        )
    if input in fixed:
        raise ValueError(f"fixed: {input!r} is the sliced input and cannot also be fixed")
    base = {n: fixed.get(n, (lo + hi) / 2) for n, (lo, hi) in model.bounds_.items() if n != input}
    cats = list(model.categories_)
    for n in cats[1:]:
        base[n] = fixed.get(n, model.categories_[n][0])
    if cats:
        first = cats[0]
        modes = [fixed[first]] if first in fixed else list(model.categories_[first])
    else:
        first, modes = None, [None]
    lo, hi = model.bounds_[input]
    x = np.linspace(lo, hi, n_points)
    outs = _outputs(model, outputs)
    fig, axes = _grid(len(outs))
    data = model.training_data_
    near = np.ones(len(data), dtype=bool)
    for n, v in base.items():
        if n in model.bounds_:
            a, b = model.bounds_[n]
            near = near & (np.abs(data[n].to_numpy(dtype=float) - float(v)) <= data_window * (b - a))
        else:
            near = near & (data[n] == v).to_numpy()
    fidelity = getattr(model, "fidelity_", None)
    if fidelity and fidelity[0] in data.columns:  # the curves are at the highest level
        near = near & (data[fidelity[0]] == fidelity[1][-1]).to_numpy()
    for ax, out in zip(axes, outs):
        for i, mode in enumerate(modes):
            frame = pd.DataFrame({input: x, **{k: [v] * n_points for k, v in base.items()}})
            if first is not None:
                frame[first] = mode
            p = model.predict(frame, out_of_bounds="ignore")
            m, s, ps = (p[f"{out}_{k}"].to_numpy() for k in ("mean", "std", "pred_std"))
            color = f"C{i}"
            label = str(mode) if mode is not None else out
            ax.plot(x, m, color=color, label=label)
            ax.fill_between(x, m - Z95 * s, m + Z95 * s, color=color, alpha=0.25, lw=0)
            if show_pred:
                ax.plot(x, m - Z95 * ps, color=color, ls="--", lw=0.8)
                ax.plot(x, m + Z95 * ps, color=color, ls="--", lw=0.8)
            sel = data[out].notna().to_numpy()
            if first is not None:
                sel = sel & (data[first] == mode).to_numpy()
            ax.scatter(data.loc[sel & near, input], data.loc[sel & near, out], color=color, s=18,
                       edgecolor="k", lw=0.4, zorder=3)
            ax.scatter(data.loc[sel & ~near, input], data.loc[sel & ~near, out], color=color, s=10,
                       alpha=0.2, zorder=2)
        ax.set_xlabel(input)
        ax.set_ylabel(out)
        ax.set_title(out, fontsize=10)
        if first is not None:
            ax.legend(title=first, fontsize=8, title_fontsize=8)
    where = ", ".join(f"{k}={v:g}" if isinstance(v, numbers.Real) else f"{k}={v}" for k, v in base.items())
    fig.suptitle(
        f"slice along {input}" + (f" at {where}" if where else "")
        + " — shaded: 95 % latent mean" + (", dashed: 95 % one run" if show_pred else "")
        + (f"; points: runs within {data_window:.0%} of the slice (faint: others)" if base else ""),
        fontsize=9,
    )
    return fig


def plot_parity(model, *, outputs: str | Sequence[str] | None = None) -> Figure:
    """Leave-one-design-out prediction against observation per run, with 95 % predictive bars."""
    outs = _outputs(model, outputs)
    fig, axes = _grid(len(outs), 3.8, 3.6)
    cats = list(model.categories_)
    for ax, out in zip(axes, outs):
        part = model.loo_[model.loo_["output"] == out]
        groups = part.groupby(cats[0], sort=False) if cats else [(None, part)]
        for i, (mode, sub) in enumerate(groups):
            ax.errorbar(sub["y"], sub["loo_mean"], yerr=Z95 * sub["loo_pred_std"], fmt="o", ms=3.5,
                        color=f"C{i}", ecolor=f"C{i}", elinewidth=0.8, alpha=0.85,
                        label=str(mode) if mode is not None else None)
        lo = float(min(part["y"].min(), (part["loo_mean"] - Z95 * part["loo_pred_std"]).min()))
        hi = float(max(part["y"].max(), (part["loo_mean"] + Z95 * part["loo_pred_std"]).max()))
        ax.plot([lo, hi], [lo, hi], color="0.4", lw=0.8, ls=":")
        v = model.validation_.loc[(out, "all")]
        ax.set_title(f"{out}: Q²={v['q2']:.3f}, 95 % cover {v['coverage_95']:.0%}", fontsize=10)
        ax.set_xlabel(f"observed {out}")
        ax.set_ylabel("leave-one-design-out prediction")
        if cats:
            ax.legend(title=cats[0], fontsize=8, title_fontsize=8)
    return fig
