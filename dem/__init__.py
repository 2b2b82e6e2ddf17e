"""drumopt's DEM engine: spheres, Hertz–Mindlin contacts, rolling resistance, moving walls.

>>> from dem import Simulation, Material, Interaction
"""
from .materials import COAL, COAL_COAL, COAL_STEEL, STEEL, Interaction, Material
from .simulation import Simulation, SimulationError

__all__ = ["Simulation", "SimulationError", "Material", "Interaction", "COAL", "STEEL", "COAL_COAL", "COAL_STEEL"]
