"""The assembled shearer scene: named parts (triangle meshes with prescribed motion), the
coal-wall box, the metric regions; writing it (STL per part, three-view PNG, JSON) and
adding it to a :class:`dem.Simulation`.

Motion (docs/design.md §4): the drum turns at ``drum.rpm`` about its axis (sense from
:func:`dem.shearer.geometry.rotation_sign`) and hauls at ``haulage_speed`` along +x; the
ranging arm carries it, so it hauls too (no rotation) unless ``ranging_arm.hauls`` is
false; conveyor and floor are static. The coal wall is a region here (its bounds): the
bonded wall is built from particles by the coal-wall code.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry.mesh import MeshTopology
from ..walls import Motion
from .config import ShearerConfig
from .geometry import (
    AXIS,
    DrumMesh,
    angular_velocity,
    coal_wall_mesh,
    conveyor_mesh,
    cowl_mesh,
    drum_mesh,
    floor_mesh,
    haulage_velocity,
    ranging_arm_mesh,
    rotation_sign,
    static_extent_x,
    vane_hand,
)

__all__ = ["Motion", "Part", "Scene", "build_scene", "write_scene", "render_scene", "add_scene_to_simulation",
           "rotate_about_y"]


@dataclass(frozen=True)
class Part:
    """One named part: vertices (n, 3) m at t = 0, triangles (m, 3), motion; ``is_wall``
    false for regions drawn for reference only (the coal wall's box)."""

    name: str
    vertices: np.ndarray
    triangles: np.ndarray
    motion: Motion = field(default_factory=Motion.make)
    material: str = "steel"
    is_wall: bool = True

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box (lo, hi) at t = 0, m."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


@dataclass(frozen=True)
class Scene:
    """The assembled scene: its config, parts by name, the drum mesh with its labels, and
    the regions the metrics use (JSON-ready dicts, m)."""

    config: ShearerConfig
    parts: dict[str, Part]
    drum: DrumMesh
    regions: dict[str, dict[str, Any]]

    @property
    def walls(self) -> list[Part]:
        return [p for p in self.parts.values() if p.is_wall]

    def summary(self) -> dict[str, Any]:
        """Derived values and a per-part summary (JSON-ready)."""
        d = self.config.drum
        return {
            "barrel_diameter": d.barrel_diameter,
            "vane_height": d.vane_height,
            "lead": d.lead,
            "axial_pitch": d.axial_pitch,
            "hub_helix_angle_deg": d.hub_helix_angle,
            "vane_clearance_at_barrel": d.vane_clearance(),
            "cutting_radius": self.config.cutting_radius,
            "rotation_sign": rotation_sign(self.config.loading_mode),
            "vane_hand": vane_hand(self.config.loading_mode),
            "angular_velocity": self.parts["drum"].motion.angular_velocity.tolist(),
            "haulage_velocity": self.parts["drum"].motion.velocity.tolist(),
            "parts": {
                p.name: {"triangles": p.n_triangles, "bounds": [p.bounds[0].tolist(), p.bounds[1].tolist()],
                         "is_wall": p.is_wall, "center": p.motion.center.tolist(),
                         "velocity": p.motion.velocity.tolist(), "angular_velocity": p.motion.angular_velocity.tolist()}
                for p in self.parts.values()},
        }


def build_scene(config: ShearerConfig) -> Scene:
    """Build every part of the scene of a resolved ``config`` at t = 0."""
    cfg = config
    drum = drum_mesh(cfg)
    center, haul = cfg.drum_center, haulage_velocity(cfg)
    drum_motion = Motion.make(center, haul, angular_velocity(cfg))
    arm_motion = Motion.make(center, haul if cfg.ranging_arm.hauls else None)
    parts: dict[str, Part] = {"drum": Part("drum", drum.vertices, drum.triangles, drum_motion)}
    statics = [("ranging_arm", ranging_arm_mesh(cfg), arm_motion),
               ("conveyor", conveyor_mesh(cfg), Motion.make()),
               ("floor", floor_mesh(cfg), Motion.make())]
    if cfg.cowl.enabled:  # carried by the ranging arm
        statics.insert(1, ("cowl", cowl_mesh(cfg), arm_motion))
    for name, (v, t), motion in statics:
        topo = MeshTopology(v, t, name=name)  # validated, welded
        parts[name] = Part(name, topo.vertices, topo.triangles, motion)
    v, t = coal_wall_mesh(cfg)
    parts["coal_wall"] = Part("coal_wall", v, t, Motion.make(), material="coal", is_wall=False)
    return Scene(cfg, parts, drum, _regions(cfg))


def _regions(cfg: ShearerConfig) -> dict[str, dict[str, Any]]:
    c, d = cfg.conveyor, cfg.drum
    x0, x1 = static_extent_x(cfg)
    h = cfg.zones.conveyor_height
    lo, hi = cfg.coal_wall_bounds
    return {
        "coal_wall": {"lo": list(lo), "hi": list(hi), "n_sections": cfg.zones.n_sections,
                      "section_depth": cfg.coal_wall.depth / cfg.zones.n_sections},
        "conveyor": {"lo": [x0, -c.gap - c.width, 0.0], "hi": [x1, -c.gap, h]},
        "gap": {"lo": [x0, -c.gap, 0.0], "hi": [x1, 0.0, h]},
        "drum_track": {"y": [0.0, d.width], "behind_drum_axis": True,
                       "note": "the cut slot: y in [0, B], x <= the drum axis x(t) = haulage_velocity·t"},
        "blade_envelope": {"center": list(cfg.drum_center), "axis": AXIS.tolist(),
                           "r": [0.5 * d.barrel_diameter, 0.5 * d.vane_diameter],
                           "y": [0.0, d.width - d.end_plate_thickness], "moves_with": "drum"},
        "cutting_circle": {"center": list(cfg.drum_center), "radius": cfg.cutting_radius, "y": [0.0, d.width],
                           "moves_with": "drum"},
    }


# --------------------------------------------------------------------------- output

_COLOURS = {"drum": (0.80, 0.33, 0.10), "ranging_arm": (0.35, 0.45, 0.60), "conveyor": (0.30, 0.55, 0.30),
            "floor": (0.70, 0.70, 0.70), "coal_wall": (0.10, 0.10, 0.10), "cowl": (0.55, 0.40, 0.60)}

# view name -> (horizontal axis, vertical axis, viewing direction, axis labels)
_VIEWS = {
    "front (x–z, looking along +y into the face)": (0, 2, np.array([0.0, 1.0, 0.0]), ("x (haulage) m", "z m")),
    "side (y–z, looking along −x)": (1, 2, np.array([-1.0, 0.0, 0.0]), ("y (into the coal) m", "z m")),
    "top (x–y, looking down)": (0, 1, np.array([0.0, 0.0, -1.0]), ("x (haulage) m", "y m")),
}


def _part_polys(part: Part, i: int, j: int, view: np.ndarray, alpha: float):
    """Projected triangles (m, 3, 2), RGBA colours shaded by facing, and depth along ``view``."""
    p = part.vertices[part.triangles]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    shade = 0.35 + 0.65 * np.abs(n @ view)
    base = np.array(_COLOURS.get(part.name, (0.5, 0.5, 0.5)))
    rgb = np.clip(base[None, :] * shade[:, None] + 0.15 * (1 - shade[:, None]), 0, 1)
    rgba = np.concatenate([rgb, np.full((rgb.shape[0], 1), alpha)], axis=1)
    return p[:, :, [i, j]], rgba, p.mean(axis=1) @ view


def render_scene(scene: Scene, path: str | os.PathLike) -> Path:
    """Three views (front x–z, side y–z, top x–y) of the scene's triangles, depth-sorted
    and shaded by facing, parts coloured; parts wholly between the viewer and the drum
    (e.g. conveyor and arm in the front view) are drawn see-through, the coal wall as a
    dashed outline; dimensions in the title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Rectangle

    cfg = scene.config
    d = cfg.drum
    allv = np.concatenate([p.vertices for p in scene.parts.values()])
    span = allv.max(axis=0) - allv.min(axis=0)
    fig = plt.figure(figsize=(16, 10))
    gs = fig.add_gridspec(2, 2, height_ratios=[span[2] + 0.1, max(span[1], span[2]) + 0.1],
                          width_ratios=[span[1] + 0.1, span[0] + 0.1])
    axes = [fig.add_subplot(gs[0, :]), fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[1, 1])]
    solid = [p for p in scene.parts.values() if p.is_wall]
    drum = scene.parts["drum"]
    for ax, (title, (i, j, view, labels)) in zip(axes, _VIEWS.items()):
        drum_near = float((drum.vertices @ view).min())
        behind, front = [], []
        for part in solid:
            in_front = part.name != "drum" and float((part.vertices @ view).max()) < drum_near
            (front if in_front else behind).append(_part_polys(part, i, j, view, 0.25 if in_front else 1.0))
        for group in (behind, front):
            if not group:
                continue
            P = np.concatenate([g[0] for g in group])
            C = np.concatenate([g[1] for g in group])
            D = np.concatenate([g[2] for g in group])
            order = np.argsort(-D, kind="stable")  # far (large depth along the view) first
            ax.add_collection(PolyCollection(P[order], facecolors=C[order], edgecolors="none",
                                             antialiased=False))
        lo, hi = scene.parts["coal_wall"].bounds
        ax.add_patch(Rectangle((lo[i], lo[j]), hi[i] - lo[i], hi[j] - lo[j], fill=False, ls="--",
                               lw=1.2, color=_COLOURS["coal_wall"]))
        ax.set_xlim(allv[:, i].min() - 0.05, allv[:, i].max() + 0.05)
        ax.set_ylim(allv[:, j].min() - 0.05, allv[:, j].max() + 0.05)
        ax.set_aspect("equal")
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_title(title, fontsize=10)
        ax.grid(True, lw=0.3, alpha=0.5)
    # rotation and haulage arrows on the front view
    ax = axes[0]
    xc, _, zc = cfg.drum_center
    R = cfg.cutting_radius * 1.12
    th = np.linspace(math.radians(60), math.radians(-60), 40)  # face side, top to bottom
    if rotation_sign(cfg.loading_mode) < 0:  # ejection: the face side moves up
        th = th[::-1]
    ax.plot(xc + R * np.cos(th), zc + R * np.sin(th), color="k", lw=1.2)
    ax.annotate("", xy=(xc + R * np.cos(th[-1]), zc + R * np.sin(th[-1])),
                xytext=(xc + R * np.cos(th[-3]), zc + R * np.sin(th[-3])),
                arrowprops=dict(arrowstyle="-|>", color="k", lw=1.2))
    ax.annotate("haulage", xy=(xc + 0.6 * R, zc + 1.08 * R), xytext=(xc - 0.5 * R, zc + 1.08 * R),
                arrowprops=dict(arrowstyle="-|>", color="k"), va="center", fontsize=8)
    names = [n for n in ("drum", "ranging_arm", "cowl", "conveyor", "floor") if n in scene.parts]
    handles = [Rectangle((0, 0), 1, 1, color=_COLOURS[n]) for n in names]
    handles.append(Rectangle((0, 0), 1, 1, fill=False, ls="--"))
    axes[0].legend(handles, [n.replace("_", " ") for n in names] + ["coal wall (bounds)"],
                   loc="upper right", fontsize=8)
    w = np.array(drum.motion.angular_velocity)
    fig.suptitle(
        f"shearer scene '{cfg.preset}', {cfg.loading_mode} ({vane_hand(cfg.loading_mode)}-hand vanes, "
        f"ω = {w[1]:+.3f} rad/s ŷ, {d.rpm:g} rpm; haulage {cfg.haulage_speed:g} m/min along +x)\n"
        f"Dy = {d.vane_diameter:g} m, B = {d.width:g} m, Dg = {d.barrel_diameter:.3f} m (Dg/Dy = "
        f"{d.barrel_ratio:g}), α = {d.helical_angle:g}°, Z = {d.n_vanes}, S = {d.lead:.3f} m, "
        f"t = {d.vane_thickness:g} m, picks +{cfg.picks.protrusion:g} m; coal wall {cfg.coal_wall.length:g} × "
        f"{cfg.coal_wall.depth:g} × {cfg.coal_wall.height:g} m; conveyor gap {cfg.conveyor.gap:g} m, "
        f"sidewall {cfg.conveyor.sidewall_height:g} m", fontsize=11)
    path = Path(path)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def write_scene(scene: Scene, out_dir: str | os.PathLike, png: bool = True) -> dict[str, Path]:
    """Write ``<part>.stl`` (binary) for every part, ``scene.json`` (the resolved config,
    derived values, part summary) and ``scene.png`` to ``out_dir``; returns the paths."""
    from ..io.stl import atomic_write, write_stl

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    for part in scene.parts.values():
        path = out / f"{part.name}.stl"
        write_stl(path, part.vertices, part.triangles, binary=True, name=f"drumopt shearer {part.name}")
        written[part.name] = path
    doc = {"config": scene.config.to_dict(), "derived": scene.summary(), "regions": scene.regions}
    with atomic_write(out / "scene.json", "w") as f:
        json.dump(doc, f, indent=2)
    written["scene.json"] = out / "scene.json"
    if png:
        written["scene.png"] = render_scene(scene, out / "scene.png")
    return written


def rotate_about_y(v: np.ndarray, center: np.ndarray, phi: float) -> np.ndarray:
    """Points ``v`` (n, 3) m turned by ``phi`` (rad) about the y axis through ``center`` (m)."""
    c, s = math.cos(phi), math.sin(phi)
    r = v - center
    out = r.copy()
    out[:, 0] = c * r[:, 0] + s * r[:, 2]
    out[:, 2] = -s * r[:, 0] + c * r[:, 2]
    return out + center


def add_scene_to_simulation(sim, scene: Scene, floor: str = "mesh", drum_phase: float | None = None
                            ) -> dict[str, int]:
    """Add the scene's walls to ``sim`` (a :class:`dem.Simulation`) with their motion;
    returns ``{part name: wall id}``. ``floor="plane"`` adds the floor as an analytic plane
    z = 0 (named "floor") instead of its mesh; ``drum_phase`` (rad) turns the drum about its
    axis from its built position (the shearer run's start phase). The coal wall (a region)
    is not added. This is the one function that puts the scene into a simulation: the
    shearer run (:mod:`dem.shearer.run`) builds its walls with it."""
    if floor not in ("mesh", "plane"):
        raise ValueError(f"floor must be 'mesh' or 'plane', got {floor!r}")
    ids: dict[str, int] = {}
    for part in scene.walls:
        m = part.motion
        if part.name == "floor" and floor == "plane":
            ids[part.name] = sim.add_plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), material=part.material,
                                           name="floor")
            continue
        v = part.vertices
        if part.name == "drum" and drum_phase is not None:
            v = rotate_about_y(v, m.center, drum_phase)
        ids[part.name] = sim.add_mesh(v, part.triangles, material=part.material,
                                      center=m.center, velocity=m.velocity,
                                      angular_velocity=m.angular_velocity, name=part.name)
    return ids
