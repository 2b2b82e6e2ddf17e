"""Study configuration: a TOML file read into dataclasses, validated up front.

Every problem is reported with the dotted path of the offending key, e.g.
``optimise.budget: must be ≥ 1 (got 0)`` or ``design.foo: unknown key (allowed: ...)``;
all problems of a file are collected and raised together as one :class:`StudyConfigError`.

Each section is a schema dataclass (:mod:`dem.schema`): every key's type, default, range and
meaning are written once, in its field; the rules across keys are :func:`_cross_problems`.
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
import typing
from dataclasses import field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field, StrictBool, StrictFloat, StrictInt, StrictStr
from pydantic.dataclasses import dataclass

from dem.schema import CONFIG
from dem.schema import validate as validate_schema
from optimise.confirm import LoopSettings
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

Acquisition = Literal["mean", "ei", "ucb"]
Direction = Literal["maximize", "minimize"]
DoeMethod = Literal["lhs", "sobol", "grid"]
ACQUISITIONS: tuple[str, ...] = typing.get_args(Acquisition)
DIRECTIONS: tuple[str, ...] = typing.get_args(Direction)
DOE_METHODS: tuple[str, ...] = typing.get_args(DoeMethod)
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_STUDY_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


class StudyConfigError(ValueError):
    """A study file is invalid; ``errors`` lists every problem as ``path: message``."""

    def __init__(self, errors: list[str], source: str | None = None) -> None:
        self.errors = list(errors)
        head = f"invalid study config {source}:\n  " if source else ""
        super().__init__(head + "\n  ".join(self.errors) if head else "\n".join(self.errors))


# --------------------------------------------------------------------------- value checks


def _check(problem: typing.Callable[[Any], str | None]) -> AfterValidator:
    """A field check from a function that returns what is wrong (or None)."""

    def run(value: Any) -> Any:
        msg = problem(value)
        if msg:
            raise ValueError(msg)
        return value

    return AfterValidator(run)


def _bounds_problem(b: list[float]) -> str | None:
    if len(b) != 2:
        return "must be [lower, upper]"
    if not b[0] < b[1]:
        return "empty range: the lower bound must be < the upper"
    return None


def _values_problem(v: list[str]) -> str | None:
    if not v:
        return "empty list of values"
    return None if len(set(v)) == len(v) else "values must be distinct"


Name = Annotated[StrictStr, _check(lambda v: None if _NAME_RE.match(v) else "input names must be identifiers")]
Bounds = Annotated[list[StrictFloat], _check(_bounds_problem), AfterValidator(tuple)]
Values = Annotated[list[StrictStr], _check(_values_problem)]
Scalar = StrictBool | StrictInt | StrictFloat | StrictStr


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True, config=CONFIG)
class StudySection:
    """``[study]``: name (used for the default results directory), master seed, description."""

    name: Annotated[StrictStr, _check(lambda v: None if _STUDY_NAME_RE.match(v) else
                                      "must be a plain name (letters, digits, _ . -)")] = Field(
        description="the study's name: the default results directory is results/<name>")
    seed: StrictInt = Field(0, ge=0, description="master seed: every run's seed derives from it")
    description: StrictStr = Field("", description="free text, shown in the report")


@dataclass(frozen=True, config=CONFIG)
class DesignSpace:
    """``[design]``: what varies.

    ``continuous`` maps an input to its (lower, upper) bounds; ``categorical`` maps an
    input to its allowed values (the optimiser works per combination, e.g. per loading
    mode); ``fixed`` holds constant inputs handed to every run (e.g. helical_angle = 15).
    """

    continuous: dict[Name, Bounds] = Field(min_length=1, description="input = [lower, upper]")
    categorical: dict[Name, Values] = Field(default_factory=dict, description="input = [value, ...]: one optimisation per combination")
    fixed: dict[StrictStr, Scalar] = Field(default_factory=dict, description="input = value, handed to every run")

    @property
    def groups(self) -> list[dict[str, str]]:
        """Every combination of categorical values (one optimisation per group)."""
        names = list(self.categorical)
        if not names:
            return [{}]
        return [dict(zip(names, combo)) for combo in itertools.product(*self.categorical.values())]


@dataclass(frozen=True, config=CONFIG)
class DemSection:
    """``[dem]``: which evaluator runs a design point, at which preset, with which overrides.

    ``evaluator`` is ``"dem:shearer"`` (the DEM scenario), ``"analytic:<name>"`` (a test
    function with a known optimum) or ``"python:<module>:<attr>"`` (a custom factory).
    ``overrides`` are merged into the scenario config (for analytic evaluators: their
    parameters such as ``noise``).
    """

    evaluator: Annotated[StrictStr, _check(spec_problem)] = Field(
        "dem:shearer", description='"dem:shearer", "analytic:<name>" or "python:<module>:<attr>"')
    preset: StrictStr = Field("smoke", description="the DEM preset the study answers for (smoke, lab, paper)")
    overrides: dict[StrictStr, Any] = Field(default_factory=dict, description="scenario config keys for every run")


@dataclass(frozen=True, config=CONFIG)
class DoeSection:
    """``[doe]``: the initial design of experiments, crossed with every categorical group.

    ``n`` points per group for ``lhs``/``sobol``; ``levels`` per continuous input for
    ``grid`` (an input with 1 level sits at the middle of its range); each point is run
    ``replicates`` times with different seeds; ``seed`` defaults to ``study.seed``.
    """

    method: DoeMethod = Field("lhs", description="lhs, sobol or grid")
    n: StrictInt = Field(8, ge=2, description="points per group (lhs, sobol)")
    levels: dict[StrictStr, Annotated[StrictInt, Field(ge=1)]] = Field(
        default_factory=dict, description="grid levels per continuous input")
    replicates: StrictInt = Field(1, ge=1, description="runs per point, each with its own seed")
    scramble: StrictBool = Field(True, description="scrambled Sobol' points")
    seed: StrictInt | None = Field(None, ge=0, description="default study.seed")


@dataclass(frozen=True, config=CONFIG)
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

    preset: StrictStr = Field(description="a DEM preset")
    cost: StrictFloat = Field(gt=0.0, description="one run's stated cost, core-seconds")
    doe_n: StrictInt = Field(ge=1, description="design-of-experiments points per group at this level")


@dataclass(frozen=True, config=CONFIG)
class SurrogateSection:
    """``[surrogate]``: outputs to model and extra keyword options for ``GPSurrogate``."""

    outputs: Annotated[list[StrictStr], _check(lambda v: None if v and len(set(v)) == len(v) else
                                               "must be a non-empty list of distinct names")] = Field(
        default_factory=lambda: ["loading_rate", "axial_velocity"], description="run outputs to model")
    seed: StrictInt | None = Field(None, ge=0, description="default study.seed")
    options: dict[StrictStr, Any] = Field(default_factory=dict, description="keyword options of GPSurrogate")


@dataclass(frozen=True, config=CONFIG)
class Constraint:
    """``[[optimise.constraints]]``: bounds on a predicted output mean (min and/or max)."""

    output: StrictStr = Field(description="a surrogate output")
    min: StrictFloat | None = Field(None, description="lowest allowed predicted mean")
    max: StrictFloat | None = Field(None, description="highest allowed predicted mean")


@dataclass(frozen=True, config=CONFIG)
class ParetoSection:
    """``[optimise.pareto]``: the multi-objective search (NSGA-II on the surrogate means)."""

    enabled: StrictBool = Field(True, description="run the Pareto search")
    objectives: list[StrictStr] = Field(default_factory=lambda: ["loading_rate", "axial_velocity"],
                                        description="two or more surrogate outputs")
    directions: list[Direction] = Field(default_factory=lambda: ["maximize", "maximize"],
                                        description="maximize or minimize, one per objective")
    n_trials: StrictInt = Field(400, ge=1, description="NSGA-II trials")
    population: StrictInt = Field(40, ge=2, description="NSGA-II population")


@dataclass(frozen=True, config=CONFIG)
class OptimiseSection(LoopSettings):
    """``[optimise]``: search of the surrogate and the confirm–refit loop (the loop's own settings,
    :class:`optimise.confirm.LoopSettings`, and these).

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

    objective: StrictStr = Field("loading_rate", description="the surrogate output to optimise")
    direction: Direction = Field("maximize", description="maximize or minimize")
    acquisition: Acquisition = Field("mean", description="what the search maximises: mean, ei or ucb")
    kappa: StrictFloat = Field(2.0, ge=0.0, description="ucb: mean + kappa × std")
    n_trials: StrictInt = Field(200, ge=1, description="optuna trials per group")
    infill: StrictInt = Field(0, ge=0, description="cost-aware infill rounds before the confirmations")
    budget_core_s: StrictFloat = Field(0.0, ge=0.0, description="cap on the stated core-seconds (with [[fidelities]]); 0 = none")
    storage: Annotated[StrictStr, _check(lambda v: _storage_problem(v))] = Field(
        "", description='"" (a journal in the results directory), "journal:PATH" or a database URL')
    constraints: list[Constraint] = Field(default_factory=list, description="bounds on predicted outputs")
    pareto: ParetoSection = Field(default_factory=ParetoSection, description="the multi-objective search")


