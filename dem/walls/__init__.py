"""Walls: rigid bodies with prescribed motion (translation of a centre + rotation about it),
each of one *style* — an analytic plane, a cylinder, a triangle mesh.

A style is one module of this package and follows one protocol:

- ``NAME`` (the field of :data:`WallArrays` that holds its walls) and ``Spec``, the
  dataclass a :class:`dem.Simulation` keeps for each wall of the style, with
  ``start_distance(pos, t)`` (distance of particle centres from the wall at time t, m, on
  the particles' side; ``None`` when a style has no inside to start in) and
  ``extent_points(t)`` (points the run's domain must hold);
- ``Arrays`` (a namedtuple) and ``pack(walls, body, margin)``, which packs the style's specs
  into it, numbering each wall's body through ``body(motion)``;
- ``MAX_*`` constants and helpers its kernel needs (the mesh's cell grid, its scratch rows);
- its geometry kernels, numba functions inlined into the step: a plane's and a cylinder's
  ``gap`` (distance and normal of a point), a mesh's ``candidates`` and ``next_contact``
  (the triangles near a point, kept nearest first).

Each style has one section of the step kernel :func:`dem.engine.particle_forces`: a loop
over the style's walls that calls its geometry kernel and hands each contact to one function,
:func:`dem.walls.kernels.wall_contact` (history, contact law, force). The loop itself is not
a function of the style module: numba's inliner refuses a call of more than 30 arguments
(CPython passes those as ``*args``) and a loop with its contact needs ~30 arrays, and the
ways round it that were measured (tuples of arrays into the parallel loop, or plain, not
inlined, calls) made the step 1.1–14× slower and changed its rounding
(``benchmarks/engine_ab.py``).

The kernels number the wall objects style by style in :data:`STYLES` order, each style's
walls in order of addition (:func:`kernel_ids`). A new style is a new module, its entry in
:data:`STYLES` and its section (a few lines) of ``particle_forces``.
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from . import cylinder, mesh, plane
from .cylinder import Cylinder
from .mesh import Mesh
from .motion import Motion, stack_rows, unit3, vec3
from .plane import Plane

STYLES = (plane, cylinder, mesh)  # the kernels' order of wall objects

WallArrays = namedtuple("WallArrays", ["body_c0", "body_vel", "body_omega", *(s.NAME for s in STYLES)])
WallArrays.__doc__ = """All walls, packed for the kernels: each body's reference centre (B, 3 m), velocity
(m/s) and angular velocity (rad/s), then one field per style (its ``Arrays``)."""

__all__ = ["STYLES", "WallArrays", "Motion", "Plane", "Cylinder", "Mesh", "vec3", "unit3",
           "style_of", "kernel_ids", "kernel_labels", "pack_walls"]


def style_of(wall):
    """The style module of ``wall`` (a spec of one of :data:`STYLES`)."""
    for s in STYLES:
        if isinstance(wall, s.Spec):
            return s
    raise TypeError(f"not a wall of a known style: {type(wall).__name__}")


def kernel_ids(walls: list) -> np.ndarray:
    """The wall-object id the kernels give each of ``walls`` (in their order): style by style
    in :data:`STYLES` order, each style's walls in order of addition (:func:`pack_walls`)."""
    ids = np.empty(len(walls), np.int64)
    k = 0
    for s in STYLES:
        for w, wall in enumerate(walls):
            if isinstance(wall, s.Spec):
                ids[w] = k
                k += 1
    return ids


def kernel_labels(walls: list) -> list[tuple[str, object]]:
    """``(label, wall)`` in the kernels' wall-object order; a wall's label is its name, else its
    style and its index among that style's walls."""
    out = []
    for s in STYLES:
        ws = [w for w in walls if isinstance(w, s.Spec)]
        out += [(w.name or f"{s.NAME} {k}", w) for k, w in enumerate(ws)]
    return out


def pack_walls(walls: list, margin: float) -> WallArrays:
    """Pack wall specs into kernel arrays; ``margin`` (m) = largest particle radius + slack."""
    for w in walls:
        style_of(w)
    bodies: list[Motion] = []

    def body(m: Motion) -> int:
        bodies.append(m)
        return len(bodies) - 1

    packed = [s.pack([w for w in walls if isinstance(w, s.Spec)], body, margin) for s in STYLES]
    return WallArrays(stack_rows((b.center for b in bodies), 3), stack_rows((b.velocity for b in bodies), 3),
                      stack_rows((b.angular_velocity for b in bodies), 3), *packed)
