"""The evaluator registry: from a study's ``dem.evaluator`` string to a callable.

Specs:

- ``"dem:shearer"`` - the DEM shearer scenario, ``dem.shearer.run_scenario(config)``,
  imported lazily (a clear error when this version has no scenario yet);
- ``"analytic:<name>"`` - analytic test functions with a known optimum per loading mode
  (``bump``; ``flaky`` = bump that fails at random), for development, tests and CI;
- ``"python:<module>:<attr>"`` - any importable factory ``attr(preset, overrides)`` that
  returns an :class:`Evaluator`. It imports and calls code a study file
  names, so it is built only when the caller opts in (``allow_python=True``; on the command
  line ``--allow-python-evaluator``): a study file from elsewhere runs no code by default.

**The evaluator protocol** (:class:`Evaluator`): an evaluator turns design points into measured
outputs. The study runner only ever sees this protocol (``optimise`` sees neither: it asks for
designs and is told outcomes). A design point is a dict of the design inputs (e.g.
``barrel_ratio`` [-], ``helical_angle`` [deg], ``loading_mode``), plus ``seed`` (int, the run's
random seed) and ``attempt`` (0 for the first try, 1.. for retries; for diagnostics only - a
deterministic evaluator must give the same numbers for the same seed whatever the attempt). The
answer for each point is a dict of outputs (e.g. ``loading_rate`` [%], ``axial_velocity``
[m/s]) and any other metrics; nested dicts and lists are allowed and kept, scalars are
tabulated.
"""
from __future__ import annotations

import functools
import importlib
import json
import math
import time
import uuid
from pathlib import Path
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from dem.version import code_version

__all__ = [
    "Evaluator",
    "EvaluationError",
    "DesignPoint",
    "Outputs",
    "EvaluatorUnavailable",
    "PythonEvaluatorRefused",
    "BumpEvaluator",
    "FlakyEvaluator",
    "ShearerEvaluator",
    "ANALYTIC",
    "make_evaluator",
    "check_available",
    "spec_problem",
    "evaluator_version",
    "is_analytic",
]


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


class EvaluatorUnavailable(ValueError):
    """The evaluator a study names cannot be built here (e.g. no DEM shearer scenario)."""


class PythonEvaluatorRefused(ValueError):
    """A ``python:`` evaluator was named but the caller did not opt in to running its code."""


PYTHON_OPT_IN = "--allow-python-evaluator"


def python_refusal(spec: str) -> str:
    return (f"dem.evaluator = {spec!r} imports and runs Python code named in the study file; "
            f"it is not run unless you trust the file and say so: pass {PYTHON_OPT_IN} to "
            "`drumopt study run` / `drumopt study resume` (allow_python_evaluator=True in Python)")


def is_python(spec: str) -> bool:
    return spec.startswith("python:")


# --------------------------------------------------------------------------- analytic


