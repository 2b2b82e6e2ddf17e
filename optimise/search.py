"""Search a fitted surrogate with optuna: best design per group, and Pareto sets.

The surrogate is cheap, so the search is thorough: a scrambled Sobol batch (evaluated in
one vectorised prediction) seeds an optuna TPE study, and the best trials are polished
with a bounded quasi-Newton step; every evaluated point is a trial of the optuna study, so
the storage shows what was searched. A *group* is one combination of the categorical
inputs (e.g. ``{"loading_mode": "ejection"}``); the search runs per group.

Acquisitions (all maximised after a sign change for ``direction = "minimize"``):

- ``mean``: the predicted mean of the objective (the recommendation proper);
- ``ucb``: mean + kappa * std (latent std);
- ``ei``: expected improvement over an incumbent (the best predicted mean at the
  group's observed designs).

Constraints bound predicted output means (``min``/``max``); optuna sees them through the
``Trial.set_constraint`` (feasible when every value is ≤ 0).

The model is anything with ``predict(DataFrame) -> DataFrame`` giving
``<output>_mean``, ``<output>_std`` and ``<output>_pred_std`` columns (``GPSurrogate``).
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import optuna
import pandas as pd
from scipy import optimize as sopt
from scipy.stats import norm, qmc

__all__ = ["Predictor", "Bound", "Candidate", "design_frame", "predict_points", "expected_improvement", "utility",
           "constraint_values", "recommend", "pareto_front", "group_label"]

optuna.logging.set_verbosity(optuna.logging.WARNING)

# optuna >= 5 takes constraint values per trial (Trial.set_constraint); older versions need
# the sampler's constraints_func (deprecated since 5.0)
_SET_CONSTRAINT = hasattr(optuna.trial.Trial, "set_constraint")


def _constraints_func(constraints: Sequence["Bound"]) -> Any:
    if not constraints or _SET_CONSTRAINT:
        return None
    return lambda t: t.user_attrs["constraints"]


def _set_constraints(trial: optuna.trial.Trial, values: np.ndarray) -> None:
    trial.set_user_attr("constraints", [float(c) for c in values])
    if _SET_CONSTRAINT:
        for j, c in enumerate(values):
            trial.set_constraint(f"c{j}", float(c))


class Predictor(Protocol):
    def predict(self, df: pd.DataFrame) -> pd.DataFrame:  # pragma: no cover
        ...


@dataclass(frozen=True)
class Bound:
    """A constraint on a predicted output mean: ``min ≤ mean ≤ max`` (either may be None)."""

    output: str
    min: float | None = None
    max: float | None = None


@dataclass
class Candidate:
    """A recommended design for one group, with the surrogate's prediction there."""

    group: dict[str, Any]
    design: dict[str, float]
    utility: float
    predicted: dict[str, float] = field(default_factory=dict)
    feasible: bool = True
    source: str = "tpe"

    def row(self) -> dict[str, Any]:
        return {**self.group, **self.design, "utility": self.utility, "feasible": self.feasible,
                "source": self.source, **self.predicted}


def group_label(group: Mapping[str, Any]) -> str:
    """``{"loading_mode": "ejection"}`` -> ``"ejection"`` (``"all"`` for no categories)."""
    return "-".join(str(v) for v in group.values()) or "all"


# --------------------------------------------------------------------------- evaluation


def design_frame(names: Sequence[str], group: Mapping[str, Any], x: np.ndarray) -> pd.DataFrame:
    """A prediction frame: rows of ``x`` (physical units, columns ``names``) in ``group``."""
    df = pd.DataFrame(np.atleast_2d(x), columns=list(names))
    for k, v in group.items():
        df[k] = v
    return df


def predict_points(model: Predictor, names: Sequence[str], group: Mapping[str, Any],
                   x: np.ndarray) -> pd.DataFrame:
    """Surrogate predictions at rows of ``x`` (physical units, columns ``names``)."""
    return model.predict(design_frame(names, group, x)).reset_index(drop=True)


