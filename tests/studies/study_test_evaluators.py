"""Evaluators for the studies tests, reached through ``dem.evaluator = "python:..."``."""
from __future__ import annotations

import os
import signal
import uuid
from pathlib import Path
from typing import Any

from studies.evaluators import BumpEvaluator

MARKERS = "DRUMOPT_TEST_MARKERS"      # directory: one file per execution
KILL_AFTER = "DRUMOPT_TEST_KILL_AFTER"  # SIGKILL this process when that many runs have executed
INTERRUPT_AFTER = "DRUMOPT_TEST_INTERRUPT_AFTER"  # SIGINT (as Ctrl-C) after that many runs


class Killable(BumpEvaluator):
    """The bump evaluator; counts executions in $DRUMOPT_TEST_MARKERS, and kills its own
    process (SIGKILL: no clean-up at all) at the start of a run once
    $DRUMOPT_TEST_KILL_AFTER runs have been executed."""

    version = "test-killable-1"

    def _one(self, point: dict[str, Any]) -> dict[str, Any]:
        d = Path(os.environ[MARKERS])
        d.mkdir(parents=True, exist_ok=True)
        if KILL_AFTER in os.environ and len(list(d.glob("*.run"))) >= int(os.environ[KILL_AFTER]):
            os.kill(os.getpid(), signal.SIGKILL)
        if INTERRUPT_AFTER in os.environ and len(list(d.glob("*.run"))) >= int(os.environ[INTERRUPT_AFTER]):
            os.kill(os.getpid(), signal.SIGINT)
        out = super()._one(point)
        (d / f"{point['seed']}-{uuid.uuid4().hex}.run").write_text("")
        return out


def killable(preset: str, overrides: dict[str, Any]) -> Killable:
    return Killable(preset, overrides)


class Environment:
    """Returns the worker's thread settings as outputs."""

    version = "test-env-1"

    def __init__(self, preset: str, overrides: dict[str, Any]) -> None:
        pass

    def __call__(self, points: list[dict[str, Any]]) -> list[dict[str, Any]]:
        import numba

        return [{"numba_threads": numba.get_num_threads(),
                 "env": os.environ.get("NUMBA_NUM_THREADS", ""), "pid": os.getpid(),
                 "loading_rate": 1.0, "axial_velocity": 1.0} for _ in points]


def environment(preset: str, overrides: dict[str, Any]) -> Environment:
    return Environment(preset, overrides)


class FailsPushing(BumpEvaluator):
    """The bump evaluator, failing every run in pushing mode."""

    version = "test-fails-pushing-1"

    def _one(self, point: dict[str, Any]) -> dict[str, Any]:
        from studies.evaluators import EvaluationError

        if point.get("loading_mode") == "pushing":
            raise EvaluationError("pushing always fails here")
        return super()._one(point)


def fails_pushing(preset: str, overrides: dict[str, Any]) -> FailsPushing:
    return FailsPushing(preset, overrides)
