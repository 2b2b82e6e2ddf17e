"""Drop test: first rebound height of a coal lump on a steel plate against the coal–steel
restitution (the seed's calibration of e, docs/design.md §3.1).

A clump (default the pyramid coal lump, volume-equivalent radius 15 mm) is released at rest
with its lowest point ``drop_height`` (350 mm) above a steel plane, for each coal–steel
restitution in ``restitutions``; everything else is Table 1. Measured:

* **H1**, the first rebound height: the apex of the clump's **centre of mass** after the
  clump first leaves the plane, measured from the height the centre had when the clump
  first touched the plane (so H1 = e² × drop height for a sphere with realised restitution e).
  After the first separation the centre is in free flight, so the apex is computed exactly
  from its height z and vertical speed w then: z + w²/(2g). If the clump does not leave the
  plane within ``settle_time`` after the first touch, H1 is the highest the centre got.
* A lump lands on a corner or an edge and part of its energy goes into spin, so H1 depends
  on the orientation at release: it is averaged over ``orientations`` random orientations
  (seeded by ``seed``; the same set for every restitution). ``orientations=0`` drops the
  lump flat instead (base down, all four base spheres landing together).
* For comparison a sphere of the same volume (``compare_sphere``), whose H1 has the exact
  reference e_r² × drop height, e_r the restitution the clamped damped-Hertz law realises
  (:func:`realised_restitution`; docs/restitution.md).

The relation H1 = a·exp(b·e) is fitted (scipy ``curve_fit``, least squares on H1) to the mean
H1 per restitution, for the lump and for the sphere, with R² = 1 − SS_res/SS_tot.
"""
from __future__ import annotations

import math
import time
import warnings

import numpy as np
import pandas as pd

from ..clumps import SHAPES
from ..materials import COAL_STEEL, Interaction
from ..simulation import Simulation
from ._common import G, check_range, coal, figure, out_dir, table1, write_json

DROP_HEIGHT = 0.35  # m
DEFAULT_RESTITUTIONS = tuple(round(0.1 * k, 1) for k in range(1, 10))  # 0.1 … 0.9


def realised_restitution(e_in: float) -> float:
    """Restitution that the damped Hertz law with the no-attraction clamp realises for input
    ``e_in`` (docs/design.md §3.2; docs/restitution.md): the 1-DOF ODE m δ'' = −max(0, k δ^1.5 +
    c δ^¼ δ') solved to separation (scipy DOP853). Self-similar, so in units E* = R* = m* = v = 1."""
    from scipy.integrate import solve_ivp

    e_in = check_range("restitution", e_in, 1e-6, 1.0)
    if e_in == 1.0:
        return 1.0
    le = math.log(e_in)
    beta = abs(le / math.sqrt(le * le + math.pi * math.pi))
    k = 4.0 / 3.0
    c0 = 2.0 * math.sqrt(5.0 / 6.0) * beta * math.sqrt(2.0)

    def rhs(_t, y):
        d, dd = y
        if d <= 0.0:
            return [dd, 0.0]
        return [dd, -max(0.0, k * d**1.5 + c0 * d**0.25 * dd)]

    def separated(_t, y):
        return y[0]

    separated.terminal = True
    separated.direction = -1
    t_c = 3.0  # the Hertz contact time in these units is 2.87·(15/16)^0.4 ≈ 2.80
    sol = solve_ivp(rhs, (0.0, 50.0 * t_c), [1e-12, 1.0], method="DOP853", rtol=1e-10, atol=[1e-14, 1e-12],
                    events=separated, max_step=t_c / 200.0)
    return float(-sol.y_events[0][0][1])


def random_orientations(n: int, seed: int) -> np.ndarray:
    """``n`` uniformly random unit quaternions (w, x, y, z), reproducible from ``seed``."""
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1)[:, None]


