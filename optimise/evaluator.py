"""The evaluator protocol: how the optimiser asks for measured outputs.

An evaluator turns design points into measured outputs. ``optimise`` only ever sees this
protocol; which engine stands behind it (the DEM shearer scenario, an analytic test
function) is decided in ``studies``. This module never imports ``dem``.

A design point is a dict of the design inputs (e.g. ``barrel_ratio`` [-], ``helical_angle``
[deg], ``loading_mode``), plus ``seed`` (int, the run's random seed) and ``attempt``
(0 for the first try, 1.. for retries; for diagnostics only - a deterministic evaluator must
give the same numbers for the same seed whatever the attempt). The answer for each point is
a dict of outputs (e.g. ``loading_rate`` [%], ``axial_velocity`` [m/s]) and any other
metrics; nested dicts and lists are allowed and kept, scalars are tabulated.
"""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

__all__ = ["Evaluator", "EvaluationError", "DesignPoint", "Outputs"]

DesignPoint = dict[str, Any]
Outputs = dict[str, Any]


class EvaluationError(RuntimeError):
    """An evaluator could not produce outputs for a design point (a failed run)."""


@runtime_checkable
class Evaluator(Protocol):
    """A callable from design points to their measured outputs (same length, same order).

    ``version`` (optional attribute) names the evaluator's code version; it enters the
    cache key of every run, so changing it invalidates cached results.
    """

    def __call__(self, points: list[DesignPoint]) -> list[Outputs]:  # pragma: no cover
        ...
