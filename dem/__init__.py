"""drumopt's DEM engine: spheres, Hertz–Mindlin contacts, rolling resistance, moving walls.

>>> from dem import Simulation, Material, Interaction
"""
import os as _os

import numba as _numba

# OpenMP launches a parallel region in ~2 µs here against 10–400 µs for TBB, whose
# pool also hung at interpreter exit on this machine; prefer it unless the user chose.
if "NUMBA_THREADING_LAYER" not in _os.environ and "NUMBA_THREADING_LAYER_PRIORITY" not in _os.environ:
    _numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]

from .materials import COAL, COAL_COAL, COAL_STEEL, STEEL, Interaction, Material
from .simulation import Simulation, SimulationError

__all__ = ["Simulation", "SimulationError", "Material", "Interaction", "COAL", "STEEL", "COAL_COAL", "COAL_STEEL"]