def drop(restitution: float, shape: str = "pyramid", drop_height: float = DROP_HEIGHT, orientation=None,
         youngs_modulus: float | None = None, dt_fraction: float = 0.05, settle_time: float = 0.2) -> dict:
    """One drop; returns H1 (m) and the details (see the module docstring)."""
    sim = Simulation(dt_fraction=dt_fraction)
    table1(sim, youngs_modulus, coal_steel=Interaction(restitution, COAL_STEEL.sliding_friction,
                                                       COAL_STEEL.rolling_friction))
    sim.add_clumps([[0.0, 0.0, 0.0]], shape, orientations=orientation)
    low = float((sim.positions[:, 2] - sim.radii).min())
    sim.add_plane(point=(0.0, 0.0, low - drop_height), material="steel")
    z_touch = -drop_height  # centre height at the first touch (no spin before it)
    sim.run(duration=0.98 * math.sqrt(2.0 * drop_height / G))  # free fall, exact for the integrator
    touched_at = None
    z_max = -math.inf
    limit = sim.steps + int(math.ceil((0.05 * math.sqrt(2.0 * drop_height / G) + settle_time) / sim.dt))
    how = "no separation"
    h1 = math.nan
    while sim.steps < limit:
        sim.run(steps=1)
        touching = bool(sim.wall_contacts().any())
        z = float(sim.clump_positions[0, 2])
        w = float(sim.clump_velocities[0, 2])
        if touched_at is None:
            if touching:
                touched_at = sim.time
            continue
        z_max = max(z_max, z)
        if not touching and w > 0.0:
            h1 = z + w * w / (2.0 * G) - z_touch
            how = "apex of free flight"
            break
        if sim.time - touched_at > settle_time:
            break
    if touched_at is None:
        raise RuntimeError("the clump never reached the plane: raise settle_time")
    if how == "no separation":
        h1 = max(z_max - z_touch, 0.0)
    return {"H1": h1, "H1_over_drop": h1 / drop_height, "measured_by": how,
            "spin_after": float(np.linalg.norm(sim.clump_angular_velocities[0])), "dt": sim.dt}


def fit_exponential(e, h) -> dict:
    """Least-squares fit H = a·exp(b·e); returns a, b and R²."""
    from scipy.optimize import OptimizeWarning, curve_fit

    e = np.asarray(e, dtype=float)
    h = np.asarray(h, dtype=float)
    ok = h > 0
    b0, la0 = np.polyfit(e[ok], np.log(h[ok]), 1) if ok.sum() >= 2 else (1.0, math.log(max(h.mean(), 1e-9)))
    with warnings.catch_warnings():  # two points: no covariance, which is not used
        warnings.simplefilter("ignore", OptimizeWarning)
        (a, b), _ = curve_fit(lambda x, a, b: a * np.exp(b * x), e, h, p0=(math.exp(la0), b0), maxfev=20000)
    pred = a * np.exp(b * e)
    ss_res = float(np.sum((h - pred) ** 2))
    ss_tot = float(np.sum((h - h.mean()) ** 2))
    return {"a": float(a), "b": float(b), "r2": 1.0 - ss_res / ss_tot if ss_tot > 0 else math.nan}


