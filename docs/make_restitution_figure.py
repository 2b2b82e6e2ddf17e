"""Realised vs input restitution of the Hertz–Mindlin law with the no-attraction clamp.

Writes ``docs/restitution.png`` and prints the Markdown table of ``docs/restitution.md``.
DEM: an Al-oxide sphere (R = 2.5 mm) dropped at 3.9 m/s on a rigid plane (Chung & Ooi
test 3), dt = 5 % of the Rayleigh time. ODE: m* δ'' = −max(0, kδ^1.5 + c(δ)δ') solved
with scipy (the result depends on e_in only). Run from the repository root:

    python docs/make_restitution_figure.py
"""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "dem"))
import chung_ooi_helpers as H  # noqa: E402

DT_FRACTION = 0.05
E_TABLE = [round(0.1 * k, 1) for k in range(1, 11)]


def dem_restitution(e_in: float) -> float:
    s = H.sphere_plane(H.MATERIALS["al_oxide"], e_in, 0.0, 0.0025, 3.9, dt_fraction=DT_FRACTION)
    r = H.run_impact(s)
    return float(r.v1[0, 2] / 3.9)


def main() -> None:
    numba.set_num_threads(1)
    rows = [(e, dem_restitution(e), H.restitution_ode(e)) for e in E_TABLE]
    grid = np.linspace(0.02, 1.0, 50)
    ode = [H.restitution_ode(float(e)) for e in grid]

    fig, ax = plt.subplots(figsize=(4.8, 4.4), dpi=150)
    ax.plot([0, 1], [0, 1], color="0.6", ls="--", lw=1, label="realised = input")
    ax.plot(grid, ode, color="C0", lw=1.5, label="ODE, damped Hertz with clamp")
    ax.plot([r[0] for r in rows], [r[1] for r in rows], "o", color="C3", ms=5, mfc="none",
            label=f"DEM (Al oxide on plane, dt = {DT_FRACTION:g} T_R)")
    ax.set_xlabel("input restitution e")
    ax.set_ylabel("realised restitution  v_out / v_in")
    ax.set_xlim(0, 1.02)
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("Hertz–Mindlin, no attraction: realised vs input e", fontsize=9)
    fig.tight_layout()
    out = ROOT / "docs" / "restitution.png"
    fig.savefig(out)
    print(f"wrote {out.relative_to(ROOT)}\n")
    print("| e input | DEM | ODE |")
    print("|---|---|---|")
    for e, d, o in rows:
        print(f"| {e:.1f} | {d:.4f} | {o:.4f} |")


if __name__ == "__main__":
    main()
