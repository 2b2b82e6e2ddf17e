"""Cost-aware infill: the next run's design *and fidelity*, by expected improvement per unit cost.

A multi-fidelity study can learn where the answering (most expensive) level's optimum lies
from runs at any level. Which run teaches the most per core-second is Huang, Allen, Notz and
Miller's *augmented expected improvement* (Struct. Multidisc. Optim. 32, 369–382, 2006):

    AEI(x, l) = EI_h(x) · α1(x, l) · α2(x, l) · α3(l)

- ``EI_h(x)``: the expected improvement of the answering level's latent mean over the
  *effective best* (the best of μ_h − σ_h over the group's observed designs, so a noisy lucky
  run is not the target), objective units;
- ``α1 = corr(Y_l(x), Y_h(x))``: the posterior correlation of level ``l``'s latent value with the
  answering level's at ``x`` (1 at the answering level): how much a run at ``l`` tells about
  ``h`` there;
- ``α2 = 1 − σ_ε,l / sqrt(s_l(x)² + σ_ε,l²)``: one run's noise ``σ_ε,l`` against the latent
  uncertainty ``s_l(x)`` at that level, so that a point the model already knows to within the
  noise is not run again;
- ``α3 = c_h / c_l``: the cost ratio (stated core-seconds per run).

So the value is in EI units per answering-level run's worth of core-seconds. With one fidelity
``α1 = α3 = 1`` and this is the noisy sequential EI of the same authors. Constraints (bounds on
predicted output means) multiply it by the probability that every bound holds at the answering
level. The search is a scrambled Sobol batch per level, the best candidates polished with a
bounded quasi-Newton step.

Like :mod:`optimise.confirm` this knows nothing of DEM or studies: the caller fits the model,
calls :func:`choose_infill` per group and runs what it returns.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import optimize as sopt
from scipy.stats import norm, qmc

from optimise.search import Bound, design_frame, expected_improvement

__all__ = ["InfillChoice", "augmented_ei", "effective_best", "choose_infill"]


@dataclass(frozen=True)
class InfillChoice:
    """The chosen infill run of one group, with the terms of its augmented EI."""

    group: dict[str, Any]
    design: dict[str, float]
    level: str | None
    value: float
    ei: float
    correlation: float
    noise_factor: float
    cost: float
    per_level: dict[str, float]

    def row(self) -> dict[str, Any]:
        return {**self.group, **self.design, "preset": self.level, "aei_per_cost": self.value,
                "ei": self.ei, "correlation": self.correlation, "noise_factor": self.noise_factor,
                "cost": self.cost, **{f"best_{k}": v for k, v in self.per_level.items()}}


def _frame(x: np.ndarray, names: Sequence[str], group: Mapping[str, Any],
           column: str | None, level: str | None) -> pd.DataFrame:
    """:func:`design_frame` at fidelity ``level`` (``column`` None: one fidelity)."""
    return design_frame(names, {**group, column: level} if column is not None else group, x)


def _noise_std(model: Any, objective: str, level: str | None) -> float:
    """One run's noise standard deviation at ``level`` (output units)."""
    per_level = getattr(model, "fidelity_noise_std_", None)
    if level is not None and per_level and per_level.get(objective):
        return float(per_level[objective][level])
    return float(model.noise_std_[objective])


def effective_best(model: Any, observed: pd.DataFrame, objective: str, direction: str = "maximize") -> float:
    """Huang et al.'s effective best: the answering level's latent mean at the observed design
    that maximises (sign · μ − σ); objective units. ``observed`` holds the design columns
    (without a fidelity column: predictions at the answering level)."""
    pred = model.predict(observed, out_of_bounds="ignore")
    sign = 1.0 if direction == "maximize" else -1.0
    mu = pred[f"{objective}_mean"].to_numpy(float)
    sd = pred[f"{objective}_std"].to_numpy(float)
    return float(mu[int(np.argmax(sign * mu - sd))])


