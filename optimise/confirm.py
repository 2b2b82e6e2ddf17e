"""The confirm-refit loop, as an ask/tell object.

Each round: fit the surrogate to all runs so far, search it per group (e.g. per loading
mode), and ask for DEM runs (replicates) at the top recommendations; when told their
outputs, compare them with the prediction. A group is *converged* when, after the refit
that includes its confirmation, the new recommendation has moved less than ``tolerance``
(max over inputs of |change| / range) from the confirmed design **and** that confirmation
lay inside the predicted interval. With an ``indifference`` margin δ > 0 (objective units,
e.g. points of loading rate), a group whose confirmation agreed also converges when the
refitted surrogate is confident that moving gains less than δ: the predicted gain of the new
recommendation over the confirmed design, plus ``z_c`` (one-sided, at ``confidence``) times
its standard deviation (the two designs' covariance included), is below δ. That is an
equivalence test, not a failed test for a difference: a model that is merely uncertain does
not stop the loop. It is what a flat response (the loading rate within its run-to-run
scatter) looks like; following the search's argmax there only spends runs. The confirmed
design is then the group's recommendation.
Groups stop otherwise when ``max_iterations`` rounds are spent or the run budget cannot
pay for another round of replicates.

Predicted interval of the mean of n confirmation runs, at confidence c:
``mean ± z_c * sqrt(std² + (pred_std² - std²) / n)`` with ``std`` the latent (model) std and
``pred_std`` the std of one new noisy run.

The loop knows nothing of DEM, executors or caches: ``fit(runs) -> model`` and
``recommend(model, group, iteration) -> [Candidate, ...]`` are injected, and the caller
runs what :meth:`ConfirmationLoop.ask` returns and hands the results to :meth:`tell`.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from pydantic import ConfigDict, Field, StrictFloat, StrictInt
from pydantic.dataclasses import dataclass as pydantic_dataclass
from scipy.stats import norm

from optimise.search import Candidate, group_label

__all__ = ["LoopSettings", "Request", "Confirmation", "ConfirmationLoop", "moved_by",
           "agreement_interval"]

ACTIVE, CONVERGED, BUDGET, MAX_ITER = "active", "converged", "budget spent", "max iterations"


@pydantic_dataclass(frozen=True, config=ConfigDict(extra="forbid", allow_inf_nan=False))
class LoopSettings:
    """Stopping rule and size of each round (see module docstring); each field's range is
    checked when the settings are made (a study's ``[optimise]`` table extends these)."""

    tolerance: StrictFloat = Field(0.02, gt=0.0, lt=1.0, description=(
        "largest move of the recommendation, as a fraction of each continuous input's range, that counts as stable"))
    confidence: StrictFloat = Field(0.95, gt=0.0, lt=1.0, description=(
        "level of the predicted interval a confirmation must fall in"))
    replicates: StrictInt = Field(2, ge=1, description="DEM runs per confirmed candidate")
    top_k: StrictInt = Field(1, ge=1, description="candidates confirmed per group and round")
    max_iterations: StrictInt = Field(8, ge=1, description="confirmation rounds per group at most")
    budget: StrictInt = Field(40, ge=1, description="DEM runs of the whole study, design of experiments included")
    indifference: StrictFloat = Field(0.0, ge=0.0, description=(
        "margin in objective units (e.g. points of loading rate): a group also stops when moving gains less, "
        "confidently; 0 = off"))


@dataclass(frozen=True)
class Request:
    """One DEM run the loop asks for: replicate ``replicate`` of candidate ``rank``."""

    group: dict[str, Any]
    design: dict[str, float]
    iteration: int
    group_index: int
    rank: int
    replicate: int

    @property
    def point(self) -> dict[str, Any]:
        return {**self.design, **self.group}


@dataclass
class Confirmation:
    """A confirmed candidate: prediction (from the model that proposed it) vs DEM runs."""

    iteration: int
    group: dict[str, Any]
    rank: int
    design: dict[str, float]
    predicted: dict[str, float]
    values: dict[str, list[float]] = field(default_factory=dict)
    n_failed: int = 0
    objective: str = "loading_rate"
    confidence: float = 0.95

    def n(self) -> int:
        return len(self.values.get(self.objective, []))

    def mean(self, output: str | None = None) -> float:
        v = self.values.get(output or self.objective, [])
        return float(np.mean(v)) if v else math.nan

    def std(self, output: str | None = None) -> float:
        v = self.values.get(output or self.objective, [])
        return float(np.std(v, ddof=1)) if len(v) > 1 else math.nan

    def interval(self, output: str | None = None) -> tuple[float, float]:
        out = output or self.objective
        return agreement_interval(self.predicted.get(f"{out}_mean", math.nan),
                                  self.predicted.get(f"{out}_std", math.nan),
                                  self.predicted.get(f"{out}_pred_std", math.nan),
                                  max(self.n(), 1), self.confidence)

    def agrees(self, output: str | None = None) -> bool:
        if self.n() == 0:
            return False
        lo, hi = self.interval(output)
        return bool(lo <= self.mean(output) <= hi)


def agreement_interval(mean: float, std: float, pred_std: float, n: int,
                       confidence: float = 0.95) -> tuple[float, float]:
    """Predicted interval for the mean of ``n`` new runs (see module docstring)."""
    noise2 = max(pred_std ** 2 - std ** 2, 0.0) if math.isfinite(pred_std) else 0.0
    half = norm.ppf(0.5 + confidence / 2.0) * math.sqrt(std ** 2 + noise2 / n)
    return mean - half, mean + half


def moved_by(a: Mapping[str, float], b: Mapping[str, float],
             bounds: Mapping[str, tuple[float, float]]) -> float:
    """Largest change between two designs, as a fraction of each input's range."""
    return max(abs(a[k] - b[k]) / (hi - lo) for k, (lo, hi) in bounds.items())


@dataclass
class _Group:
    index: int
    group: dict[str, Any]
    status: str = ACTIVE
    last: Confirmation | None = None
    final: Confirmation | None = None
    pending: list[Candidate] = field(default_factory=list)

    @property
    def label(self) -> str:
        return group_label(self.group)


class ConfirmationLoop:
    """Ask for confirmation runs until every group converges or the budget is spent."""

    def __init__(self, groups: Sequence[Mapping[str, Any]],
                 bounds: Mapping[str, tuple[float, float]], objective: str,
                 settings: LoopSettings, fit: Callable[[pd.DataFrame], Any],
                 recommend: Callable[[Any, dict[str, Any], int], list[Candidate]],
                 gain: Callable[[Any, dict[str, Any], dict[str, Any]], tuple[float, float]] | None = None) -> None:
        """``gain(model, new_point, old_point)`` -> (mean, standard deviation) of the objective's
        predicted improvement from ``old_point`` to ``new_point`` (direction-aware); needed by
        ``settings.indifference``."""
        self.bounds = dict(bounds)
        self.objective = objective
        self.settings = settings
        self._fit = fit
        self._recommend = recommend
        self._gain = gain
        if settings.indifference > 0 and gain is None:
            raise ValueError("LoopSettings.indifference needs a gain(model, new, old) callable")
        self.groups = [_Group(i, dict(g)) for i, g in enumerate(groups)]
        self.iteration = 1  # confirmation rounds count from 1 (0 = design of experiments)
        self.model: Any = None
        self.history: list[dict[str, Any]] = []
        self.confirmations: list[Confirmation] = []
        self._asked: list[Request] = []

    # -- state
    @property
    def done(self) -> bool:
        return all(g.status != ACTIVE for g in self.groups)

    def status(self) -> dict[str, str]:
        return {g.label: g.status for g in self.groups}

    def exclude(self, label: str, status: str) -> None:
        """Take group ``label`` out of the search with final ``status`` (e.g. every run of it
        failed): it gets no confirmation runs and no recommendation."""
        if status == ACTIVE:
            raise ValueError("an excluded group needs a final status")
        for g in self.groups:
            if g.label == label:
                g.status, g.final, g.last, g.pending = status, None, None, []
                return
        raise KeyError(f"no group {label!r} (groups: {', '.join(g.label for g in self.groups)})")

    # -- ask / tell
    def ask(self, runs: pd.DataFrame, used: int, left: int | None = None) -> list[Request]:
        """Refit on ``runs`` (``used`` DEM runs spent so far), search, and return the runs
        to make now; an empty list means the loop has finished (see :attr:`done`). ``left``
        caps the runs it may still ask for (e.g. what a cost budget pays for) below the run
        budget's ``budget − used``."""
        if self._asked:
            raise RuntimeError("tell() the results of the previous ask() first")
        self.model = self._fit(runs)
        active = [g for g in self.groups if g.status == ACTIVE]
        for g in active:
            cands = self._recommend(self.model, g.group, self.iteration)
            if not cands:
                raise RuntimeError(f"the search found no candidate for {g.label}")
            moved = (moved_by(cands[0].design, g.last.design, self.bounds)
                     if g.last is not None else math.nan)
            for c in cands:
                self.history.append(self._history_row(g, c, moved if c is cands[0] else math.nan))
            if g.last is not None and g.last.agrees():
                row = self.history[-len(cands)]
                reason = "stable" if moved < self.settings.tolerance else ""
                if not reason and self.settings.indifference > 0:
                    mean, sd = self._gain(self.model, {**cands[0].design, **g.group},
                                          {**g.last.design, **g.group})
                    row.update(gain=mean, gain_std=sd)
                    if mean + norm.ppf(self.settings.confidence) * sd < self.settings.indifference:
                        reason = "indifferent"
                if reason:
                    g.status, g.final = CONVERGED, g.last
                    row.update(status=CONVERGED, reason=reason)
                    continue
            g.pending = cands
        active = [g for g in self.groups if g.status == ACTIVE]
        if active and self.iteration > self.settings.max_iterations:
            self._stop(active, MAX_ITER)
            return []
        left = self.settings.budget - used if left is None else min(self.settings.budget - used, left)
        requests: list[Request] = []
        for g in active:
            block = [Request(g.group, c.design, self.iteration, g.index, rank, r)
                     for rank, c in enumerate(g.pending) for r in range(self.settings.replicates)]
            if len(block) > left:  # not even the best candidate's replicates fit: stop here
                block = block[: self.settings.replicates] if self.settings.replicates <= left else []
            if not block:
                self._stop([g], BUDGET)
                continue
            left -= len(block)
            requests.extend(block)
        self._asked = requests
        if not requests:
            self.iteration += 1
        return requests

    def tell(self, results: Sequence[tuple[Request, Mapping[str, Any] | None]]) -> None:
        """Outputs (None for a failed run) of the runs the last :meth:`ask` returned."""
        asked = {self._req_id(r) for r in self._asked}
        told = {self._req_id(r) for r, _ in results}
        if asked != told:
            raise RuntimeError(f"tell() got {len(told)} results for {len(asked)} requests")
        by_group: dict[int, _Group] = {g.index: g for g in self.groups}
        confs: dict[tuple[int, int], Confirmation] = {}
        for req, out in sorted(results, key=lambda ro: self._req_id(ro[0])):
            g = by_group[req.group_index]
            key = (req.group_index, req.rank)
            if key not in confs:
                cand = g.pending[req.rank]
                confs[key] = Confirmation(self.iteration, dict(req.group), req.rank,
                                          dict(req.design), dict(cand.predicted),
                                          objective=self.objective,
                                          confidence=self.settings.confidence)
            c = confs[key]
            if out is None:
                c.n_failed += 1
                continue
            for k, v in out.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    c.values.setdefault(k, []).append(float(v))
        for (gi, rank), c in sorted(confs.items()):
            self.confirmations.append(c)
            if rank == 0:
                by_group[gi].last = c
            for row in self.history:
                if (row["iteration"] == self.iteration and row["group_index"] == gi
                        and row["rank"] == rank):
                    row.update(self._confirmed_cols(c))
        for g in self.groups:
            g.pending = []
        self._asked = []
        self.iteration += 1

    # -- results
    def final(self) -> dict[str, Confirmation | None]:
        """Per group label: the converged confirmation, else the latest one (or None)."""
        return {g.label: g.final or g.last for g in self.groups}

    def history_frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.history)

    # -- helpers
    def _stop(self, groups: Sequence[_Group], status: str) -> None:
        for g in groups:
            g.status, g.final, g.pending = status, g.last, []

    @staticmethod
    def _req_id(r: Request) -> tuple[int, int, int, int]:
        return (r.iteration, r.group_index, r.rank, r.replicate)

    def _history_row(self, g: _Group, c: Candidate, moved: float) -> dict[str, Any]:
        o = self.objective
        return {"iteration": self.iteration, "group": g.label, "group_index": g.index,
                "rank": self.history_rank(g, c), **c.group, **c.design,
                "utility": c.utility, "predicted_mean": c.predicted.get(f"{o}_mean", math.nan),
                "predicted_std": c.predicted.get(f"{o}_std", math.nan),
                "predicted_pred_std": c.predicted.get(f"{o}_pred_std", math.nan),
                "moved": moved, "gain": math.nan, "gain_std": math.nan, "status": ACTIVE,
                "reason": ""}

    def history_rank(self, g: _Group, c: Candidate) -> int:
        return sum(1 for row in self.history
                   if row["iteration"] == self.iteration and row["group_index"] == g.index)

    @staticmethod
    def _confirmed_cols(c: Confirmation) -> dict[str, Any]:
        lo, hi = c.interval()
        return {"confirmed_mean": c.mean(), "confirmed_std": c.std(), "confirmed_n": c.n(),
                "confirmed_failed": c.n_failed, "interval_lo": lo, "interval_hi": hi,
                "agree": c.agrees()}