@dataclass(frozen=True, config=CONFIG)
class ExecutionSection:
    """``[execution]``: where runs go.

    ``jobs`` = 0 means one per core; ``numba_threads`` = 0 means cores // jobs;
    ``scheduler`` is a Dask scheduler address (empty: local processes); a failed run is
    retried ``retries`` times; ``cache_dir`` defaults to ``<results>/cache``.
    """

    jobs: StrictInt = Field(0, ge=0, description="runs at a time; 0 = one per core")
    numba_threads: StrictInt = Field(0, ge=0, description="threads per run; 0 = cores // jobs")
    scheduler: Annotated[StrictStr, _check(lambda v: _scheduler_problem(v))] = Field(
        "", description="a Dask scheduler address [tcp://]HOST:PORT; empty = local processes")
    retries: StrictInt = Field(1, ge=0, description="retries of a failed run")
    cache_dir: StrictStr = Field("", description="run cache; default <results>/cache")


@dataclass(frozen=True, config=CONFIG)
class OutputsSection:
    """``[outputs]``: results directory (default ``results/<study.name>``), plots, report."""

    dir: StrictStr = Field("", description="results directory; default results/<study.name>")
    plots: StrictBool = Field(True, description="write the figures")
    report: StrictBool = Field(True, description="write report.md")