class BumpEvaluator:
    """Analytic stand-in for the shearer scenario, with a known optimum per loading mode.

    loading_rate [%] = base + amp * exp(-((Dg/Dy - c)/w_r)^2 / 2 - ((alpha - h)/w_a)^2 / 2)
    axial_velocity [m/s] = v * (0.4 + 0.6 (alpha - 8)/22) * (1.2 - 0.5 Dg/Dy)

    with per-mode (base, amp, c, h, v) in :attr:`MODES`, plus Gaussian noise of std
    ``noise`` [%] and ``av_noise`` [m/s] drawn from the run's seed. Loading rate and axial
    velocity trade off in the helical angle above the loading-rate optimum, so the Pareto
    set is not a single point. Missing inputs take the defaults (helical_angle 15 deg,
    loading_mode ejection). Overrides: ``noise``, ``av_noise``, ``sleep`` [s per run],
    ``marker_dir`` (a file is written there per execution, for tests).

    Preset ``"low"`` is a cheap fidelity of the same function, for multi-fidelity tests (as
    Forrester's pair): :meth:`cheap_truth`, shifted, scaled and with a trend of its own. Its
    optimum lies elsewhere, so a study on it alone would mislead. Every other preset is the
    function itself.
    """

    version = "analytic-bump-1"
    MODES: dict[str, dict[str, float]] = {
        "ejection": {"base": 20.0, "amp": 45.0, "c": 0.55, "h": 18.0, "v": 0.60},
        "pushing": {"base": 15.0, "amp": 35.0, "c": 0.72, "h": 14.0, "v": 0.45},
    }
    WIDTH_RATIO = 0.18
    WIDTH_ANGLE = 8.0
    DEFAULTS = {"helical_angle": 15.0, "loading_mode": "ejection"}
    RANGES = {"barrel_ratio": (0.0, 0.95), "helical_angle": (0.0, 60.0)}
    """Allowed (open lower, closed upper) ranges of the inputs, as strict as the DEM drum's:
    Dg/Dy must leave a vane (the smoke drum allows up to ~0.93), alpha as drum.helical_angle."""
    OPTIONS = ("noise", "av_noise", "sleep", "marker_dir", "fail_rate")

    def __init__(self, preset: str = "", overrides: dict[str, Any] | None = None) -> None:
        overrides = dict(overrides or {})
        unknown = sorted(set(overrides) - set(self.OPTIONS))
        if unknown:
            raise ValueError(f"dem.overrides: unknown option(s) {', '.join(unknown)} for the "
                             f"analytic evaluator (allowed: {', '.join(self.OPTIONS)})")
        self.preset = preset
        self.noise = float(overrides.get("noise", 1.0))
        self.av_noise = float(overrides.get("av_noise", 0.01))
        self.sleep = float(overrides.get("sleep", 0.0))
        self.marker_dir = overrides.get("marker_dir") or None
        self.fail_rate = float(overrides.get("fail_rate", 0.0))

    # -- the known truth
    @classmethod
    def truth(cls, barrel_ratio: float, helical_angle: float = 15.0,
              loading_mode: str = "ejection") -> dict[str, float]:
        """Noise-free outputs (loading_rate [%], axial_velocity [m/s])."""
        try:
            m = cls.MODES[loading_mode]
        except KeyError:
            raise EvaluationError(f"unknown loading_mode {loading_mode!r} "
                                  f"(analytic evaluator knows {', '.join(cls.MODES)})") from None
        z = (((barrel_ratio - m["c"]) / cls.WIDTH_RATIO) ** 2
             + ((helical_angle - m["h"]) / cls.WIDTH_ANGLE) ** 2)
        lr = m["base"] + m["amp"] * math.exp(-0.5 * z)
        av = m["v"] * (0.4 + 0.6 * (helical_angle - 8.0) / 22.0) * (1.2 - 0.5 * barrel_ratio)
        return {"loading_rate": lr, "axial_velocity": av}

    @classmethod
    def cheap_truth(cls, barrel_ratio: float, helical_angle: float = 15.0,
                    loading_mode: str = "ejection") -> dict[str, float]:
        """Noise-free outputs of the cheap level (preset ``"low"``): the function seen 0.1 in
        Dg/Dy lower and 3° higher, scaled by 0.75, plus a trend 5 (Dg/Dy − 0.6) − 2; its optimum
        lies at (c + 0.1, h − 3), 7–9 points of loading rate below the true one."""
        t = cls.truth(barrel_ratio - 0.1, helical_angle + 3.0, loading_mode)
        return {"loading_rate": 0.75 * t["loading_rate"] + 5.0 * (barrel_ratio - 0.6) - 2.0,
                "axial_velocity": 0.9 * t["axial_velocity"]}

    @classmethod
    def optimum(cls, loading_mode: str, helical_angle: float | None = None) -> dict[str, float]:
        """The design of best loading rate (unconstrained, or at a fixed helical angle)."""
        m = cls.MODES[loading_mode]
        ha = m["h"] if helical_angle is None else helical_angle
        return {"barrel_ratio": m["c"], "helical_angle": ha,
                "loading_rate": cls.truth(m["c"], ha, loading_mode)["loading_rate"]}

    def check_design(self, design: Any) -> None:
        """Every input and value of the design space must be one this function knows: a
        ValueError naming the input and the allowed range or values, before any run."""
        errors = []
        known = set(self.RANGES) | {"loading_mode"}
        for name, (lo, hi) in design.continuous.items():
            if name not in self.RANGES:
                errors.append(f"design.continuous.{name}: not an input of the analytic evaluator "
                              f"(it knows {', '.join(sorted(known))})")
                continue
            a, b = self.RANGES[name]
            if not (a < lo and hi <= b):
                errors.append(f"design.continuous.{name}: [{lo:g}, {hi:g}] leaves the allowed "
                              f"range ({a:g}, {b:g}]")
        for name, values in design.categorical.items():
            if name != "loading_mode":
                errors.append(f"design.categorical.{name}: not an input of the analytic evaluator "
                              f"(it knows {', '.join(sorted(known))})")
                continue
            bad = [v for v in values if v not in self.MODES]
            if bad:
                errors.append(f"design.categorical.loading_mode: {', '.join(map(repr, bad))} not "
                              f"allowed (allowed: {', '.join(self.MODES)})")
        for name, v in design.fixed.items():
            if name in self.RANGES:
                a, b = self.RANGES[name]
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not a < v <= b:
                    errors.append(f"design.fixed.{name}: {v!r} leaves the allowed range ({a:g}, {b:g}]")
            elif name == "loading_mode":
                if v not in self.MODES:
                    errors.append(f"design.fixed.loading_mode: {v!r} not allowed "
                                  f"(allowed: {', '.join(self.MODES)})")
            else:
                errors.append(f"design.fixed.{name}: not an input of the analytic evaluator "
                              f"(it knows {', '.join(sorted(known))})")
        if errors:
            raise ValueError("the design space holds inputs the analytic evaluator refuses:\n  "
                             + "\n  ".join(errors))

    # -- the evaluator protocol
    def __call__(self, points: list[DesignPoint]) -> list[Outputs]:
        return [self._one(p) for p in points]

    def _one(self, point: DesignPoint) -> Outputs:
        p = {**self.DEFAULTS, **point}
        seed = int(p.get("seed", 0))
        if self.sleep:
            time.sleep(self.sleep)
        self._check_failure(seed, int(p.get("attempt", 0)))
        t = self.truth(float(p["barrel_ratio"]), float(p["helical_angle"]), str(p["loading_mode"]))
        if self.preset == "low":
            t = self.cheap_truth(float(p["barrel_ratio"]), float(p["helical_angle"]), str(p["loading_mode"]))
        rng = np.random.default_rng([seed, 0xB0B])
        lr = t["loading_rate"] + self.noise * rng.standard_normal()
        av = t["axial_velocity"] + self.av_noise * rng.standard_normal()
        out = {"loading_rate": float(lr), "axial_velocity": float(av),
               "loading_rate_true": t["loading_rate"], "axial_velocity_true": t["axial_velocity"],
               "evaluator": "analytic"}
        if self.marker_dir:
            d = Path(self.marker_dir)
            d.mkdir(parents=True, exist_ok=True)
            (d / f"{seed}-{uuid.uuid4().hex}.run").write_text(json.dumps(point, default=str))
        return out

    def _check_failure(self, seed: int, attempt: int) -> None:
        if self.fail_rate > 0 and self.failure_draw(seed, attempt) < self.fail_rate:
            raise EvaluationError(f"simulated failure (seed={seed}, attempt={attempt})")

    @staticmethod
    def failure_draw(seed: int, attempt: int) -> float:
        """The uniform draw that decides whether attempt ``attempt`` of run ``seed`` fails."""
        return float(np.random.default_rng([seed, attempt, 0xF1A]).random())