def augmented_ei(model: Any, x: np.ndarray, names: Sequence[str], group: Mapping[str, Any], *,
                 objective: str, incumbent: float, direction: str = "maximize",
                 level: str | None = None, top: str | None = None, column: str | None = None,
                 cost_ratio: float = 1.0, constraints: Sequence[Bound] = (),
                 chunk: int = 256) -> dict[str, np.ndarray]:
    """The augmented EI and its terms at rows ``x`` (physical units, columns ``names``) for a run at
    ``level`` (``column`` the model's fidelity column, ``top`` its answering level; both None with
    one fidelity). Returns arrays ``aei``, ``ei``, ``correlation``, ``noise_factor``,
    ``feasibility``."""
    x = np.atleast_2d(np.asarray(x, float))
    sign = 1.0 if direction == "maximize" else -1.0
    at_top = column is None or level == top
    mu_h, sd_h, corr, sd_l = (np.empty(len(x)) for _ in range(4))
    for a in range(0, len(x), chunk):
        xs = x[a:a + chunk]
        n = len(xs)
        high = _frame(xs, names, group, column, top)
        if at_top:
            mean, cov = model.predict_cov(high, objective, out_of_bounds="ignore")
            v = np.maximum(np.diag(cov), 0.0)
            mu_h[a:a + n], sd_h[a:a + n], sd_l[a:a + n], corr[a:a + n] = mean, np.sqrt(v), np.sqrt(v), 1.0
            continue
        both = pd.concat([_frame(xs, names, group, column, level), high], ignore_index=True)
        mean, cov = model.predict_cov(both, objective, out_of_bounds="ignore")
        v = np.maximum(np.diag(cov), 0.0)
        vl, vh = v[:n], v[n:]
        c = cov[np.arange(n), n + np.arange(n)]
        mu_h[a:a + n], sd_h[a:a + n], sd_l[a:a + n] = mean[n:], np.sqrt(vh), np.sqrt(vl)
        with np.errstate(divide="ignore", invalid="ignore"):
            corr[a:a + n] = np.where(vl * vh > 0, c / np.sqrt(vl * vh), 0.0)
    ei = expected_improvement(sign * (mu_h - incumbent), sd_h)
    noise = _noise_std(model, objective, level)
    alpha2 = 1.0 - noise / np.sqrt(sd_l ** 2 + noise ** 2) if noise > 0 else np.ones(len(x))
    feas = np.ones(len(x))
    if constraints:
        pred = model.predict(_frame(x, names, group, column, top), out_of_bounds="ignore")
        for b in constraints:
            m = pred[f"{b.output}_mean"].to_numpy(float)
            s = np.maximum(pred[f"{b.output}_std"].to_numpy(float), 1e-12)
            lo = norm.cdf((m - b.min) / s) if b.min is not None else 1.0
            hi = norm.cdf((b.max - m) / s) if b.max is not None else 1.0
            feas = feas * lo * hi
    corr = np.clip(corr, 0.0, 1.0)  # a level that anti-correlates is not worth a run here
    return {"aei": ei * corr * alpha2 * cost_ratio * feas, "ei": ei, "correlation": corr,
            "noise_factor": alpha2, "feasibility": feas}


def choose_infill(model: Any, continuous: Mapping[str, tuple[float, float]], group: Mapping[str, Any],
                  observed: pd.DataFrame, *, objective: str, direction: str = "maximize",
                  levels: Sequence[str] | None = None, costs: Mapping[str, float] | None = None,
                  column: str = "preset", affordable: Sequence[str] | None = None,
                  constraints: Sequence[Bound] = (), n_candidates: int = 1024, n_polish: int = 3,
                  seed: int = 0) -> InfillChoice | None:
    """The run (design and level) of the largest augmented EI per unit cost in ``group``.

    ``levels`` are the fidelity levels cheapest first (the last answers; None: one fidelity),
    ``costs`` their stated core-seconds per run, ``affordable`` the levels the budget still pays
    for (default all), ``observed`` the group's observed designs (design columns). Returns None
    when no level is affordable."""
    names = list(continuous)
    lo = np.array([continuous[n][0] for n in names], float)
    hi = np.array([continuous[n][1] for n in names], float)
    incumbent = effective_best(model, observed[names + list(group)], objective, direction)
    multi = bool(levels) and len(levels) > 1
    top = levels[-1] if multi else None
    choices = list(levels) if multi else [None]
    if affordable is not None and multi:
        choices = [lev for lev in choices if lev in set(affordable)]
    if not choices:
        return None
    u = qmc.Sobol(len(names), scramble=True, seed=seed).random(n_candidates)
    base = lo + u * (hi - lo)
    best: tuple[float, np.ndarray, str | None, dict] | None = None
    per_level: dict[str, float] = {}
    for lev in choices:
        ratio = (costs[top] / costs[lev]) if multi and costs else 1.0
        kw = dict(objective=objective, incumbent=incumbent, direction=direction, level=lev, top=top,
                  column=column if multi else None, cost_ratio=ratio, constraints=constraints)
        vals = augmented_ei(model, base, names, group, **kw)["aei"]
        xs, vs = [base[int(np.argmax(vals))]], [float(np.max(vals))]

        def neg(z: np.ndarray) -> float:
            return -float(augmented_ei(model, lo + z * (hi - lo), names, group, **kw)["aei"][0])

        for i in np.argsort(-vals)[:n_polish]:
            z0 = (base[i] - lo) / (hi - lo)
            r = sopt.minimize(neg, z0, method="L-BFGS-B", bounds=[(0.0, 1.0)] * len(names),
                              options={"maxiter": 50})
            if r.success or np.isfinite(r.fun):
                xs.append(lo + np.clip(r.x, 0, 1) * (hi - lo))
                vs.append(-float(r.fun))
        j = int(np.argmax(vs))
        per_level[str(lev) if lev is not None else "value"] = vs[j]
        if best is None or vs[j] > best[0]:
            best = (vs[j], xs[j], lev, kw)
    assert best is not None
    value, x, lev, kw = best
    terms = augmented_ei(model, x, names, group, **kw)
    cost = float(costs[lev]) if multi and costs else math.nan
    return InfillChoice(group=dict(group), design={n: float(v) for n, v in zip(names, x)}, level=lev,
                        value=float(value), ei=float(terms["ei"][0]),
                        correlation=float(terms["correlation"][0]),
                        noise_factor=float(terms["noise_factor"][0]), cost=cost, per_level=per_level)
