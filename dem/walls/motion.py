"""Prescribed rigid motion of a wall body, and the vector helpers the wall styles share."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def vec3(value, name: str) -> np.ndarray:
    """A finite 3-vector, or a clear error naming ``name``."""
    a = np.asarray(value, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers (got {value!r})")
    return a


def stack_rows(values, width: int, dtype=float) -> np.ndarray:
    """``values`` (vectors of ``width`` numbers each, or none) as a C-contiguous (n, width) array."""
    return np.ascontiguousarray(np.array(list(values), dtype).reshape(-1, width))


def unit3(value, name: str) -> np.ndarray:
    a = vec3(value, name)
    n = float(np.linalg.norm(a))
    if n == 0.0:
        raise ValueError(f"{name} must be a non-zero vector (got {value!r})")
    return a / n


@dataclass(eq=False)
class Motion:
    """Prescribed rigid motion: centre c(t) = center + velocity·t (m, m/s); rotation with
    constant ``angular_velocity`` (rad/s) about an axis through c(t)."""

    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def make(cls, center=None, velocity=None, angular_velocity=None) -> "Motion":
        return cls(
            vec3((0, 0, 0) if center is None else center, "center"),
            vec3((0, 0, 0) if velocity is None else velocity, "velocity"),
            vec3((0, 0, 0) if angular_velocity is None else angular_velocity, "angular_velocity"),
        )

    @property
    def is_static(self) -> bool:
        """True when the body neither moves nor turns."""
        return not (np.any(self.velocity) or np.any(self.angular_velocity))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Motion):
            return NotImplemented
        return all(np.array_equal(a, b) for a, b in ((self.center, other.center), (self.velocity, other.velocity),
                                                      (self.angular_velocity, other.angular_velocity)))

    def transform(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(R(t), c(t)) of this body at time ``t`` (s)."""
        from .kernels import body_transforms

        rot, cen = body_transforms(self.center[None], self.velocity[None], self.angular_velocity[None], float(t))
        return rot[0], cen[0]
