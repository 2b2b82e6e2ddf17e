"""Study configuration: a TOML file read into dataclasses, validated up front.

Every problem is reported with the dotted path of the offending key, e.g.
``optimise.budget: must be ≥ 1 (got 0)`` or ``design.foo: unknown key (allowed: ...)``;
all problems of a file are collected and raised together as one :class:`StudyConfigError`.

The format is documented, with an annotated example, in ``studies/README.md``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import inspect
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from studies.evaluators import spec_problem

__all__ = [
    "StudyConfigError",
    "StudyConfig",
    "StudySection",
    "DesignSpace",
    "DemSection",
    "DoeSection",
    "FidelityLevel",
    "SurrogateSection",
    "Constraint",
    "ParetoSection",
    "OptimiseSection",
    "ExecutionSection",
    "OutputsSection",
    "load_config",
    "parse_config",
    "canonical_json",
]

ACQUISITIONS = ("mean", "ei", "ucb")
DIRECTIONS = ("maximize", "minimize")
DOE_METHODS = ("lhs", "sobol", "grid")
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_STUDY_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


class StudyConfigError(ValueError):
    """A study file is invalid; ``errors`` lists every problem as ``path: message``."""

    def __init__(self, errors: list[str], source: str | None = None) -> None:
        self.errors = list(errors)
        head = f"invalid study config {source}:\n  " if source else ""
        super().__init__(head + "\n  ".join(self.errors) if head else "\n".join(self.errors))


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class StudySection:
    """``[study]``: name (used for the default results directory), master seed, description."""

    name: str
    seed: int = 0
    description: str = ""


@dataclass(frozen=True)
class DesignSpace:
    """``[design]``: what varies.

    ``continuous`` maps an input to its (lower, upper) bounds; ``categorical`` maps an
    input to its allowed values (the optimiser works per combination, e.g. per loading
    mode); ``fixed`` holds constant inputs handed to every run (e.g. helical_angle = 15).
    """

    continuous: dict[str, tuple[float, float]]
    categorical: dict[str, list[str]] = field(default_factory=dict)
    fixed: dict[str, Any] = field(default_factory=dict)

    @property
    def groups(self) -> list[dict[str, str]]:
        """Every combination of categorical values (one optimisation per group)."""
        names = list(self.categorical)
        if not names:
            return [{}]
        return [dict(zip(names, combo)) for combo in itertools.product(*self.categorical.values())]


@dataclass(frozen=True)
class DemSection:
    """``[dem]``: which evaluator runs a design point, at which preset, with which overrides.

    ``evaluator`` is ``"dem:shearer"`` (the DEM scenario), ``"analytic:<name>"`` (a test
    function with a known optimum) or ``"python:<module>:<attr>"`` (a custom factory).
    ``overrides`` are merged into the scenario config (for analytic evaluators: their
    parameters such as ``noise``).
    """

    evaluator: str = "dem:shearer"
    preset: str = "smoke"
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DoeSection:
    """``[doe]``: the initial design of experiments, crossed with every categorical group.

    ``n`` points per group for ``lhs``/``sobol``; ``levels`` per continuous input for
    ``grid`` (an input with 1 level sits at the middle of its range); each point is run
    ``replicates`` times with different seeds; ``seed`` defaults to ``study.seed``.
    """

    method: str = "lhs"
    n: int = 8
    levels: dict[str, int] = field(default_factory=dict)
    replicates: int = 1
    scramble: bool = True
    seed: int | None = None


@dataclass(frozen=True)
class FidelityLevel:
    """``[[fidelities]]``: one DEM preset of a multi-fidelity study; the levels cheapest first.

    ``cost`` is one run's cost in core-seconds, as measured and stated by the user: budgets and
    the report use it, not this host's timings, so the study decides the same on any host.
    ``doe_n`` is the number of design-of-experiments points per group at this level; it may not
    grow from one level to the next, and each level's points are a maximin subset of the level
    below (nested designs: the cheap and expensive runs meet at the same designs). The last
    level is ``dem.preset``, the one the study answers for: the search predicts there and every
    confirmation runs there.
    """

    preset: str
    cost: float
    doe_n: int


@dataclass(frozen=True)
class SurrogateSection:
    """``[surrogate]``: outputs to model and extra keyword options for ``GPSurrogate``."""

    outputs: list[str] = field(default_factory=lambda: ["loading_rate", "axial_velocity"])
    seed: int | None = None
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Constraint:
    """``[[optimise.constraints]]``: bounds on a predicted output mean (min and/or max)."""

    output: str
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class ParetoSection:
    """``[optimise.pareto]``: the multi-objective search (NSGA-II on the surrogate means)."""

    enabled: bool = True
    objectives: list[str] = field(default_factory=lambda: ["loading_rate", "axial_velocity"])
    directions: list[str] = field(default_factory=lambda: ["maximize", "maximize"])
    n_trials: int = 400
    population: int = 40


@dataclass(frozen=True)
class OptimiseSection:
    """``[optimise]``: search of the surrogate and the confirm–refit loop.

    ``budget`` is the total number of DEM runs of the study (design of experiments
    included); ``budget_core_s`` (with ``[[fidelities]]``; 0: none) caps their stated cost in
    core-seconds as well; ``tolerance`` is the largest move of the recommendation, as a fraction of
    each continuous input's range, that still counts as stable; ``confidence`` is the
    level of the predicted interval a confirmation must fall in; with ``indifference`` > 0 (a
    margin in objective units, e.g. points of loading rate) a group also stops when the
    surrogate is confident that moving from the confirmed design gains less than that
    (:mod:`optimise.confirm`). ``infill`` rounds (0: none) come between the design of experiments
    and the confirmations: each runs one design per group, at the design *and fidelity* of the
    largest expected improvement per stated core-second (:mod:`optimise.infill`), keeping back
    what one round of confirmations costs.
    """

    objective: str = "loading_rate"
    direction: str = "maximize"
    acquisition: str = "mean"
    kappa: float = 2.0
    n_trials: int = 200
    top_k: int = 1
    replicates: int = 2
    tolerance: float = 0.02
    confidence: float = 0.95
    indifference: float = 0.0
    infill: int = 0
    budget: int = 40
    budget_core_s: float = 0.0
    max_iterations: int = 8
    storage: str = ""
    constraints: list[Constraint] = field(default_factory=list)
    pareto: ParetoSection = field(default_factory=ParetoSection)


@dataclass(frozen=True)
class ExecutionSection:
    """``[execution]``: where runs go.

    ``jobs`` = 0 means one per core; ``numba_threads`` = 0 means cores // jobs;
    ``scheduler`` is a Dask scheduler address (empty: local processes); a failed run is
    retried ``retries`` times; ``cache_dir`` defaults to ``<results>/cache``.
    """

    jobs: int = 0
    numba_threads: int = 0
    scheduler: str = ""
    retries: int = 1
    cache_dir: str = ""


@dataclass(frozen=True)
class OutputsSection:
    """``[outputs]``: results directory (default ``results/<study.name>``), plots, report."""

    dir: str = ""
    plots: bool = True
    report: bool = True


@dataclass(frozen=True)
class StudyConfig:
    """A validated study file."""

    study: StudySection
    design: DesignSpace
    dem: DemSection = field(default_factory=DemSection)
    doe: DoeSection = field(default_factory=DoeSection)
    surrogate: SurrogateSection = field(default_factory=SurrogateSection)
    optimise: OptimiseSection = field(default_factory=OptimiseSection)
    execution: ExecutionSection = field(default_factory=ExecutionSection)
    outputs: OutputsSection = field(default_factory=OutputsSection)
    fidelities: list[FidelityLevel] = field(default_factory=list)

    # -- derived values
    @property
    def presets(self) -> list[str]:
        """The DEM presets the study runs, cheapest first (``[dem.preset]`` with one fidelity)."""
        return [f.preset for f in self.fidelities] or [self.dem.preset]

    def run_cost(self, preset: str) -> float | None:
        """Stated core-seconds of one run at ``preset`` (None with one fidelity)."""
        for f in self.fidelities:
            if f.preset == preset:
                return f.cost
        return None

    @property
    def doe_seed(self) -> int:
        return self.study.seed if self.doe.seed is None else self.doe.seed

    @property
    def surrogate_seed(self) -> int:
        return self.study.seed if self.surrogate.seed is None else self.surrogate.seed

    @property
    def doe_points_per_group(self) -> int:
        """Distinct design points per categorical group in the design of experiments."""
        if self.doe.method == "grid":
            return math.prod(self.doe.levels.get(k, 1) for k in self.design.continuous)
        return self.doe.n

    @property
    def doe_runs(self) -> int:
        """DEM runs of the design of experiments (all groups, all replicates, all fidelities)."""
        points = sum(f.doe_n for f in self.fidelities) if self.fidelities else self.doe_points_per_group
        return points * len(self.design.groups) * self.doe.replicates

    @property
    def doe_cost(self) -> float:
        """Stated core-seconds of the design of experiments (0 with one fidelity)."""
        return sum(f.doe_n * f.cost for f in self.fidelities) * len(self.design.groups) * self.doe.replicates

    def results_dir(self) -> Path:
        return Path(self.outputs.dir) if self.outputs.dir else Path("results") / self.study.name

    def to_dict(self) -> dict[str, Any]:
        """The fully resolved config as plain JSON-able data."""
        return _jsonable(dataclasses.asdict(self))

    def results_hash(self) -> str:
        """sha256 of everything that determines the numbers (not where or how it runs)."""
        d = self.to_dict()
        d.pop("execution", None)
        d.pop("outputs", None)
        for section, key, default in _NEWER_KEYS:  # at their default: the hash of the releases before them
            if d[section].get(key) == default:
                d[section].pop(key)
        return hashlib.sha256(canonical_json(d).encode()).hexdigest()

    def with_execution(self, **changes: Any) -> "StudyConfig":
        """A copy with some ``[execution]`` values replaced (CLI flags); re-validated."""
        changes = {k: v for k, v in changes.items() if v is not None}
        data = self.to_dict()
        data["execution"].update(changes)
        return parse_config(_strip_nones(data))



# keys added after 0.5.0, left out of the results hash at their default so that results
# directories of earlier studies still resume
_NEWER_KEYS = (("optimise", "infill", 0),)


def canonical_json(obj: Any) -> str:
    """Canonical JSON (sorted keys, no spaces, exact float repr) used for hashing."""
    return json.dumps(_jsonable(obj), sort_keys=True, separators=(",", ":"), allow_nan=True)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalar
        return obj.item()
    return obj


def _strip_nones(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _strip_nones(v) for k, v in d.items() if v is not None}
    if isinstance(d, list):
        return [_strip_nones(v) for v in d]
    return d


# --------------------------------------------------------------------------- reading


class _Errors:
    def __init__(self) -> None:
        self.items: list[str] = []

    def add(self, path: str, msg: str) -> None:
        self.items.append(f"{path}: {msg}")


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"


_MISSING = object()


class _Table:
    """Reads one TOML table, checking types and remembering which keys were used."""

    def __init__(self, data: Any, path: str, errors: _Errors) -> None:
        self.path = path
        self.errors = errors
        if not isinstance(data, dict):
            errors.add(path, f"must be a table (got {_describe(data)})")
            data = {}
        self.data = data
        self.allowed: list[str] = []

    def _p(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def get(self, key: str, kind: str, default: Any = _MISSING,
            check: Callable[[Any], str | None] | None = None) -> Any:
        """Value of ``key`` converted to ``kind``; on error records it and returns ``default``."""
        self.allowed.append(key)
        path = self._p(key)
        if self.data.get(key) is None:  # TOML has no null; None = unset (from to_dict())
            if default is _MISSING:
                self.errors.add(path, f"required key missing ({_KIND_TEXT[kind]})")
                return None
            return default
        value = self.data[key]
        ok, converted = _convert(value, kind)
        if not ok:
            self.errors.add(path, f"must be {_KIND_TEXT[kind]} (got {_describe(value)})")
            return None if default is _MISSING else default
        if check is not None:
            problem = check(converted)
            if problem:
                self.errors.add(path, f"{problem} (got {converted!r})")
                return None if default is _MISSING else default
        return converted

    def sub(self, key: str) -> "_Table":
        self.allowed.append(key)
        return _Table(self.data.get(key, {}), self._p(key), self.errors)

    def finish(self) -> None:
        for key in self.data:
            if key not in self.allowed:
                allowed = ", ".join(self.allowed) or "none"
                self.errors.add(self._p(key), f"unknown key (allowed: {allowed})")


_KIND_TEXT = {
    "int": "an integer",
    "float": "a number",
    "str": "a string",
    "bool": "true or false",
    "list[str]": "a list of strings",
    "list[float]": "a list of numbers",
    "table": "a table",
    "scalar": "a number, string or boolean",
}


def _convert(value: Any, kind: str) -> tuple[bool, Any]:
    if kind == "int":
        return (isinstance(value, int) and not isinstance(value, bool)), value
    if kind == "float":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        return ok, float(value) if ok else value
    if kind == "str":
        return isinstance(value, str), value
    if kind == "bool":
        return isinstance(value, bool), value
    if kind == "list[str]":
        return isinstance(value, list) and all(isinstance(v, str) for v in value), value
    if kind == "list[float]":
        ok = isinstance(value, list) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        return ok, [float(v) for v in value] if ok else value
    if kind == "table":
        return isinstance(value, dict), value
    if kind == "scalar":
        return isinstance(value, (int, float, str, bool)), value
    raise AssertionError(kind)


def _ge(lo: float) -> Callable[[Any], str | None]:
    return lambda v: None if v >= lo else f"must be ≥ {lo:g}"


def _between_open(lo: float, hi: float) -> Callable[[Any], str | None]:
    return lambda v: None if lo < v < hi else f"must lie strictly between {lo:g} and {hi:g}"


def _one_of(options: tuple[str, ...]) -> Callable[[Any], str | None]:
    return lambda v: None if v in options else f"must be one of {', '.join(options)}"


def _finite(v: float) -> str | None:
    return None if math.isfinite(v) else "must be finite"


# --------------------------------------------------------------------------- parsing


def load_config(path: str | Path) -> StudyConfig:
    """Read and validate a study TOML file; raises :class:`StudyConfigError`."""
    path = Path(path)
    if path.is_dir():
        hint = (f" (it is a results directory: `drumopt study resume {path}`)"
                if (path / "study.toml").exists() else "")
        raise ValueError(f"{path} is a directory; give a study TOML file{hint}")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"study file not found: {path}") from None
    except UnicodeDecodeError as exc:
        raise StudyConfigError([f"(file): not UTF-8 text ({exc})"], source=str(path)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyConfigError([f"(file): not valid TOML: {exc}"], source=str(path)) from None
    return parse_config(data, source=str(path))


def parse_config(data: dict[str, Any], source: str | None = None) -> StudyConfig:
    """Validate a study given as a dict (parsed TOML); raises :class:`StudyConfigError`."""
    errors = _Errors()
    root = _Table(data, "", errors)

    # [study]
    t = root.sub("study")
    if "study" not in data:
        errors.add("study", "required table missing (needs at least name = \"...\")")
    study = StudySection(
        name=t.get("name", "str", "unnamed" if "study" not in data else _MISSING,
                   check=lambda v: None if _STUDY_NAME_RE.match(v) else
                   "must be a plain name (letters, digits, _ . -)") or "unnamed",
        seed=t.get("seed", "int", 0, check=_ge(0)),
        description=t.get("description", "str", ""),
    )
    t.finish()

    # [design]
    t = root.sub("design")
    if "design" not in data:
        errors.add("design", "required table missing (needs [design.continuous])")
    cont_t = t.sub("continuous")
    continuous: dict[str, tuple[float, float]] = {}
    for key in list(cont_t.data):
        p = f"design.continuous.{key}"
        bounds = cont_t.get(key, "list[float]")
        if bounds is None:
            continue
        if not _NAME_RE.match(key):
            errors.add(p, "input names must be identifiers")
        elif len(bounds) != 2:
            errors.add(p, f"must be [lower, upper] (got {len(bounds)} numbers)")
        elif not all(math.isfinite(b) for b in bounds):
            errors.add(p, f"bounds must be finite (got {bounds})")
        elif not bounds[0] < bounds[1]:
            errors.add(p, f"empty range [{bounds[0]:g}, {bounds[1]:g}] (lower bound must be < upper)")
        else:
            continuous[key] = (bounds[0], bounds[1])
    cont_t.finish()
    if "design" in data and not cont_t.data:
        errors.add("design.continuous", "must name at least one continuous input")
    cat_t = t.sub("categorical")
    categorical: dict[str, list[str]] = {}
    for key in list(cat_t.data):
        p = f"design.categorical.{key}"
        values = cat_t.get(key, "list[str]")
        if values is None:
            continue
        if not _NAME_RE.match(key):
            errors.add(p, "input names must be identifiers")
        elif not values:
            errors.add(p, "empty list of values")
        elif len(set(values)) != len(values):
            errors.add(p, f"values must be distinct (got {values})")
        elif key in continuous:
            errors.add(p, "already a continuous input")
        else:
            categorical[key] = values
    cat_t.finish()
    fix_t = t.sub("fixed")
    fixed: dict[str, Any] = {}
    for key in list(fix_t.data):
        value = fix_t.get(key, "scalar")
        if value is None:
            continue
        if key in continuous or key in categorical:
            errors.add(f"design.fixed.{key}", "is also a varied input")
        else:
            fixed[key] = value
    fix_t.finish()
    t.finish()
    design = DesignSpace(continuous=continuous, categorical=categorical, fixed=fixed)

    # [dem]
    t = root.sub("dem")
    dem = DemSection(
        evaluator=t.get("evaluator", "str", "dem:shearer", check=_evaluator_problem),
        preset=t.get("preset", "str", "smoke"),
        overrides=t.get("overrides", "table", {}),
    )
    t.finish()
    for key in dem.overrides:
        if key == "preset":
            errors.add("dem.overrides.preset", "set the preset with dem.preset, not in overrides "
                       f"(dem.preset is {dem.preset!r}; the manifest and the cache keys use it)")
        elif key == "seed":
            errors.add("dem.overrides.seed", "run seeds are derived from study.seed (one per run, "
                       "see runs.csv); change study.seed instead")
        elif key in ("attempt",):
            errors.add(f"dem.overrides.{key}", "is set per run by the study runner")
        elif key in design.continuous or key in design.categorical or key in design.fixed:
            errors.add(f"dem.overrides.{key}", "is a design input (in [design]); the design "
                       "value would always win - remove it from overrides")

    # [doe]
    t = root.sub("doe")
    method = t.get("method", "str", "lhs", check=_one_of(DOE_METHODS))
    levels_t = t.sub("levels")
    levels: dict[str, int] = {}
    for key in list(levels_t.data):
        v = levels_t.get(key, "int", None, check=_ge(1))
        if v is None:
            continue
        if key not in continuous:
            errors.add(f"doe.levels.{key}", f"not a continuous input (have: {', '.join(continuous) or 'none'})")
        else:
            levels[key] = v
    levels_t.finish()
    doe = DoeSection(
        method=method,
        n=t.get("n", "int", 8, check=_ge(2)),
        levels=levels,
        replicates=t.get("replicates", "int", 1, check=_ge(1)),
        scramble=t.get("scramble", "bool", True),
        seed=t.get("seed", "int", None, check=_ge(0)),
    )
    if method == "grid" and not levels:
        errors.add("doe.levels", "a grid needs levels for at least one continuous input")
    if method != "grid" and levels:
        errors.add("doe.levels", f"only used with method = \"grid\" (method is {method!r})")
    t.finish()

    # [surrogate]
    t = root.sub("surrogate")
    surrogate = SurrogateSection(
        outputs=t.get("outputs", "list[str]", ["loading_rate", "axial_velocity"],
                      check=lambda v: None if v and len(set(v)) == len(v) else
                      "must be a non-empty list of distinct names"),
        seed=t.get("seed", "int", None, check=_ge(0)),
        options=t.get("options", "table", {}),
    )
    t.finish()
    outputs = surrogate.outputs

    def _output_check(v: str) -> str | None:
        return None if v in outputs else f"must be one of the surrogate outputs ({', '.join(outputs)})"

    # [optimise]
    t = root.sub("optimise")
    constraints: list[Constraint] = []
    cons_raw = t.data.get("constraints", [])
    t.allowed.append("constraints")
    if not isinstance(cons_raw, list):
        errors.add("optimise.constraints", "must be an array of tables ([[optimise.constraints]])")
        cons_raw = []
    for i, c in enumerate(cons_raw):
        ct = _Table(c, f"optimise.constraints[{i}]", errors)
        cons = Constraint(
            output=ct.get("output", "str", check=_output_check),
            min=ct.get("min", "float", None, check=_finite),
            max=ct.get("max", "float", None, check=_finite),
        )
        ct.finish()
        if cons.min is None and cons.max is None:
            errors.add(f"optimise.constraints[{i}]", "needs min and/or max")
        elif cons.min is not None and cons.max is not None and not cons.min < cons.max:
            errors.add(f"optimise.constraints[{i}]", f"empty range [{cons.min:g}, {cons.max:g}]")
        if cons.output is not None:
            constraints.append(cons)
    pt = t.sub("pareto")
    pareto = ParetoSection(
        enabled=pt.get("enabled", "bool", True),
        objectives=pt.get("objectives", "list[str]", ["loading_rate", "axial_velocity"]),
        directions=pt.get("directions", "list[str]", ["maximize", "maximize"]),
        n_trials=pt.get("n_trials", "int", 400, check=_ge(1)),
        population=pt.get("population", "int", 40, check=_ge(2)),
    )
    pt.finish()
    if pareto.enabled:
        if len(pareto.objectives) < 2:
            errors.add("optimise.pareto.objectives", "needs at least two objectives")
        for o in pareto.objectives:
            if o not in outputs:
                errors.add("optimise.pareto.objectives",
                           f"{o!r} is not a surrogate output ({', '.join(outputs)})")
        if len(pareto.directions) != len(pareto.objectives):
            errors.add("optimise.pareto.directions",
                       f"needs one direction per objective ({len(pareto.objectives)})")
        for d in pareto.directions:
            if d not in DIRECTIONS:
                errors.add("optimise.pareto.directions", f"{d!r} must be one of {', '.join(DIRECTIONS)}")
    optimise = OptimiseSection(
        objective=t.get("objective", "str", "loading_rate", check=_output_check),
        direction=t.get("direction", "str", "maximize", check=_one_of(DIRECTIONS)),
        acquisition=t.get("acquisition", "str", "mean", check=_one_of(ACQUISITIONS)),
        kappa=t.get("kappa", "float", 2.0, check=_ge(0)),
        n_trials=t.get("n_trials", "int", 200, check=_ge(1)),
        top_k=t.get("top_k", "int", 1, check=_ge(1)),
        replicates=t.get("replicates", "int", 2, check=_ge(1)),
        tolerance=t.get("tolerance", "float", 0.02, check=_between_open(0, 1)),
        confidence=t.get("confidence", "float", 0.95, check=_between_open(0, 1)),
        indifference=t.get("indifference", "float", 0.0, check=_ge(0)),
        infill=t.get("infill", "int", 0, check=_ge(0)),
        budget=t.get("budget", "int", 40, check=_ge(1)),
        budget_core_s=t.get("budget_core_s", "float", 0.0, check=_ge(0)),
        max_iterations=t.get("max_iterations", "int", 8, check=_ge(1)),
        storage=t.get("storage", "str", "", check=_storage_problem),
        constraints=constraints,
        pareto=pareto,
    )
    t.finish()

    # [execution]
    t = root.sub("execution")
    execution = ExecutionSection(
        jobs=t.get("jobs", "int", 0, check=_ge(0)),
        numba_threads=t.get("numba_threads", "int", 0, check=_ge(0)),
        scheduler=t.get("scheduler", "str", "", check=_scheduler_problem),
        retries=t.get("retries", "int", 1, check=_ge(0)),
        cache_dir=t.get("cache_dir", "str", ""),
    )
    t.finish()

    # [outputs]
    t = root.sub("outputs")
    outputs_s = OutputsSection(
        dir=t.get("dir", "str", ""),
        plots=t.get("plots", "bool", True),
        report=t.get("report", "bool", True),
    )
    t.finish()

    # [[fidelities]]
    fidelities = _parse_fidelities(data, root, errors, dem, doe, "n" in (data.get("doe") or {}))
    if fidelities:  # doe.n is the answering level's points (as with one fidelity)
        doe = dataclasses.replace(doe, n=fidelities[-1].doe_n)
    root.finish()

    cfg = StudyConfig(study=study, design=design, dem=dem, doe=doe, surrogate=surrogate,
                      optimise=optimise, execution=execution, outputs=outputs_s,
                      fidelities=fidelities)
    if not errors.items and design.continuous:
        if cfg.optimise.budget < cfg.doe_runs:
            errors.add("optimise.budget",
                       f"must be ≥ the {cfg.doe_runs} runs of the design of experiments "
                       f"(got {cfg.optimise.budget})")
        if fidelities and 0 < cfg.optimise.budget_core_s < cfg.doe_cost:
            errors.add("optimise.budget_core_s",
                       f"must be ≥ the {cfg.doe_cost:g} core-seconds of the design of experiments "
                       f"(got {cfg.optimise.budget_core_s:g})")
        if not fidelities and cfg.optimise.budget_core_s:
            errors.add("optimise.budget_core_s", "needs [[fidelities]] (their stated costs)")
        if cfg.surrogate.options:
            problem = _surrogate_options_problem(cfg.surrogate.options)
            if problem:
                errors.add("surrogate.options", problem)
    if errors.items:
        raise StudyConfigError(errors.items, source=source)
    return cfg


def _parse_fidelities(data: dict[str, Any], root: _Table, errors: _Errors, dem: DemSection,
                      doe: DoeSection, doe_n_given: bool) -> list[FidelityLevel]:
    """``[[fidelities]]``: the levels, cheapest first (see :class:`FidelityLevel`)."""
    raw = data.get("fidelities")
    root.allowed.append("fidelities")
    if raw is None or raw == []:  # [] is how to_dict() writes one fidelity
        return []
    if not isinstance(raw, list):
        errors.add("fidelities", "must be an array of tables ([[fidelities]])")
        return []
    levels: list[FidelityLevel] = []
    for i, entry in enumerate(raw):
        ft = _Table(entry, f"fidelities[{i}]", errors)
        level = FidelityLevel(preset=ft.get("preset", "str"),
                              cost=ft.get("cost", "float", check=lambda v: None if v > 0 and math.isfinite(v)
                                          else "must be a positive number of core-seconds per run"),
                              doe_n=ft.get("doe_n", "int", check=_ge(1)))
        ft.finish()
        if None not in (level.preset, level.cost, level.doe_n):
            levels.append(level)
    if len(raw) < 2:
        errors.add("fidelities", "needs at least two levels, cheapest first (one fidelity is "
                   "dem.preset alone: remove [[fidelities]])")
    if len(levels) != len(raw) or len(levels) < 2:
        return []
    presets = [f.preset for f in levels]
    if len(set(presets)) != len(presets):
        errors.add("fidelities", f"presets must be distinct (got {presets})")
    if presets[-1] != dem.preset:
        errors.add(f"fidelities[{len(levels) - 1}].preset",
                   f"the last (most expensive) level must be dem.preset ({dem.preset!r}), the preset "
                   f"the study answers for (got {presets[-1]!r})")
    for i in range(1, len(levels)):
        if levels[i].doe_n > levels[i - 1].doe_n:
            errors.add(f"fidelities[{i}].doe_n", f"must be ≤ the {levels[i - 1].doe_n} points of the "
                       f"level below (each level's points are a subset of the one below; got {levels[i].doe_n})")
    if doe.method == "grid":
        errors.add("doe.method", "a grid cannot be nested across fidelities; use lhs or sobol with [[fidelities]]")
    if doe_n_given and doe.n != levels[-1].doe_n:
        errors.add("doe.n", f"with [[fidelities]] each level sets its points (fidelities[i].doe_n); "
                   f"doe.n, if given, must be the last level's {levels[-1].doe_n} (got {doe.n})")
    if levels[0].doe_n < 2:
        errors.add("fidelities[0].doe_n", f"must be ≥ 2 (got {levels[0].doe_n})")
    return levels


def _evaluator_problem(spec: str) -> str | None:
    return spec_problem(spec)


_SCHEDULER = re.compile(r"^((tcp|tls|ucx|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):[0-9]{1,5}$"
                        r"|^inproc://\S+$")


def _scheduler_problem(address: str) -> str | None:
    """A Dask scheduler address is [protocol://]host:port (checked before any connection)."""
    if address == "" or _SCHEDULER.match(address):
        port = address.rsplit(":", 1)[-1]
        if address.startswith("inproc://") or address == "" or 0 < int(port) < 65536:
            return None
    return ("must be empty (local processes) or a Dask scheduler address [tcp://]HOST:PORT "
            "(e.g. tcp://10.0.0.5:8786; ports 1-65535)")


def _storage_problem(url: str) -> str | None:
    if url == "" or url.startswith("journal:") or "://" in url:
        return None
    return 'must be empty (a journal file in the results directory), "journal:PATH" or a database URL'


_RESERVED_SURROGATE_ARGS = {"inputs", "categorical", "outputs", "seed", "fidelity"}


def _surrogate_options_problem(options: dict[str, Any]) -> str | None:
    """Check ``surrogate.options`` against GPSurrogate's signature, when it is importable."""
    bad = sorted(set(options) & _RESERVED_SURROGATE_ARGS)
    if bad:
        return f"{', '.join(bad)} are set from [design]/[surrogate]/[[fidelities]], not in options"
    from surrogate import GPSurrogate  # here, not at the top: sklearn's import is slow and rarely needed

    params = inspect.signature(GPSurrogate).parameters
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return None
    unknown = sorted(set(options) - set(params))
    if unknown:
        allowed = sorted(set(params) - _RESERVED_SURROGATE_ARGS)
        return f"unknown GPSurrogate option(s) {', '.join(unknown)} (allowed: {', '.join(allowed)})"
    return None
