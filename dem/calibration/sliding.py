"""Tilted-plane test: the critical angle at which a coal particle resting on a steel plate
starts to move, and how it moves (roll, slide or tip), per particle shape.

Each shape (``sphere`` — the ball —, ``pyramid``, ``straight``, ``square``; volume-equivalent
radius 15 mm, Table 1 coal on steel) is placed at rest on the plane z = 0 in its shape-frame
orientation (pyramid base down; straight with its row of three spheres along x, the tilt
direction, so that it cannot roll; square flat), settles for ``settle`` s, and then gravity is
turned in the x–z plane, g = g(sin θ, 0, −cos θ), with θ ramped at ``rate`` (2 °/s) — the plane
stays put, which is the same as tilting it. θ is updated every millisecond of simulated time.

The onset is the first instant at which the centre's speed exceeds ``v_threshold``
(10 µm/s; at rest the elastic creep of the tangential and rolling springs under the growing
load moves the centre at ~3e-8 m/s at 5 °/s, proportional to the rate); θ_c is the tilt then.
With the acceleration growing from zero at the true onset the speed reaches the threshold
after about √(2 v_threshold / (g θ')), so θ_c is late by ≈ 0.015° at the defaults (2 °/s).
Then θ is held for ``confirm`` s and the
mode is read from the velocity of the contact points, v_c = V + ω × (p − X) (p the lowest
point of each member touching the plane): rolling/tipping when the contact points are
nearly at rest (|v_c| < 0.2 |V|) while the centre moves, sliding otherwise.

What the model predicts (docs/design.md §3.2): a ball is held by the rolling torque of EPSD2, capped
at μr R* Fn with R* = R at a wall; with the friction force F = m g sin θ needed to keep it
from sliding, the torque balance F R ≤ μr R m g cos θ gives tan θ_c = μr: 2.86° for μr = 0.05.
A multi-sphere particle cannot roll on several contacts at once; it slides when tan θ = μs
(27.0° for μs = 0.51) unless it tips first, at tan θ_tip = (horizontal distance from the centre
of mass to the downhill edge of its contacts) / (its height above the plate) — computed here
from the geometry. The implied coefficient is tan θ_c: μr for a roll, μs for a slide.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pandas as pd

from ..clumps import SHAPES
from ..materials import COAL_STEEL
from ..simulation import Simulation
from ._common import G, check_range, coal, figure, out_dir, table1, write_json

ROLL_RATIO = 0.2  # contact-point speed / centre speed below which the motion is a roll (or a tip)


def _contact_kinematics(sim):
    """Centre velocity, contact-point velocities (k,3) and positions of the clump's members on
    the plane."""
    pos, rad = sim.positions, sim.radii
    on = sim.wall_contacts() > 0
    if not on.any():  # airborne or just lost contact: use the lowest member
        on = (pos[:, 2] - rad) == (pos[:, 2] - rad).min()
    p = pos[on] - rad[on, None] * np.array([0.0, 0.0, 1.0])
    X, V, W = sim.clump_positions[0], sim.clump_velocities[0], sim.clump_angular_velocities[0]
    return V, V + np.cross(W, p - X), p


def tip_angle(shape: str) -> float:
    """Tilt (°) at which ``shape``, resting in its shape-frame orientation on a plane, tips over
    its downhill (+x) contacts: statics of a rigid body, inf if it cannot tip (a ball rolls)."""
    if shape == "sphere":
        return math.inf
    sim = Simulation()
    sim.add_clumps([[0.0, 0.0, 0.0]], shape)
    pos, rad = sim.positions, sim.radii
    low = pos[:, 2] - rad
    z0 = low.min()
    feet = pos[np.isclose(low, z0, atol=1e-9 * rad.max())]
    X = sim.clump_positions[0]
    return math.degrees(math.atan2(feet[:, 0].max() - X[0], X[2] - z0))


def tilt(shape: str, rate: float = 2.0, max_angle: float = 45.0, youngs_modulus: float | None = None,
         dt_fraction: float = 0.2, v_threshold: float = 1e-5, settle: float = 0.05, confirm: float = 0.1,
         interaction=COAL_STEEL, start_angle: float = 0.0) -> dict:
    """Ramp the tilt for one particle (see the module docstring); returns θ_c (°) and the mode."""
    th0 = math.radians(start_angle)
    sim = Simulation(gravity=(G * math.sin(th0), 0.0, -G * math.cos(th0)), dt_fraction=dt_fraction)
    table1(sim, youngs_modulus, coal_steel=interaction)
    sim.add_clumps([[0.0, 0.0, 0.0]], shape)
    low = float((sim.positions[:, 2] - sim.radii).min())
    sim.add_plane(point=(0.0, 0.0, low), material="steel")
    sim.run(duration=settle)
    chunk = max(1, int(round(1e-3 / sim.dt)))
    t0 = sim.time
    theta = 0.0
    onset = None
    while True:
        theta = min(th0 + math.radians(rate) * (sim.time - t0), math.radians(max_angle))
        sim.gravity[:] = (G * math.sin(theta), 0.0, -G * math.cos(theta))
        sim.run(steps=chunk)
        V = sim.clump_velocities[0]
        if math.hypot(V[0], V[1]) > v_threshold:
            onset = math.degrees(theta)
            break
        if theta >= math.radians(max_angle):
            break
    if onset is None:
        return {"shape": shape, "critical_angle_deg": math.nan, "mode": "none", "slip_ratio": math.nan,
                "speed_after_confirm": 0.0, "simulated_s": sim.time, "steps": sim.steps, "dt": sim.dt}
    sim.run(duration=confirm)
    V, vc, _ = _contact_kinematics(sim)
    speed = float(np.linalg.norm(V))
    ratio = float(np.linalg.norm(vc, axis=1).mean() / speed) if speed > 0 else math.nan
    mode = "slide" if ratio >= ROLL_RATIO else ("roll" if shape == "sphere" else "tip")
    return {"shape": shape, "critical_angle_deg": onset, "mode": mode, "slip_ratio": ratio,
            "speed_after_confirm": speed, "simulated_s": sim.time, "steps": sim.steps, "dt": sim.dt}


def run_sliding(shapes=SHAPES, rate: float = 2.0, max_angle: float = 45.0, youngs_modulus: float | None = None,
                dt_fraction: float = 0.2, v_threshold: float = 1e-5, start_angle: float = 0.0, seed: int = 0,
                out=None) -> dict:
    """The tilted-plane test for each of ``shapes``; returns ``{"table", "summary"}`` and, with
    ``out``, writes ``sliding.csv``, ``sliding.json`` and ``sliding.png``. ``start_angle`` (°,
    default 0): the tilt the ramp starts from (a shortcut for tests; an onset found at the start
    angle itself means it was started too high). Deterministic (nothing random; ``seed`` is
    recorded for uniformity)."""
    shapes = [shapes] if isinstance(shapes, str) else list(shapes)
    if not shapes or any(s not in SHAPES for s in shapes):
        raise ValueError(f"shapes must be a non-empty list from {list(SHAPES)} (got {shapes!r})")
    rate = check_range("rate", rate, 0.01, 20.0)
    max_angle = check_range("max_angle", max_angle, 1.0, 80.0)
    start_angle = check_range("start_angle", start_angle, 0.0, max_angle)
    dt_fraction = check_range("dt_fraction", dt_fraction, 0.005, 0.3)
    v_threshold = check_range("v_threshold", v_threshold, 1e-7, 0.1)
    seed = check_range("seed", seed, 0, 2**32 - 1, integer=True)
    mat = coal(youngs_modulus)
    mu_s, mu_r = COAL_STEEL.sliding_friction, COAL_STEEL.rolling_friction
    slide_deg, roll_deg = math.degrees(math.atan(mu_s)), math.degrees(math.atan(mu_r))
    t0 = time.perf_counter()
    rows = []
    for s in shapes:
        tw = time.perf_counter()
        r = tilt(s, rate, max_angle, mat.youngs_modulus, dt_fraction, v_threshold, start_angle=start_angle)
        tip = tip_angle(s)
        if s == "sphere":
            pred, pred_mode = roll_deg, "roll"
        else:
            pred, pred_mode = (slide_deg, "slide") if slide_deg < tip else (tip, "tip")
        tan_c = math.tan(math.radians(r["critical_angle_deg"]))
        rows.append({**r, "predicted_angle_deg": pred, "predicted_mode": pred_mode, "tip_angle_deg": tip,
                     "implied_mu_s": tan_c if r["mode"] == "slide" else math.nan,
                     "implied_mu_r": tan_c if r["mode"] == "roll" else math.nan,
                     "input_mu_s": mu_s, "input_mu_r": mu_r, "wall_time_s": time.perf_counter() - tw})
    table = pd.DataFrame(rows)
    summary = {
        "test": "sliding (tilted plane)", "rate_deg_per_s": rate, "start_angle_deg": start_angle, "v_threshold_m_s": v_threshold,
        "ramp_lag_deg": rate * math.sqrt(2.0 * v_threshold / (G * math.radians(rate))),
        "youngs_modulus_coal_Pa": mat.youngs_modulus, "dt_fraction_of_rayleigh": dt_fraction,
        "input": {"mu_s": mu_s, "mu_r": mu_r, "atan_mu_s_deg": slide_deg, "atan_mu_r_deg": roll_deg},
        "results": {r["shape"]: {"angle_deg": r["critical_angle_deg"], "mode": r["mode"],
                                 "predicted_deg": r["predicted_angle_deg"], "predicted_mode": r["predicted_mode"]}
                    for r in rows},
        "seed": seed, "wall_time_s": time.perf_counter() - t0,
    }
    d = out_dir(out)
    if d is not None:
        table.to_csv(d / "sliding.csv", index=False, float_format="%.6g")
        write_json(d / "sliding.json", summary)
        _plot(d / "sliding.png", table, summary)
    return {"table": table, "summary": summary}


def _plot(path, table, summary) -> None:
    fig = figure(6.0, 4.0)
    ax = fig.add_subplot()
    x = np.arange(len(table))
    colours = {"roll": "tab:orange", "slide": "tab:blue", "tip": "tab:green", "none": "grey"}
    ax.bar(x, table["critical_angle_deg"], color=[colours[m] for m in table["mode"]], width=0.6)
    for xi, (a, m) in enumerate(zip(table["critical_angle_deg"], table["mode"])):
        ax.text(xi, (a if np.isfinite(a) else 0) + 0.6, f"{a:.2f}° {m}", ha="center", fontsize=8)
    inp = summary["input"]
    ax.axhline(inp["atan_mu_s_deg"], color="tab:blue", ls="--", lw=1,
               label=f"atan μs = {inp['atan_mu_s_deg']:.2f}° (μs = {inp['mu_s']:g})")
    ax.axhline(inp["atan_mu_r_deg"], color="tab:orange", ls="--", lw=1,
               label=f"predicted rolling, atan μr = {inp['atan_mu_r_deg']:.2f}° (μr = {inp['mu_r']:g})")
    ax.set_xticks(x, [s if s != "sphere" else "ball" for s in table["shape"]])
    ax.set_ylabel("critical tilt θc (°)")
    ax.set_ylim(0, max(35.0, float(np.nanmax(table["critical_angle_deg"])) + 5))
    ax.set_title(f"Coal on steel, tilt ramp {summary['rate_deg_per_s']:g}°/s, "
                 f"E_coal = {summary['youngs_modulus_coal_Pa']:.3g} Pa", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    fig.savefig(path, dpi=120)
