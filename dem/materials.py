"""Materials and pair interactions (SI units) with the seed's calibrated defaults.

A :class:`Material` holds bulk elastic properties; an :class:`Interaction` holds the
pair coefficients of two materials. ``coal`` and ``steel`` and their pairs come from the
seed's calibration (docs/design.md §3.1, Table 1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _check_range(name: str, value: float, lo: float, hi: float, lo_open: bool, hi_open: bool) -> None:
    ok_lo = value > lo if lo_open else value >= lo
    ok_hi = value < hi if hi_open else value <= hi
    if not (math.isfinite(value) and ok_lo and ok_hi):
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} must lie in {lb}{lo:g}, {hi:g}{rb} (got {value!r})")


@dataclass(frozen=True)
class Material:
    """A bulk material.

    Attributes: ``density`` kg/m³, ``youngs_modulus`` Pa, ``poisson_ratio`` (−1, 0.5).
    """

    name: str
    density: float
    youngs_modulus: float
    poisson_ratio: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError("Material.name must be a non-empty string")
        _check_range(f"Material({self.name!r}).density", float(self.density), 0.0, math.inf, True, True)
        _check_range(f"Material({self.name!r}).youngs_modulus", float(self.youngs_modulus), 0.0, math.inf, True, True)
        _check_range(f"Material({self.name!r}).poisson_ratio", float(self.poisson_ratio), -1.0, 0.5, True, True)

    @property
    def shear_modulus(self) -> float:
        """G = E / (2(1+ν)), Pa."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


@dataclass(frozen=True)
class Interaction:
    """Pair coefficients: ``restitution`` in (0, 1], ``sliding_friction`` ≥ 0 (Coulomb μs),
    ``rolling_friction`` ≥ 0 (μr, dimensionless: rolling torque cap μr R* |Fn|)."""

    restitution: float
    sliding_friction: float
    rolling_friction: float = 0.0

    def __post_init__(self) -> None:
        _check_range("Interaction.restitution", float(self.restitution), 0.0, 1.0, True, False)
        _check_range("Interaction.sliding_friction", float(self.sliding_friction), 0.0, math.inf, False, True)
        _check_range("Interaction.rolling_friction", float(self.rolling_friction), 0.0, math.inf, False, True)

    @property
    def beta(self) -> float:
        """β = ln e / √(ln²e + π²) (≤ 0; 0 for e = 1)."""
        le = math.log(self.restitution)
        return le / math.sqrt(le * le + math.pi * math.pi)


COAL = Material("coal", density=1280.0, youngs_modulus=4.25e9, poisson_ratio=0.28)
STEEL = Material("steel", density=7850.0, youngs_modulus=2.06e11, poisson_ratio=0.30)
COAL_COAL = Interaction(restitution=0.5, sliding_friction=0.80, rolling_friction=0.10)
COAL_STEEL = Interaction(restitution=0.5, sliding_friction=0.51, rolling_friction=0.05)
# steel–steel is not in the seed's table; a common engineering value, used only if
# steel particles are ever simulated.
STEEL_STEEL = Interaction(restitution=0.5, sliding_friction=0.40, rolling_friction=0.01)

DEFAULT_MATERIALS = (COAL, STEEL)
DEFAULT_INTERACTIONS = {
    ("coal", "coal"): COAL_COAL,
    ("coal", "steel"): COAL_STEEL,
    ("steel", "steel"): STEEL_STEEL,
}


def effective_moduli(a: Material, b: Material) -> tuple[float, float]:
    """Return (E*, G*) in Pa for a pair (docs/design.md §3.2)."""
    inv_e = (1.0 - a.poisson_ratio**2) / a.youngs_modulus + (1.0 - b.poisson_ratio**2) / b.youngs_modulus
    inv_g = (
        2.0 * (2.0 - a.poisson_ratio) * (1.0 + a.poisson_ratio) / a.youngs_modulus
        + 2.0 * (2.0 - b.poisson_ratio) * (1.0 + b.poisson_ratio) / b.youngs_modulus
    )
    return 1.0 / inv_e, 1.0 / inv_g


def rayleigh_time(radius: float, material: Material) -> float:
    """Rayleigh time T_R = πR√(ρ/G)/(0.1631ν + 0.8766), s."""
    return (
        math.pi * radius * math.sqrt(material.density / material.shear_modulus)
        / (0.1631 * material.poisson_ratio + 0.8766)
    )


class MaterialTable:
    """Registry of materials and pair interactions, packed into arrays for the kernels."""

    def __init__(self) -> None:
        self._materials: dict[str, Material] = {}
        self._interactions: dict[tuple[str, str], Interaction] = {}
        for m in DEFAULT_MATERIALS:
            self.add(m)
        for (a, b), inter in DEFAULT_INTERACTIONS.items():
            self.set_interaction(a, b, inter)

    def add(self, material: Material) -> int:
        """Add (or replace) a material; returns its index."""
        if not isinstance(material, Material):
            raise TypeError(f"expected a Material, got {type(material).__name__}")
        self._materials[material.name] = material
        return self.index(material.name)

    def set_interaction(self, a: str, b: str, interaction: Interaction) -> None:
        """Set the pair coefficients for materials ``a`` and ``b`` (symmetric)."""
        for n in (a, b):
            self.index(n)
        if not isinstance(interaction, Interaction):
            raise TypeError(f"expected an Interaction, got {type(interaction).__name__}")
        self._interactions[tuple(sorted((a, b)))] = interaction

    def index(self, name: str) -> int:
        """Index of a material by name; unknown names are a clear error."""
        try:
            return list(self._materials).index(name)
        except ValueError:
            raise ValueError(f"unknown material {name!r} (known: {', '.join(self._materials)})") from None

    def __getitem__(self, name: str) -> Material:
        self.index(name)
        return self._materials[name]

    @property
    def names(self) -> list[str]:
        return list(self._materials)

    def interaction(self, a: str, b: str) -> Interaction:
        key = tuple(sorted((a, b)))
        if key not in self._interactions:
            raise ValueError(
                f"no interaction set for materials {a!r} and {b!r}: call "
                f"sim.set_interaction({a!r}, {b!r}, Interaction(...))"
            )
        return self._interactions[key]

    def pair_tables(self, used: set[tuple[int, int]] | None = None) -> np.ndarray:
        """Pack pair parameters into a (T, T, 5) float64 array: E*, G*, β, μs, μr.

        Pairs without an interaction get NaN; ``used`` (index pairs) are checked to exist.
        """
        names = self.names
        t = len(names)
        table = np.full((t, t, 5), np.nan)
        for i, a in enumerate(names):
            for j, b in enumerate(names):
                key = tuple(sorted((a, b)))
                if key not in self._interactions:
                    if used and ((i, j) in used or (j, i) in used):
                        self.interaction(a, b)  # raises with a clear message
                    continue
                inter = self._interactions[key]
                e_star, g_star = effective_moduli(self._materials[a], self._materials[b])
                table[i, j] = (e_star, g_star, inter.beta, inter.sliding_friction, inter.rolling_friction)
        return table