class FlakyEvaluator(BumpEvaluator):
    """:class:`BumpEvaluator` that fails at random: attempt k of the run of seed s fails
    when ``failure_draw(s, k) < fail_rate`` (default 0.3) - random, yet reproducible."""

    version = "analytic-flaky-1"

    def __init__(self, preset: str = "", overrides: dict[str, Any] | None = None) -> None:
        overrides = dict(overrides or {})
        overrides.setdefault("fail_rate", 0.3)
        super().__init__(preset, overrides)


ANALYTIC: dict[str, type] = {"bump": BumpEvaluator, "flaky": FlakyEvaluator}


# --------------------------------------------------------------------------- DEM




class ShearerEvaluator:
    """The DEM shearer scenario: one ``dem.shearer.run_scenario`` call per design point.

    The scenario config of a run is ``{"preset": preset, **overrides, **design_point,
    "seed": seed}``: design inputs (``barrel_ratio``, ``helical_angle``, ``loading_mode``,
    fixed inputs) are passed as top-level keys. The returned summary must hold at least
    the surrogate's outputs (``loading_rate`` [%], ``axial_velocity`` [m/s]).
    """

    NOT_METRICS = ("config", "build", "versions", "overrides", "scale", "preset", "barrel_ratio",
                   "helical_angle", "loading_mode", "seed")

    def __init__(self, preset: str = "smoke", overrides: dict[str, Any] | None = None) -> None:
        self.preset = preset
        self.overrides = dict(overrides or {})
        self._run: Callable[[dict[str, Any]], dict[str, Any]] | None = None

    @property
    def version(self) -> str:
        mod = _import_shearer()
        return f"dem-shearer-{getattr(mod, '__version__', code_version())}"

    def scenario_config(self, point: DesignPoint) -> dict[str, Any]:
        cfg = {"preset": self.preset, **self.overrides}
        cfg.update({k: v for k, v in point.items() if k != "attempt"})
        return cfg

    def resolved_config(self, point: DesignPoint) -> dict[str, Any]:
        """The scenario's full config of the run at ``point`` (every preset value filled in):
        what the run cache key hashes, so an edited preset or default, or a recalibrated
        named coal (its contact values and bulk solid fraction), is a new run."""
        from dem.coals import load_coal
        from dem.shearer.run import scenario_config

        cfg, seed, _ = scenario_config(self.scenario_config(point))
        # the named coal's values, not only its name: a recalibrated coal is a new run
        coal = load_coal(cfg.coal.model).to_dict()
        coal_values = {k: coal[k] for k in ("shape", "rolling_model", "coal_coal", "coal_steel", "radius_spread")}
        coal_values["bulk_solid_fraction"] = coal.get("calibration", {}).get("bulk_solid_fraction")
        return {"config": cfg.to_dict(), "seed": seed, "coal_model": coal_values}

    def check_design(self, design: Any, levels: int = 5) -> None:
        """Resolve the scenario config on a grid of ``levels`` values per continuous input
        (bounds included) in every categorical group; a design space holding invalid drums
        (e.g. a barrel ratio that leaves no vane) is a ValueError naming the input, before
        any run."""
        import itertools

        from dem.shearer.run import scenario_config

        names = list(design.continuous)
        axes = [np.linspace(lo, hi, levels) for lo, hi in design.continuous.values()]
        for group in design.groups:
            for values in itertools.product(*axes):
                point = {**design.fixed, **group, **dict(zip(names, (float(v) for v in values))), "seed": 0}
                try:
                    scenario_config(self.scenario_config(point))
                except ValueError as exc:
                    where = ", ".join(f"{k} = {v:.4g}" for k, v in zip(names, values))
                    raise ValueError(
                        f"design.continuous: the design space holds drums the scenario refuses (at {where}"
                        f"{', ' + ', '.join(f'{k} = {v}' for k, v in group.items()) if group else ''}): {exc}"
                    ) from None

    def __call__(self, points: list[DesignPoint]) -> list[Outputs]:
        if self._run is None:
            self._run = _import_shearer().run_scenario
        out = []
        for p in points:
            cfg = self.scenario_config(p)
            if p.get("attempt"):  # a retry: the scenario draws another drum start phase (recorded)
                cfg["attempt"] = int(p["attempt"])
            summary = self._run(cfg)
            if not isinstance(summary, dict):
                raise EvaluationError(f"run_scenario returned {type(summary).__name__}, not a dict")
            # the metrics, not the echo of the inputs (the resolved config is the cache key's)
            out.append({k: v for k, v in summary.items() if k not in self.NOT_METRICS})
        return out