@dataclass(frozen=True, config=CONFIG)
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
    fidelities: list[FidelityLevel] = Field(default_factory=list, description=(
        "[[fidelities]]: the DEM presets of a multi-fidelity study, cheapest first; none = dem.preset alone"))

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
    if not isinstance(data, dict):
        raise StudyConfigError([f"(file): must be a table (got {type(data).__name__})"], source=source)
    cfg, errors = validate_schema(StudyConfig, _strip_nones(data))
    if cfg is None:
        raise StudyConfigError(errors, source=source)
    doe_n_given = "n" in (data.get("doe") or {})
    errors = _cross_problems(cfg, doe_n_given)
    if errors:
        raise StudyConfigError(errors, source=source)
    if cfg.fidelities:  # doe.n is the answering level's points (as with one fidelity)
        cfg = dataclasses.replace(cfg, doe=dataclasses.replace(cfg.doe, n=cfg.fidelities[-1].doe_n))
    return cfg


def _cross_problems(cfg: StudyConfig, doe_n_given: bool) -> list[str]:
    """The rules across keys, each as ``path: message`` (every key's own type and range were
    checked by the schema)."""
    errors: list[str] = []
    add = lambda path, msg: errors.append(f"{path}: {msg}")  # noqa: E731
    design, dem, doe = cfg.design, cfg.dem, cfg.doe
    continuous = design.continuous
    for key in design.categorical:
        if key in continuous:
            add(f"design.categorical.{key}", "already a continuous input")
    for key in design.fixed:
        if key in continuous or key in design.categorical:
            add(f"design.fixed.{key}", "is also a varied input")
    for key in dem.overrides:
        if key == "preset":
            add("dem.overrides.preset", "set the preset with dem.preset, not in overrides "
                f"(dem.preset is {dem.preset!r}; the manifest and the cache keys use it)")
        elif key == "seed":
            add("dem.overrides.seed", "run seeds are derived from study.seed (one per run, see runs.csv); "
                "change study.seed instead")
        elif key == "attempt":
            add(f"dem.overrides.{key}", "is set per run by the study runner")
        elif key in continuous or key in design.categorical or key in design.fixed:
            add(f"dem.overrides.{key}", "is a design input (in [design]); the design value would always win - "
                "remove it from overrides")
    for key in doe.levels:
        if key not in continuous:
            add(f"doe.levels.{key}", f"not a continuous input (have: {', '.join(continuous) or 'none'})")
    if doe.method == "grid" and not doe.levels:
        add("doe.levels", "a grid needs levels for at least one continuous input")
    if doe.method != "grid" and doe.levels:
        add("doe.levels", f"only used with method = \"grid\" (method is {doe.method!r})")
    outputs = cfg.surrogate.outputs
    opt = cfg.optimise
    if opt.objective not in outputs:
        add("optimise.objective", f"must be one of the surrogate outputs ({', '.join(outputs)}) (got {opt.objective!r})")
    for i, c in enumerate(opt.constraints):
        if c.output not in outputs:
            add(f"optimise.constraints[{i}].output",
                f"must be one of the surrogate outputs ({', '.join(outputs)}) (got {c.output!r})")
        if c.min is None and c.max is None:
            add(f"optimise.constraints[{i}]", "needs min and/or max")
        elif c.min is not None and c.max is not None and not c.min < c.max:
            add(f"optimise.constraints[{i}]", f"empty range [{c.min:g}, {c.max:g}]")
    pareto = opt.pareto
    if pareto.enabled:
        if len(pareto.objectives) < 2:
            add("optimise.pareto.objectives", "needs at least two objectives")
        for o in pareto.objectives:
            if o not in outputs:
                add("optimise.pareto.objectives", f"{o!r} is not a surrogate output ({', '.join(outputs)})")
        if len(pareto.directions) != len(pareto.objectives):
            add("optimise.pareto.directions", f"needs one direction per objective ({len(pareto.objectives)})")
    errors += _fidelity_problems(cfg, doe_n_given)
    if errors:
        return errors
    if opt.budget < cfg.doe_runs:
        add("optimise.budget", f"must be ≥ the {cfg.doe_runs} runs of the design of experiments (got {opt.budget})")
    if cfg.fidelities and 0 < opt.budget_core_s < cfg.doe_cost:
        add("optimise.budget_core_s", f"must be ≥ the {cfg.doe_cost:g} core-seconds of the design of experiments "
            f"(got {opt.budget_core_s:g})")
    if not cfg.fidelities and opt.budget_core_s:
        add("optimise.budget_core_s", "needs [[fidelities]] (their stated costs)")
    if cfg.surrogate.options:
        problem = _surrogate_options_problem(cfg.surrogate.options)
        if problem:
            add("surrogate.options", problem)
    return errors


