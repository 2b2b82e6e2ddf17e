"""Synthetic runs tables with known truth, for tests, the example notebook and comparisons.

The designs are a scrambled Sobol/LHS set in the unit box mapped to the inputs' bounds; each
design is run ``replicates`` times with independent Gaussian noise (standing in for DEM
seeds). Truth functions take unit-box coordinates ``u`` (shape (n, d)) and a mode name.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.stats import qmc

Truth = Callable[[np.ndarray, str], np.ndarray]

DRUM_INPUTS = {"barrel_ratio": (0.3, 0.95), "helical_angle": (8.0, 30.0)}
DRUM_MODES = ["ejection", "pushing"]


def base_function(u: np.ndarray) -> np.ndarray:
    """A smooth 2-D function of unit-box coordinates (about one oscillation per input), range about ±1.5."""
    return np.sin(4.0 * u[:, 0] + 0.3) + 0.7 * np.cos(3.0 * u[:, 1]) * u[:, 0] - 0.5 * u[:, 1] ** 2


def shifted(shift: float = 0.8, wiggle: float = 0.0) -> Truth:
    """Truth where the second mode is the first plus ``shift`` (+ an optional smooth wiggle)."""

    def f(u: np.ndarray, mode: str) -> np.ndarray:
        y = base_function(u)
        if mode != DRUM_MODES[0]:
            y = y + shift + wiggle * np.sin(3.0 * u[:, 1] + 2.0 * u[:, 0])
        return y

    return f


def independent(u: np.ndarray, mode: str) -> np.ndarray:
    """Truth with no shared structure: unrelated smooth functions per mode."""
    if mode == DRUM_MODES[0]:
        return base_function(u)
    return 0.9 * np.cos(3.0 * u[:, 1] - 1.0) * (1.2 - u[:, 0]) + 0.5 * u[:, 0] ** 2


def drum_like(u: np.ndarray, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """A notional (not DEM-derived) loading rate [%] and axial velocity [m/s] of a drum.

    Loading rate peaks at an intermediate barrel ratio and rises with helical angle up to a
    plateau; pushing mode loads less. Illustration only.
    """
    br, ha = u[:, 0], u[:, 1]
    peak = 0.55 if mode == "ejection" else 0.45
    rate = 62 - 40 * (br - peak) ** 2 + 12 * np.tanh(3 * ha) - (0 if mode == "ejection" else 9)
    vel = 0.35 + 0.25 * ha - 0.12 * br + (0.0 if mode == "ejection" else -0.05)
    return rate, vel


def drum_choking(u: np.ndarray, mode: str) -> np.ndarray:
    """A notional loading rate [%] with a choking ridge (not DEM-derived; a function the
    surrogate's defaults were not chosen on).

    The vanes' conveying capacity grows with the free passage (1 − Dg²/Dy²) and with tan α;
    the rate follows the capacity until the passage is full, then flattens (a soft minimum
    with a kink-like bend), and falls off a little at large barrel ratios. Pushing loads 8
    points less and bends earlier.
    """
    br = 0.3 + 0.65 * u[:, 0]
    alpha = np.radians(8.0 + 22.0 * u[:, 1])
    capacity = (1.0 - br ** 2) * np.tan(alpha) / ((1.0 - 0.6 ** 2) * np.tan(np.radians(19.0)))
    full = 1.0 if mode == "ejection" else 0.8
    k = 10.0
    soft_min = -np.log(np.exp(-k * capacity) + np.exp(-k * full)) / k
    return 25.0 + 40.0 * soft_min - 15.0 * (br - 0.6) ** 2 - (0.0 if mode == "ejection" else 8.0)


def design(n: int, d: int, seed: int, method: str = "lhs") -> np.ndarray:
    """``n`` points in the unit box of dimension ``d`` (``"lhs"`` or ``"sobol"``)."""
    if method == "sobol":
        return qmc.Sobol(d, scramble=True, seed=seed).random(n)
    return qmc.LatinHypercube(d, seed=seed).random(n)


def make_runs(
    truth: Truth,
    n_designs: int,
    replicates: int = 2,
    noise_std: float = 0.1,
    *,
    inputs: Mapping[str, tuple[float, float]] = DRUM_INPUTS,
    modes: Sequence[str] = DRUM_MODES,
    output: str = "y",
    seed: int = 0,
) -> pd.DataFrame:
    """Runs table: ``n_designs`` designs per mode × ``replicates`` noisy runs each.

    Columns: the inputs (their units), ``loading_mode``, ``seed`` (replicate id), ``output`` and
    ``<output>_true`` (noiseless truth).
    """
    rng = np.random.default_rng(seed)
    lo = np.array([b[0] for b in inputs.values()])
    hi = np.array([b[1] for b in inputs.values()])
    frames = []
    for k, mode in enumerate(modes):
        u = design(n_designs, len(inputs), seed=seed * 101 + k)
        f = truth(u, mode)
        for r in range(replicates):
            df = pd.DataFrame(lo + u * (hi - lo), columns=list(inputs))
            df["loading_mode"] = mode
            df["seed"] = r
            df[f"{output}_true"] = f
            df[output] = f + rng.normal(0.0, noise_std, size=len(f))
            frames.append(df)
    return pd.concat(frames, ignore_index=True)


def truth_grid(
    truth: Truth,
    n: int,
    *,
    inputs: Mapping[str, tuple[float, float]] = DRUM_INPUTS,
    modes: Sequence[str] = DRUM_MODES,
    output: str = "y",
    seed: int = 12345,
) -> pd.DataFrame:
    """``n`` random held-out points per mode with the noiseless truth in column ``output``."""
    lo = np.array([b[0] for b in inputs.values()])
    hi = np.array([b[1] for b in inputs.values()])
    rng = np.random.default_rng(seed)
    frames = []
    for mode in modes:
        u = rng.random((n, len(inputs)))
        df = pd.DataFrame(lo + u * (hi - lo), columns=list(inputs))
        df["loading_mode"] = mode
        df[output] = truth(u, mode)
        frames.append(df)
    return pd.concat(frames, ignore_index=True)


def drum_runs(n_designs: int = 10, replicates: int = 2, seed: int = 0) -> pd.DataFrame:
    """A notional drum runs table with ``loading_rate`` [%] and ``axial_velocity`` [m/s]."""
    rng = np.random.default_rng(seed)
    lo = np.array([b[0] for b in DRUM_INPUTS.values()])
    hi = np.array([b[1] for b in DRUM_INPUTS.values()])
    frames = []
    for k, mode in enumerate(DRUM_MODES):
        u = design(n_designs, 2, seed=seed * 101 + k)
        rate, vel = drum_like(u, mode)
        for r in range(replicates):
            df = pd.DataFrame(lo + u * (hi - lo), columns=list(DRUM_INPUTS))
            df["loading_mode"] = mode
            df["seed"] = r
            df["loading_rate"] = rate + rng.normal(0, 1.5, len(u))
            df["axial_velocity"] = vel + rng.normal(0, 0.02, len(u))
            frames.append(df)
    return pd.concat(frames, ignore_index=True)


# ----------------------------------------------------------------- several fidelities
FORRESTER_OPTIMUM = (0.757249, -6.020740)
"""``(x, f_high(x))`` at the minimum of :func:`forrester` on [0, 1]."""


def forrester(x: np.ndarray, fidelity: str = "high", a: float = 0.5, b: float = 10.0,
              c: float = -5.0) -> np.ndarray:
    """Forrester, Sóbester & Keane's (2007) two-fidelity benchmark on x ∈ [0, 1].

    ``f_high = (6x − 2)² sin(12x − 4)``; ``f_low = a·f_high + b·(x − 0.5) + c``: a cheap function
    of a different trend (with the defaults its minimum is at x ≈ 0.092 against 0.757). The
    standard test of a multi-fidelity surrogate (e.g. SMT's MFK, Emukit)."""
    x = np.asarray(x, dtype=float)
    high = (6.0 * x - 2.0) ** 2 * np.sin(12.0 * x - 4.0)
    return high if fidelity == "high" else a * high + b * (x - 0.5) + c


def forrester_runs(n_low: int = 11, n_high: int = 4, noise: float = 0.0, seed: int = 0,
                   column: str = "fidelity") -> pd.DataFrame:
    """A runs table of :func:`forrester`: ``n_low`` cheap runs on an even grid and ``n_high``
    expensive ones on a nested subset of it (``x``, ``column`` ∈ {"low", "high"}, ``y``)."""
    rng = np.random.default_rng(seed)
    x_low = np.linspace(0.0, 1.0, n_low)
    x_high = x_low[np.round(np.linspace(0, n_low - 1, n_high)).astype(int)]
    rows = [{"x": x, column: "low", "y": float(forrester(x, "low"))} for x in x_low]
    rows += [{"x": x, column: "high", "y": float(forrester(x, "high"))} for x in x_high]
    df = pd.DataFrame(rows)
    if noise:
        df["y"] += rng.normal(0.0, noise, len(df))
    return df
