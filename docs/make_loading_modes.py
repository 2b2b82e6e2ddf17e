"""Make docs/loading_modes.png: the two loading modes, front and top views of the drum.

    /work/venv/bin/python docs/make_loading_modes.py [out.png]

Everything drawn comes from dem.shearer.geometry (rotation_sign, vane_hand, drum_mesh),
so the picture shows the convention the code uses.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from dem.shearer.config import resolve  # noqa: E402
from dem.shearer.geometry import angular_velocity, drum_mesh, rotation_sign, vane_hand  # noqa: E402


def _front(ax, cfg) -> None:
    """x–z, looking along +y (from the conveyor into the face)."""
    xc, _, zc = cfg.drum_center
    Ry, Rg, Rc = cfg.drum.vane_diameter / 2, cfg.drum.barrel_diameter / 2, cfg.cutting_radius
    lo, hi = cfg.coal_wall_bounds
    ax.add_patch(Rectangle((lo[0], 0), 1.2, hi[2], facecolor="0.25", hatch="//", edgecolor="0.5", alpha=0.8))
    ax.text(lo[0] + 0.55, hi[2] * 0.55, "uncut coal", color="w", ha="center", fontsize=9)
    ax.add_patch(Rectangle((xc - 1.2, -0.06), 2.4 + lo[0] + 1.2 - xc, 0.06, color="0.6"))
    ax.add_patch(Circle((xc, zc), Rc, fill=False, ls=":", color="k"))
    ax.add_patch(Circle((xc, zc), Ry, facecolor=(0.95, 0.75, 0.6), edgecolor=(0.8, 0.33, 0.1)))
    ax.add_patch(Circle((xc, zc), Rg, facecolor=(0.8, 0.33, 0.1)))
    w = angular_velocity(cfg)
    s = rotation_sign(cfg.loading_mode)
    # surface velocity arrows at the face side, top, back and bottom: v = ω × r
    for psi in np.radians([0, 90, 180, 270]):
        r = Ry * np.array([math.sin(psi), 0.0, math.cos(psi)])
        v = np.cross(w, r)
        v = 0.28 * v / np.linalg.norm(v)
        ax.annotate("", xy=(xc + r[0] + v[0], zc + r[2] + v[2]), xytext=(xc + r[0], zc + r[2]),
                    arrowprops=dict(arrowstyle="-|>", color="k", lw=1.6))
    ax.annotate("haulage +x", xy=(xc + 0.7, zc + Rc + 0.17), xytext=(xc - 0.35, zc + Rc + 0.17),
                arrowprops=dict(arrowstyle="-|>", color="tab:blue", lw=1.6), va="center", color="tab:blue")
    side = "UP" if s < 0 else "DOWN"
    ax.set_title(f"{cfg.loading_mode}: ω = {w[1]:+.2f} rad/s ŷ (s = {s:+d})\nthe face side (+x) moves {side}",
                 fontsize=10)
    ax.set_xlim(xc - 1.0, lo[0] + 1.0)
    ax.set_ylim(-0.1, zc + Rc + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (haulage) m")
    ax.set_ylabel("z m")


def _top(ax, cfg) -> None:
    """x–y, looking down: the vanes' hand and the conveying direction."""
    dm = drum_mesh(cfg)
    p = dm.vertices[dm.triangles]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    zc = cfg.drum_center[2]
    up = (n[:, 2] > 0.0) & (p[:, :, 2].mean(axis=1) > zc)  # the upper half, seen from above
    comp = np.array(dm.component_names)[dm.component]
    base = np.where(np.char.startswith(comp, "vane")[:, None], [0.8, 0.33, 0.1], [0.55, 0.55, 0.6])
    shade = 0.35 + 0.65 * np.abs(n[:, 2])
    order = np.argsort(p[:, :, 2].mean(axis=1))  # lowest first
    order = order[up[order]]
    colours = base[order] * shade[order, None]
    ax.add_collection(PolyCollection(p[order][:, :, :2], facecolors=colours, edgecolors=colours, linewidths=0.3))
    c = cfg.conveyor
    ax.add_patch(Rectangle((-1.0, -c.gap - c.width), 2.0, c.width, color=(0.3, 0.55, 0.3), alpha=0.7))
    ax.text(0.0, -c.gap - 0.5 * c.width, "conveyor (−y)", ha="center", va="center", color="w")
    ax.axhline(0.0, color="k", lw=0.8, ls="--")
    ax.text(0.62, 0.02, "face y = 0", fontsize=8)
    w = angular_velocity(cfg)
    xc = cfg.drum_center[0]
    top_v = np.cross(w, [0.0, 0.0, cfg.drum.vane_diameter / 2])  # velocity of the drum's top
    ax.annotate("", xy=(xc + 0.3 * np.sign(top_v[0]), cfg.drum.width + 0.12), xytext=(xc, cfg.drum.width + 0.12),
                arrowprops=dict(arrowstyle="-|>", color="k", lw=1.6))
    ax.text(xc + 0.33 * np.sign(top_v[0]), cfg.drum.width + 0.12, "top of drum", va="center",
            ha="left" if top_v[0] > 0 else "right", fontsize=8)
    ax.annotate("", xy=(0.75, -0.05), xytext=(0.75, 0.6),
                arrowprops=dict(arrowstyle="-|>", color="tab:red", lw=2.5))
    ax.text(0.78, 0.3, "coal conveyed\ntowards −y", color="tab:red", fontsize=9, va="center")
    ax.set_title(f"{vane_hand(cfg.loading_mode)}-hand vanes (seen from above)", fontsize=10)
    ax.set_xlim(-1.0, 1.2)
    ax.set_ylim(-c.gap - c.width - 0.05, cfg.drum.width + 0.25)
    ax.set_aspect("equal")
    ax.set_xlabel("x (haulage) m")
    ax.set_ylabel("y (drum axis, into the coal) m")


def main(out: str | Path = Path(__file__).with_name("loading_modes.png")) -> Path:
    fig, axes = plt.subplots(2, 2, figsize=(12, 10), gridspec_kw={"height_ratios": [1.0, 1.25]})
    for col, mode in enumerate(("ejection", "pushing")):
        cfg = resolve("paper", loading_mode=mode)
        _front(axes[0, col], cfg)
        _top(axes[1, col], cfg)
    fig.suptitle("Loading modes (paper drum, Dy = 0.9 m, α = 15°, Z = 3): front view looking along +y "
                 "(from the conveyor into the face), top view", fontsize=11)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(main(*sys.argv[1:]))