def expected_improvement(improvement: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """E[max(Y − best, 0)] for Y ~ N(best + ``improvement``, ``sd``²), elementwise (the plain
    improvement where sd = 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(sd > 0, improvement / sd, 0.0)
    return np.where(sd > 0, improvement * norm.cdf(z) + sd * norm.pdf(z), np.maximum(improvement, 0.0))


def utility(pred: pd.DataFrame, objective: str, direction: str = "maximize",
            acquisition: str = "mean", kappa: float = 2.0,
            incumbent: float | None = None) -> np.ndarray:
    """Acquisition value per row, larger = better whatever the direction."""
    sign = 1.0 if direction == "maximize" else -1.0
    mu = sign * pred[f"{objective}_mean"].to_numpy(float)
    sd = pred[f"{objective}_std"].to_numpy(float)
    if acquisition == "mean":
        return mu
    if acquisition == "ucb":
        return mu + kappa * sd
    if acquisition == "ei":
        best = float(np.max(mu)) if incumbent is None else sign * incumbent
        return expected_improvement(mu - best, sd)
    raise ValueError(f"unknown acquisition {acquisition!r} (mean, ei, ucb)")


def constraint_values(pred: pd.DataFrame, constraints: Sequence[Bound]) -> np.ndarray:
    """Constraint values per row (n, m): feasible when all ≤ 0 (optuna's convention)."""
    cols = []
    for c in constraints:
        mean = pred[f"{c.output}_mean"].to_numpy(float)
        if c.min is not None:
            cols.append(c.min - mean)
        if c.max is not None:
            cols.append(mean - c.max)
    return np.stack(cols, axis=1) if cols else np.zeros((len(pred), 0))


def _pred_dict(pred: pd.DataFrame, i: int) -> dict[str, float]:
    return {k: float(v) for k, v in pred.iloc[i].items()
            if isinstance(v, (int, float, np.floating, np.integer))}


# --------------------------------------------------------------------------- single objective


def recommend(model: Predictor, continuous: Mapping[str, tuple[float, float]],
              group: Mapping[str, Any] | None = None, *, objective: str = "loading_rate",
              direction: str = "maximize", acquisition: str = "mean", kappa: float = 2.0,
              incumbent: float | None = None, constraints: Sequence[Bound] = (),
              n_trials: int = 200, n_startup: int | None = None, top_k: int = 1,
              min_distance: float = 0.05, seed: int = 0, storage: Any = None,
              study_name: str | None = None, polish: bool = True,
              batch: int = 8) -> list[Candidate]:
    """The ``top_k`` best designs of one group by the acquisition, best first.

    ``n_trials`` optuna trials in all: ``n_startup`` (default: a third, at least 16)
    Sobol points, then TPE asked ``batch`` trials at a time (one vectorised prediction per
    batch); then the best ``min(top_k, 2)`` trials polished. Candidates are at least
    ``min_distance`` apart (max norm, as a fraction of each input's range). Infeasible
    designs are returned only when no trial is feasible (``feasible=False``).
    """
    group = dict(group or {})
    names = list(continuous)
    lo = np.array([continuous[k][0] for k in names], float)
    hi = np.array([continuous[k][1] for k in names], float)
    n_startup = min(n_trials, n_startup if n_startup is not None else max(16, n_trials // 3))
    dists = {k: optuna.distributions.FloatDistribution(float(a), float(b))
             for k, (a, b) in continuous.items()}

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(
            seed=seed, multivariate=True, n_startup_trials=0, constant_liar=True,
            constraints_func=_constraints_func(constraints))
    name = study_name or f"recommend-{group_label(group)}"
    if storage is not None:
        _delete_if_exists(storage, name)
    study = optuna.create_study(storage=storage, sampler=sampler, study_name=name,
                                direction="maximize")
    study.set_user_attr("objective", objective)
    study.set_user_attr("direction", direction)
    study.set_user_attr("acquisition", acquisition)
    study.set_user_attr("group", group)

    xs: list[np.ndarray] = []
    us: list[float] = []
    vs: list[np.ndarray] = []
    preds: list[dict[str, float]] = []
    sources: list[str] = []

    def _tell(trials: list[optuna.trial.Trial], x: np.ndarray, source: str) -> None:
        pred = predict_points(model, names, group, x)
        u = utility(pred, objective, direction, acquisition, kappa, incumbent)
        cv = constraint_values(pred, constraints)
        for i, trial in enumerate(trials):
            if constraints:
                _set_constraints(trial, cv[i])
            trial.set_user_attr("source", source)
            trial.set_user_attr("predicted_mean", float(pred[f"{objective}_mean"].iloc[i]))
            study.tell(trial, float(u[i]))
            xs.append(x[i])
            us.append(float(u[i]))
            vs.append(cv[i])
            preds.append(_pred_dict(pred, i))
            sources.append(source)

    # 1. a Sobol batch, evaluated at once
    if n_startup:
        u01 = qmc.Sobol(len(names), scramble=True, rng=np.random.default_rng(seed)).random(
            2 ** math.ceil(math.log2(n_startup)))[:n_startup]
        x0 = np.clip(lo + u01 * (hi - lo), lo, hi)  # no rounding past a bound
        trials = []
        for row in x0:
            study.enqueue_trial({k: float(v) for k, v in zip(names, row)})
            trials.append(study.ask(dists))
        x0 = np.array([[t.params[k] for k in names] for t in trials])
        _tell(trials, x0, "sobol")
    # 2. TPE, in batches of ``batch`` trials (constant liar) predicted at once
    left = n_trials - n_startup
    while left > 0:
        trials = [study.ask(dists) for _ in range(min(batch, left))]
        left -= len(trials)
        _tell(trials, np.array([[t.params[k] for k in names] for t in trials]), "tpe")

    # 3. polish the best few (in the unit cube, penalising constraint violation); value
    #    and forward-difference gradient come from one batched prediction
    if polish and xs:
        X = np.array(xs)
        order = _ranked(np.array(us), np.array(vs))
        starts = _distinct(X[order], lo, hi, min_distance)[:min(top_k, 2)]
        d = len(names)
        h = 1e-5

        def fg(z: np.ndarray) -> tuple[float, np.ndarray]:
            zz = np.vstack([z, z + h * np.eye(d)])
            zz[1:] = np.where(zz[1:] > 1.0, z - h * np.eye(d), zz[1:])
            p = predict_points(model, names, group, lo + zz * (hi - lo))
            u = utility(p, objective, direction, acquisition, kappa, incumbent)
            pen = np.sum(np.maximum(constraint_values(p, constraints), 0.0), axis=1)
            val = -u + 1e3 * (1.0 + np.abs(u)) * pen
            step = np.diag(zz[1:] - z)
            return float(val[0]), (val[1:] - val[0]) / step

        polished = []
        for x in starts:
            z0 = (x - lo) / (hi - lo)
            res = sopt.minimize(fg, z0, jac=True, method="L-BFGS-B",
                                bounds=[(0.0, 1.0)] * d, options={"maxiter": 25, "ftol": 1e-9})
            polished.append(np.clip(lo + np.clip(res.x, 0.0, 1.0) * (hi - lo), lo, hi))
        trials = []
        for row in polished:
            study.enqueue_trial({k: float(v) for k, v in zip(names, row)})
            trials.append(study.ask(dists))
        _tell(trials, np.array([[t.params[k] for k in names] for t in trials]), "polish")

    X = np.array(xs)
    U = np.array(us)
    V = np.array(vs)
    order = _ranked(U, V)
    picked: list[int] = []
    for i in order:
        if len(picked) == top_k:
            break
        if all(_dist(X[i], X[j], lo, hi) >= min_distance for j in picked):
            picked.append(int(i))
    return [Candidate(group=group, design={k: float(v) for k, v in zip(names, X[i])},
                      utility=float(U[i]), predicted=preds[i],
                      feasible=bool(np.all(V[i] <= 0)), source=sources[i]) for i in picked]


def _ranked(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Indices best first: feasible by utility, then infeasible by total violation."""
    viol = np.sum(np.maximum(v, 0.0), axis=1) if v.size else np.zeros(len(u))
    feasible = viol <= 0
    return np.lexsort((-u, np.where(feasible, 0.0, viol), ~feasible))


def _dist(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / (hi - lo)))


def _distinct(X: np.ndarray, lo: np.ndarray, hi: np.ndarray, d: float) -> list[np.ndarray]:
    out: list[np.ndarray] = []
    for x in X:
        if all(_dist(x, y, lo, hi) >= d for y in out):
            out.append(x)
    return out


def _delete_if_exists(storage: Any, name: str) -> None:
    """Remove a study of this name, so a resumed study repeats its search exactly."""
    try:
        optuna.delete_study(study_name=name, storage=storage)
    except KeyError:
        pass


# --------------------------------------------------------------------------- multi-objective


def pareto_front(model: Predictor, continuous: Mapping[str, tuple[float, float]],
                 group: Mapping[str, Any] | None = None, *,
                 objectives: Sequence[str] = ("loading_rate", "axial_velocity"),
                 directions: Sequence[str] = ("maximize", "maximize"),
                 constraints: Sequence[Bound] = (), n_trials: int = 400, population: int = 40,
                 seed: int = 0, storage: Any = None, study_name: str | None = None
                 ) -> pd.DataFrame:
    """The Pareto set of predicted means for one group (NSGA-II), sorted by the first
    objective; columns: group, design inputs, predictions, ``pareto_rank`` = 0."""
    group = dict(group or {})
    names = list(continuous)
    sampler = optuna.samplers.NSGAIISampler(
        seed=seed, population_size=population,
        constraints_func=_constraints_func(constraints))
    name = study_name or f"pareto-{group_label(group)}"
    if storage is not None:
        _delete_if_exists(storage, name)
    study = optuna.create_study(storage=storage, sampler=sampler, study_name=name,
                                directions=list(directions))
    study.set_user_attr("objectives", list(objectives))
    study.set_user_attr("group", group)
    dists = {k: optuna.distributions.FloatDistribution(float(a), float(b))
             for k, (a, b) in continuous.items()}
    rows: dict[int, dict[str, float]] = {}
    left = n_trials
    while left > 0:  # one generation at a time, predicted at once
        trials = [study.ask(dists) for _ in range(min(population, left))]
        left -= len(trials)
        x = np.array([[t.params[k] for k in names] for t in trials])
        pred = predict_points(model, names, group, x)
        cv = constraint_values(pred, constraints)
        for i, trial in enumerate(trials):
            if constraints:
                _set_constraints(trial, cv[i])
            rows[trial.number] = _pred_dict(pred, i)
            study.tell(trial, [float(pred[f"{o}_mean"].iloc[i]) for o in objectives])
    best = study.best_trials
    if constraints:
        best = [t for t in best if all(c <= 0 for c in t.user_attrs["constraints"])]
    out = pd.DataFrame([{**group, **t.params, **rows[t.number], "trial": t.number}
                        for t in best])
    if len(out):
        out = out.sort_values(f"{objectives[0]}_mean", ascending=directions[0] == "minimize",
                              ignore_index=True)
    return out
