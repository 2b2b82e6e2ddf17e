"""The seed's calibration tests as reproducible commands (``drumopt calibrate ...``).

* :func:`run_rebound` — drop test: first rebound height vs coal–steel restitution, exponential fit;
* :func:`run_sliding` — tilted-plane test: critical angle and mode (roll/slide) per particle shape;
* :func:`run_repose` — angle of repose of a heap of pyramid coal lumps (lifted-cylinder test);
  :func:`measure_repose_angle` is the heap-angle measurement on its own.

Each writes a CSV table, a JSON summary and a PNG figure when given ``out``.
"""
from ._common import check_range
from .rebound import fit_exponential, realised_restitution, run_rebound
from .repose import measure_repose_angle, run_repose
from .sliding import run_sliding

__all__ = ["run_rebound", "run_sliding", "run_repose", "measure_repose_angle", "fit_exponential",
           "realised_restitution", "check_range"]
