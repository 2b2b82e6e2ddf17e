"""Design of experiments and run seeds.

The initial design is a set of points in the continuous inputs (Latin hypercube or Sobol
via ``scipy.stats.qmc`` with a seed, or a full grid), crossed with every categorical group
(the same points in each loading mode, so modes are compared on paired designs) and
replicated with different seeds.

Every run's seed is derived from the study seed and the run's place in the study
(stage, iteration, group, point, replicate) with ``numpy.random.SeedSequence``, so the same
config gives the same runs and the same numbers.
"""
from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import numpy as np
from scipy.stats import qmc

from studies.config import DesignSpace, DoeSection

__all__ = ["unit_points", "design_points", "fidelity_points", "maximin_subset", "run_seed",
           "derive_seed", "STAGES"]

STAGES = {"doe": 1, "confirm": 2, "search": 3, "pareto": 4, "surrogate": 5, "doe-fidelity": 6, "infill": 7}


def unit_points(method: str, d: int, n: int, seed: int, scramble: bool = True,
                levels: list[int] | None = None) -> np.ndarray:
    """Points in the unit cube [0, 1]^d, shape (n_points, d)."""
    if method == "lhs":
        return qmc.LatinHypercube(d, scramble=scramble, rng=np.random.default_rng(seed)).random(n)
    if method == "sobol":
        with warnings.catch_warnings():  # n need not be a power of two here
            warnings.simplefilter("ignore", UserWarning)
            return qmc.Sobol(d, scramble=scramble, rng=np.random.default_rng(seed)).random(n)
    if method == "grid":
        assert levels is not None and len(levels) == d
        axes = [np.linspace(0.0, 1.0, k) if k > 1 else np.array([0.5]) for k in levels]
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)
    raise ValueError(f"unknown design-of-experiments method {method!r}")


def design_points(design: DesignSpace, doe: DoeSection, seed: int) -> list[dict[str, float]]:
    """The continuous design points of the initial design (same for every group)."""
    names = list(design.continuous)
    lo = np.array([design.continuous[k][0] for k in names])
    hi = np.array([design.continuous[k][1] for k in names])
    levels = [doe.levels.get(k, 1) for k in names] if doe.method == "grid" else None
    u = unit_points(doe.method, len(names), doe.n, seed, doe.scramble, levels)
    x = lo + u * (hi - lo)
    return [{k: float(v) for k, v in zip(names, row)} for row in x]


def maximin_subset(u: np.ndarray, k: int) -> list[int]:
    """Indices of ``k`` rows of ``u`` (unit-box points) chosen greedily to spread out: first the
    row nearest the centre, then each time the row farthest from those chosen. Deterministic."""
    u = np.asarray(u, dtype=float)
    chosen = [int(np.argmin(np.sum((u - 0.5) ** 2, axis=1)))]
    dist = np.sum((u - u[chosen[0]]) ** 2, axis=1)
    while len(chosen) < min(k, len(u)):
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.sum((u - u[nxt]) ** 2, axis=1))
    return chosen


def fidelity_points(design: DesignSpace, doe: DoeSection, seed: int,
                    sizes: list[int]) -> list[list[dict[str, float]]]:
    """The design points of each fidelity level, cheapest first, ``sizes[i]`` of them at level i.

    The cheapest level's are a Latin hypercube or Sobol set (as :func:`design_points`); each
    higher level's are a maximin subset of the level below's, so every expensive design also
    has a cheap run (the nested designs that a multi-fidelity model learns the levels'
    relation from)."""
    levels = [design_points(design, dataclasses.replace(doe, n=sizes[0]), seed)]
    names = list(design.continuous)
    lo = np.array([design.continuous[k][0] for k in names])
    hi = np.array([design.continuous[k][1] for k in names])
    for n in sizes[1:]:
        below = levels[-1]
        u = (np.array([[p[k] for k in names] for p in below]) - lo) / (hi - lo)
        levels.append([below[i] for i in maximin_subset(u, n)])
    return levels


def run_seed(study_seed: int, stage: str, iteration: int, group: int, point: int,
             replicate: int) -> int:
    """Seed of one run (uint32), derived deterministically from where it sits in the study."""
    return derive_seed(study_seed, STAGES[stage], iteration, group, point, replicate)


def derive_seed(study_seed: int, *path: int) -> int:
    """A uint32 seed from the study seed and a path of non-negative integers."""
    entropy: list[Any] = [int(study_seed), *(int(p) for p in path)]
    return int(np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint32)[0])
