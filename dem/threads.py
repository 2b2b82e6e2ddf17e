"""A thread count that follows the host's load (issue #21 item 2).

On a host whose cores are shared with other work, a parallel step waits at every barrier for
whichever of its threads the scheduler has just preempted: with one busy process per core, 2
threads ran the settle bed 3.1-3.5x slower than on a quiet host, where a fair share of the
cores is 2x (``docs/performance.md``). One thread does not wait at barriers. Which count is
faster depends on the load, which changes during a run, so it is measured, not guessed:

:class:`ThreadGovernor` runs the steps in slices of about ``slice_s`` seconds, times each
slice, and keeps the count with the smallest measured time per step. Now and then it runs
one slice at another candidate count (a *probe*): the next lower count, or the next higher
one when it is below the top. A probe that is at least ``margin`` faster is adopted. A probe
that loses doubles the wait before the next one (from ``probe_s`` up to ``max_probe_s``); the
wait starts again from ``probe_s`` when the time per step at the current count drifts by more
than ``drift`` from what it was when the count was chosen (the load, or the system, changed).

The kernels do not depend on the thread count (the same numbers on 1 and 2 threads, tested),
so the choice changes only the run time, never a result. The candidates are the top count
(numba's at the start of a run), its halves down to 1: 8, 4, 2, 1 on 8 threads.
"""
from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["ThreadGovernor", "candidates"]


def candidates(top: int) -> list[int]:
    """The thread counts tried under ``top`` threads: top, top // 2, ..., 1 (descending)."""
    out, n = [], max(1, int(top))
    while n > 1:
        out.append(n)
        n //= 2
    return out + [1]


class ThreadGovernor:
    """Chooses the thread count of each slice of steps from measured seconds per step.

    ``top``: the most threads to use; ``slice_s``: wall seconds a slice aims at; ``probe_s`` /
    ``max_probe_s``: the first and the longest wait between probes (s); ``margin``: a probe
    is adopted when its time per step is below ``(1 - margin)`` × the current one; ``drift``:
    a change of the current time per step by more than this fraction restarts the probes;
    ``clock``: the wall clock (s), replaceable in tests. Use :meth:`next_slice` to get
    ``(threads, steps)``, run them, then :meth:`record` the wall time they took.
    """

    def __init__(self, top: int, slice_s: float = 0.1, probe_s: float = 1.0, max_probe_s: float = 32.0,
                 margin: float = 0.10, drift: float = 0.2, clock: Callable[[], float] = time.perf_counter) -> None:
        if not (isinstance(top, int) and top >= 1):
            raise ValueError(f"top must be a whole number of threads >= 1 (got {top!r})")
        for name, v in (("slice_s", slice_s), ("probe_s", probe_s), ("max_probe_s", max_probe_s)):
            if not v > 0:
                raise ValueError(f"{name} must be a positive time in s (got {v!r})")
        if not (0.0 <= margin < 1.0) or not drift > 0:
            raise ValueError(f"margin must lie in [0, 1) and drift be > 0 (got {margin!r}, {drift!r})")
        self.top = top
        self.counts = candidates(top)
        self.slice_s, self.probe_s, self.max_probe_s = float(slice_s), float(probe_s), float(max_probe_s)
        self.margin, self.drift = float(margin), float(drift)
        self._clock = clock
        self.threads = top  # the current count
        self._rate: float | None = None  # s per step at the current count (recent slices)
        self._chosen_rate: float | None = None  # ... when the current count was chosen
        self._wait = self.probe_s
        self._next_probe = clock() + self._wait
        self._probe: int | None = None  # the count of the slice in flight, if it is a probe
        self._up = False  # the direction of the last probe from a middle count
        self.steps = {n: 0 for n in self.counts}  # steps run on each count
        self.seconds = {n: 0.0 for n in self.counts}  # wall seconds they took
        self.probes = 0
        self.switches = 0

    def next_slice(self, remaining: int) -> tuple[int, int]:
        """``(threads, steps)`` for the next slice of at most ``remaining`` steps."""
        if self._rate is None:  # a first, short slice to learn the rate
            return self.threads, max(1, min(remaining, 64))
        steps = max(1, min(remaining, max(16, int(self.slice_s / max(self._rate, 1e-12)))))
        self._probe = None
        if len(self.counts) > 1 and self._clock() >= self._next_probe:
            self._probe = self._probe_count()
            return self._probe, steps
        return self.threads, steps

    def _probe_count(self) -> int:
        """The neighbouring candidate to try: lower from the top, higher from 1, else alternating."""
        i = self.counts.index(self.threads)
        if i == 0:
            return self.counts[1]
        if i == len(self.counts) - 1:
            return self.counts[-2]
        self._up = not self._up
        return self.counts[i - 1] if self._up else self.counts[i + 1]

    def record(self, threads: int, steps: int, seconds: float) -> None:
        """The slice just run: ``steps`` steps on ``threads`` threads took ``seconds`` (wall)."""
        if steps <= 0:
            return
        self.steps[threads] = self.steps.get(threads, 0) + steps
        self.seconds[threads] = self.seconds.get(threads, 0.0) + seconds
        rate = seconds / steps
        if self._probe is not None and threads == self._probe:
            self._probe = None
            self.probes += 1
            if self._rate is not None and rate < (1.0 - self.margin) * self._rate:
                self.threads, self._rate, self._chosen_rate = threads, rate, rate
                self.switches += 1
                self._wait = self.probe_s  # the load changed: look again soon
            else:
                self._wait = min(2.0 * self._wait, self.max_probe_s)
            self._next_probe = self._clock() + self._wait
            return
        if threads != self.threads:
            return
        self._rate = rate if self._rate is None else 0.5 * (self._rate + rate)
        if self._chosen_rate is None:
            self._chosen_rate = self._rate
        elif abs(self._rate - self._chosen_rate) > self.drift * self._chosen_rate:
            self._chosen_rate = self._rate  # the host or the system changed: probe again soon
            self._wait = self.probe_s
            self._next_probe = min(self._next_probe, self._clock() + self._wait)

    def summary(self) -> dict:
        """``threads`` (the current count), ``probes``, ``switches`` and per count the ``steps``
        run on it and their ``seconds`` (wall)."""
        return {"threads": self.threads, "probes": self.probes, "switches": self.switches,
                "steps": dict(self.steps), "seconds": dict(self.seconds)}
