"""drumopt.surrogate — Gaussian-process surrogate of DEM runs (placeholder docstring)."""
from .gp import DEFAULT_TREATMENT, GPSurrogate
from .io import load

__all__ = ["GPSurrogate", "load", "DEFAULT_TREATMENT"]
