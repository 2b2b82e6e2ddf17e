"""Cross-validation of a fitted GP: exact closed-form leave-one-group-out, and the metrics.

For a GP with *fixed* hyper-parameters (those fitted on all rows) the prediction of a held-out
block ``I`` from the other rows is exact in closed form (Rasmussen & Williams 2006, §5.4.2,
extended to blocks): with ``P = (K + σ²I)⁻¹`` and ``α = P y``,

    residual_I = (P_II)⁻¹ α_I,      predictive covariance_I = (P_II)⁻¹.

By default the block is a *design*: all replicate rows with the same input values are left out
together (leaving one replicate out while its siblings stay would test the noise, not the
interpolation). Hyper-parameters are not re-optimised per fold, so the figures are slightly
optimistic compared with k-fold refits.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats
from scipy.linalg import cho_solve
from scipy.optimize import brentq

Z95 = 1.959963984540054
"""Two-sided 95 % standard-normal quantile."""


def leave_group_out(L: np.ndarray, y: np.ndarray, groups: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Held-out mean and predictive (noisy) variance of each row of ``y``.

    ``L`` is the lower Cholesky factor of ``K + σ²I`` (sklearn's ``L_``), ``y`` the (normalised)
    training targets, ``groups`` the block id of each row.
    """
    n = y.size
    P = cho_solve((L, True), np.eye(n))
    alpha = P @ y
    mean = np.empty(n)
    var = np.empty(n)
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        inv = np.linalg.inv(P[np.ix_(idx, idx)])
        mean[idx] = y[idx] - inv @ alpha[idx]
        var[idx] = np.diag(inv)
    return mean, np.maximum(var, 1e-300)


MAX_INTERVAL_SCALE = 10.0
"""Largest factor an interval calibration applies to the latent standard deviation."""


def student_t_scale(n_designs: int, n_hyper: int, level: float = 0.95) -> float:
    """``t(ν) / z`` at the two-sided ``level``, ν = max(n_designs − n_hyper, 1): the factor on
    the latent standard deviation that turns the Gaussian interval into a Student-t one.

    A GP whose signal variance (and other hyper-parameters) is estimated from ``n_designs``
    distinct inputs predicts with a t distribution, not a normal one, when that estimate's
    uncertainty is kept (kriging with an estimated process variance; e.g. Santner, Williams &
    Notz, *The Design and Analysis of Computer Experiments*). The ν used here also spends one
    degree of freedom per fitted hyper-parameter.
    """
    q = 0.5 + level / 2
    return float(stats.t.ppf(q, max(n_designs - n_hyper, 1)) / stats.norm.ppf(q))


def consistency_scale(residual: np.ndarray, latent_var: np.ndarray, noise_var: np.ndarray) -> float:
    """Factor ``c >= 1`` on the latent standard deviation that makes held-out residuals consistent.

    ``residual`` are held-out designs' mean observations minus their predictions, ``latent_var``
    the predictions' latent variance and ``noise_var`` the noise variance of the mean of the
    design's replicates. ``c`` solves ``mean(r² / (c² a + b)) = 1`` (standardised residuals
    of unit variance); 1 if they already have at most unit variance (intervals are never
    narrowed), at most :data:`MAX_INTERVAL_SCALE`.
    """
    r2 = np.asarray(residual, float) ** 2
    a = np.asarray(latent_var, float)
    b = np.asarray(noise_var, float)

    def excess(c: float) -> float:
        return float(np.mean(r2 / (c * c * a + b + 1e-300))) - 1.0

    if excess(1.0) <= 0.0:
        return 1.0
    if excess(MAX_INTERVAL_SCALE) >= 0.0:
        return MAX_INTERVAL_SCALE
    return float(brentq(excess, 1.0, MAX_INTERVAL_SCALE, xtol=1e-6))


def q2(y: np.ndarray, pred: np.ndarray) -> float:
    """Q² = 1 − Σ(y − ŷ)² / Σ(y − ȳ)² (NaN for fewer than 2 rows or constant y)."""
    y = np.asarray(y, float)
    ss_tot = float(np.sum((y - y.mean()) ** 2)) if y.size else 0.0
    if y.size < 2 or ss_tot == 0.0:
        return float("nan")
    return 1.0 - float(np.sum((y - np.asarray(pred, float)) ** 2)) / ss_tot


def metrics(y: np.ndarray, mean: np.ndarray, std: np.ndarray) -> dict[str, float]:
    """Q², RMSE (output units), standardised-residual mean and spread, 95 % coverage."""
    z = (np.asarray(y) - mean) / std
    return {
        "n_runs": int(np.size(y)),
        "q2": q2(y, mean),
        "rmse": float(np.sqrt(np.mean((y - mean) ** 2))),
        "z_mean": float(np.mean(z)),
        "z_std": float(np.std(z, ddof=1)) if z.size > 1 else float("nan"),
        "coverage_95": float(np.mean(np.abs(z) <= Z95)),
    }


def validation_table(loo: pd.DataFrame, mode_columns: list[str]) -> pd.DataFrame:
    """Metrics per output, over all rows (``mode = "all"``) and per level of each categorical.

    ``loo`` has columns ``output``, ``y``, ``loo_mean``, ``loo_pred_std``, ``design`` and the
    categorical columns. With one categorical the ``mode`` label is the level, otherwise
    ``"name=level"``.
    """
    records = []
    for output, part in loo.groupby("output", sort=False):
        subsets = [("all", part)]
        for col in mode_columns:
            for level, sub in part.groupby(col, sort=False):
                label = str(level) if len(mode_columns) == 1 else f"{col}={level}"
                subsets.append((label, sub))
        for label, sub in subsets:
            m = metrics(sub["y"].to_numpy(), sub["loo_mean"].to_numpy(), sub["loo_pred_std"].to_numpy())
            records.append({"output": output, "mode": label, "n_designs": sub["design"].nunique(), **m})
    table = pd.DataFrame.from_records(records)
    cols = ["output", "mode", "n_runs", "n_designs", "q2", "rmse", "z_mean", "z_std", "coverage_95"]
    return table[cols].set_index(["output", "mode"])