def _import_shearer() -> Any:
    return importlib.import_module("dem.shearer")


# --------------------------------------------------------------------------- registry


def spec_problem(spec: str) -> str | None:
    """Why ``spec`` is not a well-formed evaluator spec (None when it is)."""
    kind, _, rest = spec.partition(":")
    if kind == "dem":
        return None if rest == "shearer" else 'the DEM evaluator is "dem:shearer"'
    if kind == "analytic":
        return None if rest in ANALYTIC else (
            f"unknown analytic evaluator {rest!r} (have: {', '.join(ANALYTIC)})")
    if kind == "python":
        mod, _, attr = rest.partition(":")
        return None if mod and attr else 'must be "python:<module>:<attr>"'
    return 'must be "dem:shearer", "analytic:<name>" or "python:<module>:<attr>"'


def is_analytic(spec: str) -> bool:
    return spec.startswith("analytic:")


def _factory(spec: str, allow_python: bool = False) -> Callable[..., Evaluator]:
    problem = spec_problem(spec)
    if problem:
        raise ValueError(f"dem.evaluator: {problem} (got {spec!r})")
    kind, _, rest = spec.partition(":")
    if kind == "python" and not allow_python:
        raise PythonEvaluatorRefused(python_refusal(spec))
    if kind == "dem":
        return ShearerEvaluator
    if kind == "analytic":
        return ANALYTIC[rest]
    mod, _, attr = rest.partition(":")
    try:
        return getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as exc:
        raise EvaluatorUnavailable(f"dem.evaluator: cannot import {mod}:{attr} ({exc})") from None


