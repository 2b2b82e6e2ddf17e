"""Wall style ``cylinder``: a cylinder of ``radius`` about ``axis`` through ``point``, holding
particles ``inside`` or keeping them outside, bounded along its axis by ``bounds`` (m from
``point``)."""
from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import math

import numpy as np
from numba import njit

from ..contact import FASTMATH
from .motion import Motion, stack_rows

NAME = "cylinder"


@dataclass(eq=False)
class Cylinder:
    """Cylinder of ``radius`` (m) about ``axis`` through ``point``; particles ``inside`` or
    outside; ``bounds`` = axial extent (m, from ``point``)."""

    point: np.ndarray
    axis: np.ndarray
    radius: float
    inside: bool
    bounds: tuple[float, float]
    material: int
    motion: Motion
    name: str = ""

    def start_distance(self, pos: np.ndarray, t: float) -> np.ndarray:
        """Distance (m) of the centres ``pos`` (n, 3) from the surface at time ``t``, on the
        particles' side (negative on the wrong one); inf beyond the axial bounds."""
        rot, cen = self.motion.transform(t)
        ax = rot @ self.axis
        rel = pos - (cen + rot @ (self.point - self.motion.center))
        s = rel @ ax
        rho = np.linalg.norm(rel - np.outer(s, ax), axis=1)
        dist = (self.radius - rho) if self.inside else (rho - self.radius)
        return np.where((s >= self.bounds[0]) & (s <= self.bounds[1]), dist, np.inf)

    def extent_points(self, t: float) -> np.ndarray:
        """Points (k, 3) m that the domain must hold: none (its extent may be unbounded)."""
        return np.zeros((0, 3))


CylinderArrays = namedtuple("CylinderArrays", ["body", "point", "axis", "radius", "inside", "bounds", "mat"])
CylinderArrays.__doc__ = """Cylinders, packed: body index, reference point (m) and unit axis, radius (m), 1 if the
particles are inside, axial bounds (m, from the point), material index."""
Arrays = CylinderArrays  # (named as its class: numba's cache pickles the class by reference)
Spec = Cylinder


def pack(walls: list[Cylinder], body, margin: float) -> Arrays:
    """Pack ``walls`` (in order); ``body(motion)`` numbers each wall's body."""
    return Arrays(np.array([body(w.motion) for w in walls], np.int64),
                  stack_rows((w.point for w in walls), 3), stack_rows((w.axis for w in walls), 3),
                  np.array([w.radius for w in walls], float),
                  np.array([int(w.inside) for w in walls], np.int64),
                  stack_rows((w.bounds for w in walls), 2),
                  np.array([w.material for w in walls], np.int64))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def gap(world, radius, inside, bounds, k, x, y, z):
    """Distance (m) of the point (x, y, z) from cylinder ``k``'s surface, positive on the
    particles' side, and the unit normal pointing to that side: ``(dist, nx, ny, nz)``;
    ``dist`` is infinite beyond the axial ``bounds`` and on the axis. ``world`` holds the
    cylinders' point and axis in the world frame at this step
    (:func:`dem.walls.kernels.world_frames`)."""
    ux, uy, uz = world[k, 3], world[k, 4], world[k, 5]
    rx, ry, rz = x - world[k, 0], y - world[k, 1], z - world[k, 2]
    s = rx * ux + ry * uy + rz * uz
    if s < bounds[k, 0] or s > bounds[k, 1]:
        return np.inf, 0.0, 0.0, 0.0
    rx -= s * ux
    ry -= s * uy
    rz -= s * uz
    rho = math.sqrt(rx * rx + ry * ry + rz * rz)
    if rho == 0.0:
        return np.inf, 0.0, 0.0, 0.0
    if inside[k]:
        return radius[k] - rho, -rx / rho, -ry / rho, -rz / rho
    return rho - radius[k], rx / rho, ry / rho, rz / rho
