"""Wall style ``plane``: an infinite one-sided plane through ``point`` whose ``normal`` points
into the domain; a particle touches it while its centre lies within one radius of it (on
either side, so a particle pushed through by a jam is still pushed back)."""
from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..contact import FASTMATH
from .motion import Motion, stack_rows

NAME = "plane"


@dataclass(eq=False)
class Plane:
    """Infinite one-sided plane; ``normal`` points into the domain."""

    point: np.ndarray
    normal: np.ndarray
    material: int
    motion: Motion
    name: str = ""

    def start_distance(self, pos: np.ndarray, t: float) -> np.ndarray:
        """Signed distance (m) of the centres ``pos`` (n, 3) from the plane at time ``t``
        (negative behind it)."""
        rot, cen = self.motion.transform(t)
        return (pos - (cen + rot @ (self.point - self.motion.center))) @ (rot @ self.normal)

    def extent_points(self, t: float) -> np.ndarray:
        """Points (k, 3) m that the domain must hold: none (a plane is unbounded)."""
        return np.zeros((0, 3))


PlaneArrays = namedtuple("PlaneArrays", ["body", "point", "normal", "mat"])
PlaneArrays.__doc__ = """Planes, packed: body index, reference point (m) and unit normal, material index."""
Arrays = PlaneArrays  # (named as its class: numba's cache pickles the class by reference)
Spec = Plane


def pack(walls: list[Plane], body, margin: float) -> Arrays:
    """Pack ``walls`` (in order); ``body(motion)`` numbers each wall's body."""
    return Arrays(np.array([body(w.motion) for w in walls], np.int64),
                  stack_rows((w.point for w in walls), 3), stack_rows((w.normal for w in walls), 3),
                  np.array([w.material for w in walls], np.int64))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def gap(world, k, x, y, z):
    """Signed distance (m) of the point (x, y, z) from plane ``k`` (negative behind it) and the
    plane's unit normal: ``(dist, nx, ny, nz)``. ``world`` holds the planes' point and normal in
    the world frame at this step (:func:`dem.walls.kernels.world_frames`)."""
    nx, ny, nz = world[k, 3], world[k, 4], world[k, 5]
    return (x - world[k, 0]) * nx + (y - world[k, 1]) * ny + (z - world[k, 2]) * nz, nx, ny, nz