def make_evaluator(spec: str, preset: str = "smoke",
                   overrides: dict[str, Any] | None = None, *, allow_python: bool = False) -> Evaluator:
    """Build the evaluator named by ``spec`` (see module docstring); a ``python:`` spec
    needs ``allow_python=True`` (:class:`PythonEvaluatorRefused` otherwise)."""
    return _factory(spec, allow_python)(preset, dict(overrides or {}))


@functools.lru_cache(maxsize=8)
def _cached(spec: str, preset: str, overrides_json: str, allow_python: bool) -> Evaluator:
    return make_evaluator(spec, preset, json.loads(overrides_json), allow_python=allow_python)


def cached_evaluator(spec: str, preset: str, overrides: dict[str, Any],
                     allow_python: bool = False) -> Evaluator:
    """One evaluator per (spec, preset, overrides) per process (used inside workers)."""
    return _cached(spec, preset, json.dumps(overrides, sort_keys=True), bool(allow_python))


def check_available(spec: str, preset: str = "smoke",
                    overrides: dict[str, Any] | None = None, design: Any = None, *,
                    allow_python: bool = False) -> Evaluator:
    """Build the evaluator now, so a missing scenario stops a study before any run; with
    ``design`` (a :class:`studies.config.DesignSpace`) also let it check that every design
    it may be asked for is valid (``check_design``: the DEM and analytic evaluators have
    one). A ``python:`` spec is refused unless ``allow_python``."""
    ev = make_evaluator(spec, preset, overrides, allow_python=allow_python)
    evaluator_version(ev)  # the DEM evaluator imports its scenario here
    if design is not None and hasattr(ev, "check_design"):
        ev.check_design(design)
    return ev


def evaluator_version(ev: Any) -> str:
    """The evaluator's code version (enters every run's cache key)."""
    return str(getattr(ev, "version", type(ev).__qualname__))


