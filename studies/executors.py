"""Executors: where DEM runs are evaluated, with retries.

- :class:`SerialExecutor` - in this process, one run at a time (``jobs = 1``);
- :class:`LocalExecutor` - a pool of spawned local processes (``jobs`` = cores by default),
  each with ``NUMBA_NUM_THREADS`` = cores // jobs so that workers do not oversubscribe;
- :class:`DaskExecutor` - a Dask cluster reached by its scheduler address.

A run that raises (or whose worker dies) is retried up to ``retries`` times with
``attempt`` = 1, 2, ...; after that it is reported as failed and the study goes on.
"""
from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import socket
import time
import traceback
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

from studies._worker_init import init_worker
from studies.evaluators import cached_evaluator

__all__ = ["Task", "run_attempt", "Executor", "SerialExecutor", "LocalExecutor",
           "DaskExecutor", "make_executor", "default_jobs"]


@dataclass(frozen=True)
class Task:
    """One DEM run to evaluate: the evaluator to build and the design point (with seed)."""

    key: str
    evaluator: str
    preset: str
    overrides: dict[str, Any]
    point: dict[str, Any]
    attempt: int = 0
    allow_python: bool = False  # the study's caller opted in to a python: evaluator


@dataclass
class Outcome:
    """Final result of a task after its retries."""

    status: str  # "ok" | "failed"
    outputs: dict[str, Any] = field(default_factory=dict)
    attempts: int = 1
    wall_time_s: float = 0.0  # of the last attempt [s]
    error: str = ""
    host: str = ""
    traceback: str = ""  # of the last failed attempt
    cpu_time_s: float = math.nan  # of the last attempt, all the worker's threads [core-s]

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status, "outputs": self.outputs, "attempts": self.attempts,
                "wall_time_s": self.wall_time_s, "cpu_time_s": self.cpu_time_s,
                "error": self.error, "host": self.host, "traceback": self.traceback}


def run_attempt(task: Task) -> dict[str, Any]:
    """Evaluate one attempt of ``task`` (runs inside a worker); never raises. Its
    ``cpu_time_s`` is the process's CPU time over the attempt, every thread counted: the run's
    cost in core-seconds where the process runs one task at a time (serial and local
    executors; a Dask worker that runs several tasks at once counts them all)."""
    t0, c0 = time.perf_counter(), time.process_time()
    host = f"{socket.gethostname()}:{os.getpid()}"
    try:
        ev = cached_evaluator(task.evaluator, task.preset, task.overrides, task.allow_python)
        (outputs,) = ev([{**task.point, "attempt": task.attempt}])
        if not isinstance(outputs, dict):
            raise TypeError(f"evaluator returned {type(outputs).__name__}, not a dict")
        return {"status": "ok", "outputs": outputs, "error": "", "host": host,
                "wall_time_s": time.perf_counter() - t0, "cpu_time_s": time.process_time() - c0}
    except Exception as exc:  # a failed run, reported not raised
        return {"status": "failed", "outputs": {}, "host": host,
                "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=8),
                "wall_time_s": time.perf_counter() - t0, "cpu_time_s": time.process_time() - c0}


def default_jobs() -> int:
    return max(1, os.cpu_count() or 1)