def _fidelity_problems(cfg: StudyConfig, doe_n_given: bool) -> list[str]:
    """``[[fidelities]]``: the levels, cheapest first (see :class:`FidelityLevel`)."""
    levels, dem, doe = cfg.fidelities, cfg.dem, cfg.doe
    if not levels:  # [] is how to_dict() writes one fidelity
        return []
    errors: list[str] = []
    add = lambda path, msg: errors.append(f"{path}: {msg}")  # noqa: E731
    if len(levels) < 2:
        add("fidelities", "needs at least two levels, cheapest first (one fidelity is dem.preset alone: "
            "remove [[fidelities]])")
        return errors
    presets = [f.preset for f in levels]
    if len(set(presets)) != len(presets):
        add("fidelities", f"presets must be distinct (got {presets})")
    if presets[-1] != dem.preset:
        add(f"fidelities[{len(levels) - 1}].preset", f"the last (most expensive) level must be dem.preset "
            f"({dem.preset!r}), the preset the study answers for (got {presets[-1]!r})")
    for i in range(1, len(levels)):
        if levels[i].doe_n > levels[i - 1].doe_n:
            add(f"fidelities[{i}].doe_n", f"must be ≤ the {levels[i - 1].doe_n} points of the level below (each "
                f"level's points are a subset of the one below; got {levels[i].doe_n})")
    if doe.method == "grid":
        add("doe.method", "a grid cannot be nested across fidelities; use lhs or sobol with [[fidelities]]")
    if doe_n_given and doe.n != levels[-1].doe_n:
        add("doe.n", f"with [[fidelities]] each level sets its points (fidelities[i].doe_n); doe.n, if given, must "
            f"be the last level's {levels[-1].doe_n} (got {doe.n})")
    if levels[0].doe_n < 2:
        add("fidelities[0].doe_n", f"must be ≥ 2 (got {levels[0].doe_n})")
    return errors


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