def run_rebound(restitutions=DEFAULT_RESTITUTIONS, shape: str = "pyramid", orientations: int = 5,
                drop_height: float = DROP_HEIGHT, compare_sphere: bool = True, youngs_modulus: float | None = None,
                dt_fraction: float = 0.05, seed: int = 0, out=None) -> dict:
    """The drop test over ``restitutions``; returns ``{"table", "summary", "per_drop"}`` and, with
    ``out`` (a directory), writes ``rebound.csv`` (per restitution), ``rebound_drops.csv`` (per
    drop), ``rebound.json`` (fits and settings) and ``rebound.png``."""
    es = np.atleast_1d(np.asarray(restitutions, dtype=float))
    if es.size < 2:
        raise ValueError("restitutions must hold at least 2 values in (0, 1] (for the fit)")
    for e in es:
        check_range("restitutions", e, 1e-3, 1.0)
    if shape not in SHAPES:
        raise ValueError(f"shape must be one of {list(SHAPES)} (got {shape!r})")
    orientations = check_range("orientations", orientations, 0, 100, integer=True)
    drop_height = check_range("drop_height", drop_height, 0.01, 2.0)
    dt_fraction = check_range("dt_fraction", dt_fraction, 0.005, 0.3)
    seed = check_range("seed", seed, 0, 2**32 - 1, integer=True)
    mat = coal(youngs_modulus)
    t0 = time.perf_counter()
    quats = random_orientations(orientations, seed) if orientations else np.array([[1.0, 0.0, 0.0, 0.0]])
    landing = f"{orientations} random orientations (seed {seed})" if orientations else "flat (base down)"
    drops = []
    for e in es:
        for k, q in enumerate(quats):
            r = drop(e, shape, drop_height, q, mat.youngs_modulus, dt_fraction)
            drops.append({"shape": shape, "restitution": e, "orientation": k, **r})
        if compare_sphere:
            r = drop(e, "sphere", drop_height, None, mat.youngs_modulus, dt_fraction)
            drops.append({"shape": "sphere", "restitution": e, "orientation": 0, **r})
    per_drop = pd.DataFrame(drops)
    g = per_drop.groupby(["shape", "restitution"])["H1"]
    table = pd.DataFrame({"restitution": es})
    lump = g.mean().loc[shape].reindex(es).to_numpy()
    table[f"H1_{shape}_mean_m"] = lump
    table[f"H1_{shape}_std_m"] = g.std(ddof=0).loc[shape].reindex(es).to_numpy()
    fits = {shape: fit_exponential(es, lump)}
    table[f"H1_{shape}_fit_m"] = fits[shape]["a"] * np.exp(fits[shape]["b"] * es)
    if compare_sphere:
        sph = g.mean().loc["sphere"].reindex(es).to_numpy()
        e_r = np.array([realised_restitution(e) for e in es])
        table["H1_sphere_m"] = sph
        table["realised_restitution"] = e_r
        table["H1_sphere_analytic_m"] = e_r**2 * drop_height
        fits["sphere"] = fit_exponential(es, sph)
        table["H1_sphere_fit_m"] = fits["sphere"]["a"] * np.exp(fits["sphere"]["b"] * es)
    wall = time.perf_counter() - t0
    summary = {
        "test": "rebound (drop test)", "shape": shape, "drop_height_m": drop_height, "landing": landing,
        "H1_definition": "apex of the centre of mass after the first separation from the plane, above its "
                         "height at the first touch",
        "fit_form": "H1 = a*exp(b*e)", "fits": fits, "youngs_modulus_coal_Pa": mat.youngs_modulus,
        "dt_fraction_of_rayleigh": dt_fraction, "dt_s": {s: float(per_drop.loc[per_drop["shape"] == s, "dt"].iloc[0])
                                                         for s in per_drop["shape"].unique()},
        "coal_steel_friction": {"sliding": COAL_STEEL.sliding_friction, "rolling": COAL_STEEL.rolling_friction},
        "monotonic": bool(np.all(np.diff(lump) > 0)), "seed": seed, "wall_time_s": wall,
    }
    d = out_dir(out)
    if d is not None:
        table.to_csv(d / "rebound.csv", index=False, float_format="%.6g")
        per_drop.to_csv(d / "rebound_drops.csv", index=False, float_format="%.6g")
        write_json(d / "rebound.json", summary)
        _plot(d / "rebound.png", table, per_drop, summary, shape, drop_height)
    return {"table": table, "summary": summary, "per_drop": per_drop}


def _plot(path, table, per_drop, summary, shape, drop_height) -> None:
    fig = figure()
    ax = fig.add_subplot()
    es = table["restitution"].to_numpy()
    ee = np.linspace(es.min(), es.max(), 200)
    mm = 1e3
    d = per_drop[per_drop["shape"] == shape]
    ax.plot(d["restitution"], d["H1"] * mm, ".", color="tab:blue", alpha=0.35, label=f"{shape}: each drop")
    f = summary["fits"][shape]
    ax.errorbar(es, table[f"H1_{shape}_mean_m"] * mm, yerr=table[f"H1_{shape}_std_m"] * mm, fmt="o",
                color="tab:blue", capsize=3, label=f"{shape}: mean ± sd")
    ax.plot(ee, f["a"] * np.exp(f["b"] * ee) * mm, "-", color="tab:blue",
            label=f"fit {f['a'] * mm:.3g} mm·exp({f['b']:.3g} e), R² = {f['r2']:.4f}")
    if "sphere" in summary["fits"]:
        f = summary["fits"]["sphere"]
        ax.plot(es, table["H1_sphere_m"] * mm, "s", color="tab:orange", label="sphere (same volume)")
        ax.plot(ee, f["a"] * np.exp(f["b"] * ee) * mm, "-", color="tab:orange",
                label=f"fit {f['a'] * mm:.3g} mm·exp({f['b']:.3g} e), R² = {f['r2']:.4f}")
        ax.plot(es, table["H1_sphere_analytic_m"] * mm, "k:", label="sphere analytic e_r² H")
    ax.set_xlabel("coal–steel restitution e (input)")
    ax.set_ylabel("first rebound height H1 (mm)")
    ax.set_title(f"Drop test from {drop_height * mm:.0f} mm onto steel, E_coal = "
                 f"{summary['youngs_modulus_coal_Pa']:.3g} Pa", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=120)