class Executor(ABC):
    """Runs tasks with retries; :meth:`run` yields ``(task, Outcome)`` as runs finish."""

    def __init__(self, retries: int = 1) -> None:
        self.retries = retries

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Release workers."""

    @abstractmethod
    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, Outcome]]:
        ...

    def _next(self, task: Task, result: dict[str, Any], errors: dict[str, list[str]]
              ) -> tuple[Task | None, Outcome | None]:
        """Decide after one attempt: a retry task, or the final outcome."""
        if result["status"] == "ok":
            return None, Outcome("ok", result["outputs"], task.attempt + 1,
                                 result["wall_time_s"], "; ".join(errors.pop(task.key, [])),
                                 result.get("host", ""),
                                 cpu_time_s=result.get("cpu_time_s", math.nan))
        errors.setdefault(task.key, []).append(f"attempt {task.attempt}: {result['error']}")
        if task.attempt < self.retries:
            return replace(task, attempt=task.attempt + 1), None
        return None, Outcome("failed", {}, task.attempt + 1, result.get("wall_time_s", 0.0),
                             "; ".join(errors.pop(task.key, [])), result.get("host", ""),
                             result.get("traceback", ""), result.get("cpu_time_s", math.nan))


class SerialExecutor(Executor):
    """Evaluates in this process, in order."""

    jobs = 1

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, Outcome]]:
        errors: dict[str, list[str]] = {}
        for task in tasks:
            current: Task | None = task
            while current is not None:
                retry, outcome = self._next(current, run_attempt(current), errors)
                current = retry
            assert outcome is not None
            yield replace(task, attempt=0), outcome


class LocalExecutor(Executor):
    """A pool of ``jobs`` spawned worker processes, ``numba_threads`` threads each."""

    def __init__(self, jobs: int = 0, numba_threads: int = 0, retries: int = 1) -> None:
        super().__init__(retries)
        self.jobs = jobs or default_jobs()
        self.threads = numba_threads or max(1, default_jobs() // self.jobs)
        self._pool: cf.ProcessPoolExecutor | None = None

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(max_workers=self.jobs,
                                      mp_context=multiprocessing.get_context("spawn"),
                                      initializer=init_worker, initargs=(self.threads,))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, Outcome]]:
        queue = list(tasks)
        queue.reverse()
        errors: dict[str, list[str]] = {}
        running: dict[cf.Future, Task] = {}
        if self._pool is None:
            self._pool = self._new_pool()
        try:
            while queue or running:
                # at most `jobs` in flight, so that a dead worker can only be one of them
                while queue and len(running) < self.jobs:
                    t = queue.pop()
                    running[self._pool.submit(run_attempt, t)] = t
                done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                broken = False
                for fut in done:
                    task = running.pop(fut)
                    try:
                        result = fut.result()
                    except cf.process.BrokenProcessPool as exc:
                        broken = True
                        result = {"status": "failed", "error": f"worker process died ({exc})"}
                    retry, outcome = self._next(task, result, errors)
                    if retry is not None:
                        queue.append(retry)
                    else:
                        assert outcome is not None
                        yield replace(task, attempt=0), outcome
                if broken:  # every task still in flight died with the pool
                    for fut, task in list(running.items()):
                        running.pop(fut)
                        retry, outcome = self._next(
                            task, {"status": "failed", "error": "worker process died"}, errors)
                        if retry is not None:
                            queue.append(retry)
                        else:
                            assert outcome is not None
                            yield replace(task, attempt=0), outcome
                    self._pool.shutdown(wait=False, cancel_futures=True)
                    self._pool = self._new_pool()
        finally:
            for fut in running:
                fut.cancel()


class DaskExecutor(Executor):
    """Submits runs to a Dask cluster (``distributed.Client(address)``)."""

    def __init__(self, address: str, retries: int = 1) -> None:
        super().__init__(retries)
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover - depends on the install
            raise ValueError("execution.scheduler needs dask[distributed]: "
                             "pip install 'drumopt[dask]'") from None
        self.address = address
        try:
            self.client = Client(address, set_as_default=False, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"execution.scheduler: cannot reach the Dask scheduler at "
                             f"{address!r} ({exc})") from None
        self.jobs = max(1, sum(self.client.nthreads().values()))

    def close(self) -> None:
        self.client.close()

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, Outcome]]:
        from distributed import as_completed

        errors: dict[str, list[str]] = {}
        owner = {}
        futures = []
        for t in tasks:
            f = self.client.submit(run_attempt, t, pure=False)
            owner[f.key] = t
            futures.append(f)
        if not futures:
            return
        ac = as_completed(futures, loop=self.client.loop)
        for fut in ac:
            task = owner.pop(fut.key)
            try:
                result = fut.result()
            except Exception as exc:  # worker lost, task killed, ...
                result = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
            retry, outcome = self._next(task, result, errors)
            if retry is not None:
                f = self.client.submit(run_attempt, retry, pure=False)
                owner[f.key] = retry
                ac.add(f)
            else:
                assert outcome is not None
                yield replace(task, attempt=0), outcome


def make_executor(jobs: int = 0, numba_threads: int = 0, scheduler: str = "",
                  retries: int = 1) -> Executor:
    """The executor a study's ``[execution]`` asks for."""
    if scheduler:
        return DaskExecutor(scheduler, retries=retries)
    jobs = jobs or default_jobs()
    if jobs == 1:
        return SerialExecutor(retries=retries)
    return LocalExecutor(jobs, numba_threads, retries=retries)
