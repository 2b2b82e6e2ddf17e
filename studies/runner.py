"""The study runner: config -> DEM runs -> surrogate -> search -> confirmations -> results.

:func:`run_study` does everything ``drumopt study run`` does. The results directory::

    study.toml              the study file, verbatim
    config.resolved.json    every value, defaults filled in
    run.json                where and how it ran (results/cache dirs, jobs, scheduler)
    state.json              progress (read by ``drumopt study status``)
    manifest.json           config hash, seeds, versions, host, counts
    runs.csv                every DEM run: inputs, seed, status, attempts, wall and CPU time, metrics
    surrogate/              the final fitted surrogate (GPSurrogate.save)
    recommendations.csv     per group: design, predicted mean ± std, confirmed mean ± std, agreement
    confirmations.csv       every confirmed candidate of every iteration
    iterations.csv          the recommendation per group and iteration (convergence)
    infill.csv              with optimise.infill: each infill run's design, fidelity and augmented EI
    pareto.csv              the Pareto set per group (when enabled)
    optuna.journal          the optuna studies (unless optimise.storage names another)
    plots/*.png, report.md
    cache/                  one JSON per DEM run, keyed by the hash of its resolved config

Runs are content-addressed: a run whose key is in the cache is loaded, not run, so an
interrupted study resumes where it stopped and a repeated one runs nothing. The key hashes the
run as the evaluator resolves it (for the DEM: the scenario's full config, every preset value
filled in), so an edited preset or default never reuses a stale run. One process at a time
works on a directory (``.drumopt.lock``, :mod:`studies.lock`); paths in ``run.json`` are
relative to the directory, so it can be moved and resumed; unreadable bookkeeping files and
cache entries are set aside and redone (:func:`studies.cache.set_aside`). Every run's seed
is derived from the study seed, and the searches are seeded, so the same config gives the
same runs in the same order with the same numbers.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from optimise.confirm import ConfirmationLoop, Request
from optimise.infill import choose_infill
from optimise.search import Bound, Candidate, group_label, pareto_front, recommend
from optimise.storage import open_storage
from studies import report as _report
from studies.cache import (RunCache, atomic_write_text, code_version, read_json, run_key,
                           run_result_problem)
from studies.config import StudyConfig, canonical_json, load_config
from studies.doe import derive_seed, design_points, fidelity_points, run_seed, STAGES
from studies.evaluators import check_available, evaluator_version, is_analytic
from studies.executors import Executor, Task, make_executor
from studies.lock import LOCK_FILE, StudyLock
from studies.results import SURROGATE_DIR, read_state

__all__ = ["RunSpec", "StudyRunner", "run_study", "resume_study", "read_state",
           "SurrogateFactory", "default_surrogate_factory", "RUN_COLUMNS", "TIMING_COLUMNS",
           "StudyMismatch", "StudyFailed"]

SurrogateFactory = Callable[[StudyConfig], Any]
RUN_COLUMNS = ["run", "stage", "iteration", "group", "point", "replicate"]
# runs.csv columns that measure the host, not the study: the only ones that may differ between
# two runs of the same study with the same seed (s; cpu_time_s counts every thread of the worker)
TIMING_COLUMNS = ("wall_time_s", "cpu_time_s")


class StudyMismatch(ValueError):
    """The results directory holds a different study."""


class StudyFailed(RuntimeError):
    """No group of the study has a successful run: there is nothing to fit or recommend."""


GROUP_FAILED = "failed (no successful run)"
_STUDY_MARKERS = ("config.resolved.json", "study.toml", "state.json", "manifest.json")


def default_surrogate_factory(cfg: StudyConfig) -> Any:
    """An unfitted ``GPSurrogate`` configured from the study."""
    try:
        from surrogate import GPSurrogate
    except ImportError as exc:  # pragma: no cover - depends on the checkout
        raise RuntimeError(f"the surrogate package is not available ({exc})") from None
    fidelity = {"preset": cfg.presets} if cfg.fidelities else None
    return GPSurrogate(inputs=dict(cfg.design.continuous), categorical=dict(cfg.design.categorical),
                       outputs=list(cfg.surrogate.outputs), seed=cfg.surrogate_seed,
                       fidelity=fidelity, **cfg.surrogate.options)


@dataclass(frozen=True)
class RunSpec:
    """One planned DEM run."""

    run: int
    stage: str
    iteration: int
    group: str
    point: int
    replicate: int
    design: dict[str, Any]
    seed: int
    key: str
    config: dict[str, Any]
    preset: str = ""

    def meta(self) -> dict[str, Any]:
        return {"run": self.run, "stage": self.stage, "iteration": self.iteration,
                "group": self.group, "point": self.point, "replicate": self.replicate,
                "preset": self.preset}


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Scalar metrics of a run summary; nested dicts as ``a.b``, short numeric lists as ``a.0``."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, name + "."))
        elif isinstance(v, (list, tuple)) and 0 < len(v) <= 16 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            out.update({f"{name}.{i}": x for i, x in enumerate(v)})
        elif isinstance(v, (bool, int, float, str)) or v is None:
            out[name] = v
    return out


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {"drumopt": code_version(), "python": platform.python_version()}
    for pkg in ("numpy", "scipy", "scikit-learn", "optuna", "pandas", "numba", "matplotlib",
                "distributed"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    return out


def _git_commit() -> dict[str, Any]:
    import subprocess

    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip() != ""
        return {"commit": commit, "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {}


class _Progress:
    """Progress over DEM runs: a tqdm bar on a terminal; otherwise (a log file, CI, nohup)
    one line per finished run on ``stream``, so that a log shows the study moving."""

    def __init__(self, enabled: bool, name: str, *, log: bool = False, stream: Any = None) -> None:
        self.bar = None
        self.name = name
        self.stream = stream if stream is not None else sys.stdout
        self.log = log and not enabled
        self.total = 0
        self.count = 0
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=0, desc=f"{name}: DEM runs", unit="run", dynamic_ncols=True,
                            file=sys.stderr)
        self.info: dict[str, str] = {}

    def plan(self, n: int) -> None:
        self.total += n
        if self.bar is not None:
            self.bar.total = (self.bar.total or 0) + n
            self.bar.refresh()

    def done(self, n: int = 1, line: str = "") -> None:
        """``n`` runs finished; ``line`` says what the one run gave (logged without a bar)."""
        self.count += n
        if self.bar is not None:
            self.bar.update(n)
        elif self.log and line:
            print(f"{self.name}: run {self.count}/{self.total} {line}", file=self.stream, flush=True)

    def note(self, **info: str) -> None:
        self.info.update(info)
        if self.bar is not None:
            self.bar.set_postfix_str("; ".join(f"{k} {v}" for k, v in self.info.items()))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _run_line(row: dict[str, Any], outputs: list[str], cached: bool, show_preset: bool = False) -> str:
    """One run in one line: stage, group (and preset, with several), design, status, wall
    time, surrogate outputs."""
    design = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row["design"].items())
    where = f" @{row['preset']}" if show_preset else ""
    head = f"[{row['stage']} {row['group']}{where}] {design}, seed {row['seed']}: {row['status']}"
    if cached:
        head += " (cached)"
    elif isinstance(row.get("wall_time_s"), (int, float)) and math.isfinite(row["wall_time_s"]):
        head += f" in {row['wall_time_s']:.0f} s"
    if row["status"] == "ok":
        vals = [f"{o} {row[o]:.4g}" for o in outputs
                if isinstance(row.get(o), (int, float)) and math.isfinite(row[o])]
        return head + ("; " + ", ".join(vals) if vals else "")
    err = str(row.get("error", "")).splitlines()
    return head + (f": {err[0][:160]}" if err else "")


@dataclass
class StudyResult:
    """What :func:`run_study` returns (everything is also written to ``out_dir``)."""

    out_dir: Path
    runs: pd.DataFrame
    recommendations: pd.DataFrame
    confirmations: pd.DataFrame
    iterations: pd.DataFrame
    pareto: pd.DataFrame
    model: Any
    status: dict[str, str]
    executed: int = 0
    from_cache: int = 0
    wall_time_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


class StudyRunner:
    """Runs one study into one results directory (see module docstring)."""

    def __init__(self, cfg: StudyConfig, out_dir: str | Path | None = None, *,
                 source_text: str | None = None, progress: bool | None = None,
                 surrogate_factory: SurrogateFactory | None = None,
                 retry_failed: bool = False, cache_dir: str | Path | None = None,
                 allow_python_evaluator: bool = False, log_runs: bool = True) -> None:
        self.cfg = cfg
        self.log_runs = bool(log_runs)  # without a progress bar, one line per finished run
        self.allow_python = bool(allow_python_evaluator)
        self.out = Path(out_dir) if out_dir is not None else cfg.results_dir()
        self.source_text = source_text
        self.progress_enabled = (sys.stderr.isatty() if progress is None else progress)
        self.surrogate_factory = surrogate_factory or default_surrogate_factory
        self.retry_failed = retry_failed
        cdir = cache_dir or cfg.execution.cache_dir or (self.out / "cache")
        self.cache = RunCache(Path(cdir).resolve(), check=run_result_problem)
        self.records: dict[int, dict[str, Any]] = {}
        self.specs: list[RunSpec] = []
        self.executed = 0
        self.from_cache = 0
        self._executor: Executor | None = None
        self._progress: _Progress | None = None
        self._eval_version = ""
        self._phase = "starting"
        self._loop: ConfirmationLoop | None = None
        self._started = _now()
        self._evs: dict[str, Any] = {}  # one evaluator per preset (fidelity level)
        self._infill_rows: list[dict[str, Any]] = []

    # ------------------------------------------------------------------ the study
    def check_paths(self) -> None:
        """Every place the study will write, checked before any work (ValueError naming it)."""
        out = self.out
        if out.exists() and not out.is_dir():
            raise ValueError(f"results directory {out} exists and is not a directory; "
                             "choose another --out")
        for parent in out.parents:
            if parent.exists():
                if not parent.is_dir():
                    raise ValueError(f"results directory {out}: {parent} is not a directory")
                if not os.access(parent, os.W_OK | os.X_OK) and not out.exists():
                    raise ValueError(f"results directory {out}: {parent} is not writable")
                break
        if out.is_dir():
            if not os.access(out, os.W_OK | os.X_OK):
                raise ValueError(f"results directory {out} is not writable")
            entries = sorted(p.name for p in out.iterdir() if p.name != LOCK_FILE)
            if entries and not any((out / m).exists() for m in _STUDY_MARKERS):
                shown = ", ".join(entries[:5]) + (", ..." if len(entries) > 5 else "")
                raise ValueError(
                    f"{out} is not empty and is not a study results directory (it holds {shown}); "
                    "a study writes runs.csv, report.md, plots/ ... there and would overwrite "
                    "files of the same names: choose another --out")
        if self.cache.root.exists() and not self.cache.root.is_dir():
            raise ValueError(f"cache directory {self.cache.root} exists and is not a directory")
        url = self._storage_url()
        if url.startswith("journal:"):
            j = Path(url.removeprefix("journal:"))
            if j.exists() and not j.is_file():
                raise ValueError(f"optimise.storage: {j} exists and is not a file")

    def run(self) -> StudyResult:
        t0 = time.perf_counter()
        cfg = self.cfg
        self.check_paths()
        # a missing scenario (or bad evaluator options) stops the study before it writes anything
        self._evs = {p: check_available(cfg.dem.evaluator, p, cfg.dem.overrides, cfg.design,
                                        allow_python=self.allow_python) for p in cfg.presets}
        self._eval_version = evaluator_version(self._evs[cfg.dem.preset])
        self.out.mkdir(parents=True, exist_ok=True)
        with StudyLock(self.out):
            return self._run_locked(t0)

    def _run_locked(self, t0: float) -> StudyResult:
        cfg = self.cfg
        self._prepare_dir()
        self._progress = _Progress(self.progress_enabled, cfg.study.name, log=self.log_runs)
        storage = open_storage(self._storage_url())
        self._write_state("running")
        try:
            # 1. the design of experiments
            self._phase = "design of experiments"
            self._execute(self._plan_doe())
            failed_groups = self._failed_groups()
            # 2. cost-aware infill (optimise.infill rounds)
            self._infill(failed_groups)
            # 3. fit, search, confirm, refit ...
            settings = cfg.optimise  # [optimise] extends LoopSettings
            loop = ConfirmationLoop(cfg.design.groups, cfg.design.continuous, cfg.optimise.objective,
                                    settings, fit=self._fit,
                                    recommend=lambda m, g, it: self._recommend(m, g, it, storage),
                                    gain=self._gain)
            self._loop = loop
            for g in loop.groups:
                if g.label in failed_groups:
                    loop.exclude(g.label, GROUP_FAILED)
            while True:
                self._phase = f"confirmation round {loop.iteration}"
                requests = loop.ask(self.runs_frame(ok_only=True), used=len(self.specs),
                                    left=self._runs_the_cost_budget_allows())
                storage.flush()
                self._progress.note(round=f"{loop.iteration}", **{
                    "converged:": ",".join(k for k, v in loop.status().items() if v == "converged")
                    or "none"})
                if not requests:
                    break
                specs = self._plan_confirmations(requests)
                self._execute(specs)
                loop.tell([(req, self._outputs_of(spec)) for req, spec in zip(requests, specs)])
                self._write_state("running")
            model = loop.model
            # 4. outputs
            self._phase = "outputs"
            pareto = self._pareto(model, storage)
            storage.flush()
            result = self._write_outputs(model, loop, pareto)
            result.wall_time_s = time.perf_counter() - t0
            self._write_manifest("complete", result.wall_time_s)
            self._write_state("complete")
            return result
        except KeyboardInterrupt:
            self._write_state("interrupted")
            raise
        except BaseException as exc:
            self._write_state("failed", error=f"{type(exc).__name__}: {exc}")
            raise
        finally:
            storage.flush()
            if self._executor is not None:
                self._executor.close()
            self._progress.close()

    # ------------------------------------------------------------------ planning
    def _base_run_config(self, preset: str) -> dict[str, Any]:
        d = self.cfg.dem
        return {"evaluator": d.evaluator, "evaluator_version": self._eval_version,
                "preset": preset, "overrides": d.overrides}

    def spent_core_s(self) -> float:
        """Stated core-seconds of the runs planned so far (0 with one fidelity)."""
        return sum(self.cfg.run_cost(s.preset) or 0.0 for s in self.specs)

    def _runs_the_cost_budget_allows(self) -> int | None:
        """Runs at the answering preset that ``optimise.budget_core_s`` still pays for (None: no
        cost budget). Confirmations run at the answering preset only."""
        cfg = self.cfg
        if not cfg.fidelities or cfg.optimise.budget_core_s <= 0:
            return None
        left = cfg.optimise.budget_core_s - self.spent_core_s()
        return max(int(math.floor(left / cfg.run_cost(cfg.dem.preset) + 1e-9)), 0)

    def _failed_groups(self) -> list[str]:
        """Groups without one successful design-of-experiments run (StudyFailed if all)."""
        cfg = self.cfg
        df = self.runs_frame()
        failed = []
        for group in cfg.design.groups:
            if not (_in_group(df, group)["status"] == "ok").any():
                failed.append(group_label(group))
        if len(failed) == len(cfg.design.groups):
            errors = df.loc[df["status"] != "ok", "error"].astype(str)
            first = errors.iloc[0] if len(errors) else "?"
            raise StudyFailed(
                f"every one of the {len(df)} design-of-experiments runs failed, in every group; "
                f"nothing to fit or recommend (first error: {first}); see {self.out / 'runs.csv'}")
        return failed

    def _resolved_run(self, full: dict[str, Any], seed: int, preset: str) -> dict[str, Any] | None:
        """The run as the evaluator resolves it (enters the cache key), when it can say."""
        resolve = getattr(self._evs.get(preset), "resolved_config", None)
        return resolve({**full, "seed": seed}) if callable(resolve) else None

    def _spec(self, stage: str, iteration: int, gi: int, point: int, replicate: int,
              design: dict[str, Any], preset: str | None = None) -> RunSpec:
        cfg = self.cfg
        preset = preset or cfg.dem.preset
        if stage == "infill" or preset == cfg.dem.preset:  # an infill run's point is its level
            seed = run_seed(cfg.study.seed, stage, iteration, gi, point, replicate)
        else:  # a cheaper fidelity's design of experiments: its own seeds, by level
            seed = run_seed(cfg.study.seed, "doe-fidelity", cfg.presets.index(preset), gi, point, replicate)
        full = {**design, **cfg.design.fixed}
        run_config = {**self._base_run_config(preset), "design": full, "seed": seed}
        resolved = self._resolved_run(full, seed, preset)
        if resolved is not None:
            run_config["resolved"] = resolved
        group = group_label({k: design[k] for k in cfg.design.categorical})
        return RunSpec(run=len(self.specs), stage=stage, iteration=iteration, group=group,
                       point=point, replicate=replicate, design=full, seed=seed,
                       key=run_key(run_config), config=run_config, preset=preset)

    def _plan_doe(self) -> list[RunSpec]:
        cfg = self.cfg
        if cfg.fidelities:
            levels = fidelity_points(cfg.design, cfg.doe, cfg.doe_seed, [f.doe_n for f in cfg.fidelities])
        else:
            levels = [design_points(cfg.design, cfg.doe, cfg.doe_seed)]
        specs = []
        for preset, pts in zip(cfg.presets, levels):
            for gi, group in enumerate(cfg.design.groups):
                for pi, p in enumerate(pts):
                    for r in range(cfg.doe.replicates):
                        s = self._spec("doe", 0, gi, pi, r, {**p, **group}, preset)
                        self.specs.append(s)
                        specs.append(s)
        return specs

    def _infill(self, failed_groups: list[str]) -> None:
        """``optimise.infill`` rounds of one run per group at the design and fidelity of the largest
        augmented expected improvement per stated core-second (:mod:`optimise.infill`). Each round
        keeps back the runs and core-seconds of one round of confirmations; a group the budget
        cannot pay for is skipped."""
        cfg, o = self.cfg, self.cfg.optimise
        if o.infill <= 0:
            return
        groups = [(gi, g) for gi, g in enumerate(cfg.design.groups) if group_label(g) not in failed_groups]
        reserve = len(groups) * o.replicates * o.top_k  # runs of one confirmation round
        top_cost = cfg.run_cost(cfg.dem.preset) or 0.0
        costs = {f.preset: f.cost for f in cfg.fidelities} or None
        names = list(cfg.design.continuous) + list(cfg.design.categorical)
        for rnd in range(o.infill):
            self._phase = f"infill round {rnd}"
            runs = self.runs_frame(ok_only=True)
            model = self._fit(runs)
            specs = []
            for gi, group in groups:
                if o.budget - len(self.specs) - reserve < 1:
                    break
                affordable = None
                if cfg.fidelities and o.budget_core_s > 0:
                    left = o.budget_core_s - self.spent_core_s() - reserve * top_cost
                    affordable = [p for p in cfg.presets if cfg.run_cost(p) <= left + 1e-9]
                choice = choose_infill(model, cfg.design.continuous, group, _in_group(runs, group)[names],
                                       objective=o.objective, direction=o.direction,
                                       levels=cfg.presets if cfg.fidelities else None, costs=costs,
                                       affordable=affordable, constraints=self._bounds(),
                                       seed=derive_seed(cfg.study.seed, STAGES["infill"], rnd, gi))
                if choice is None:
                    continue
                level = choice.level or cfg.dem.preset
                s = self._spec("infill", rnd, gi, cfg.presets.index(level), 0, {**choice.design, **group}, level)
                self.specs.append(s)
                specs.append(s)
                self._infill_rows.append({"round": rnd, "run": s.run, "group": group_label(group),
                                          **choice.row(), "preset": level})
            if not specs:
                break
            self._execute(specs)
            atomic_write_text(self.out / "infill.csv", pd.DataFrame(self._infill_rows).to_csv(index=False))
            self._write_state("running")

    def _plan_confirmations(self, requests: list[Request]) -> list[RunSpec]:
        specs = []
        for req in requests:
            s = self._spec("confirm", req.iteration, req.group_index, req.rank, req.replicate,
                           req.point)
            self.specs.append(s)
            specs.append(s)
        return specs

    # ------------------------------------------------------------------ execution
    def _executor_now(self) -> Executor:
        if self._executor is None:
            e = self.cfg.execution
            self._executor = make_executor(e.jobs, e.numba_threads, e.scheduler, e.retries)
        return self._executor

    def _execute(self, specs: list[RunSpec]) -> None:
        """Run (or load from the cache) ``specs``, recording each as it completes."""
        assert self._progress is not None
        self._progress.plan(len(specs))
        todo: list[RunSpec] = []
        for s in specs:
            hit = self.cache.get(s.key)
            if hit is not None and not (self.retry_failed and hit.get("status") != "ok"):
                self._record(s, hit)
                self.from_cache += 1
                self._progress.done(line=self._line(s, cached=True))
            else:
                todo.append(s)
        if self.from_cache:
            self._progress.note(cached=str(self.from_cache))
        if todo:
            self._write_runs()
        by_key = {s.key: s for s in todo}
        d = self.cfg.dem
        tasks = [Task(s.key, d.evaluator, s.preset, dict(d.overrides), {**s.design, "seed": s.seed},
                      allow_python=self.allow_python) for s in todo]
        if tasks:
            for task, outcome in self._executor_now().run(tasks):
                s = by_key[task.key]
                result = outcome.to_dict()
                self.cache.put(s.key, s.config, result)
                self._record(s, result)
                self.executed += 1
                self._write_runs()
                self._progress.done(line=self._line(s, cached=False))
                self._note_best()
        self._write_runs()

    def _record(self, s: RunSpec, result: dict[str, Any]) -> None:
        outputs = result.get("outputs") or {}
        row = {**s.meta(), **s.design, "seed": s.seed, "status": result["status"],
               "attempts": result.get("attempts", 1),
               "wall_time_s": result.get("wall_time_s", math.nan),
               "cpu_time_s": result.get("cpu_time_s", math.nan)}
        metrics = _flatten(outputs)
        for out in self.cfg.surrogate.outputs:  # surrogate outputs first, NaN when failed
            row[out] = metrics.pop(out, math.nan)
        # other metrics in name order, so fresh and cached runs give the same columns
        row.update({k: metrics[k] for k in sorted(metrics) if k not in row})
        row["error"] = result.get("error", "")
        row["key"] = s.key
        if result["status"] == "ok":
            missing = [o for o in self.cfg.surrogate.outputs
                       if not isinstance(row[o], (int, float)) or not math.isfinite(row[o])]
            if missing:
                row["status"] = "failed"
                row["error"] = (row["error"] + "; " if row["error"] else "") + \
                    f"outputs missing from the run summary: {', '.join(missing)}"
        self.records[s.run] = row

    def _outputs_of(self, s: RunSpec) -> dict[str, Any] | None:
        row = self.records[s.run]
        if row["status"] != "ok":
            return None
        return {o: row[o] for o in self.cfg.surrogate.outputs}

    def runs_frame(self, ok_only: bool = False) -> pd.DataFrame:
        """The runs table so far (sorted by run)."""
        rows = [self.records[k] for k in sorted(self.records)]
        df = pd.DataFrame(rows)
        if ok_only and len(df):
            df = df[df["status"] == "ok"].reset_index(drop=True)
        return df

    def _write_runs(self) -> None:
        df = self.runs_frame()
        atomic_write_text(self.out / "runs.csv", df.to_csv(index=False))
        self._write_state("running")

    def _line(self, s: RunSpec, cached: bool) -> str:
        row = self.records[s.run]
        return _run_line({**row, "design": s.design}, list(self.cfg.surrogate.outputs), cached,
                         show_preset=bool(self.cfg.fidelities))

    def _note_best(self) -> None:
        assert self._progress is not None
        df = self.runs_frame(ok_only=True)
        if len(df) and "preset" in df:  # the best at the preset the study answers for
            df = df[df["preset"] == self.cfg.dem.preset]
        if not len(df):
            return
        o = self.cfg.optimise.objective
        best = df.groupby("group")[o].max() if self.cfg.optimise.direction == "maximize" \
            else df.groupby("group")[o].min()
        self._progress.note(best=", ".join(f"{g} {v:.3g}" for g, v in best.items()))

    # ------------------------------------------------------------------ surrogate and search
    def _fit(self, runs: pd.DataFrame) -> Any:
        cfg = self.cfg
        cols = list(cfg.design.continuous) + list(cfg.design.categorical) + list(cfg.surrogate.outputs)
        if cfg.fidelities:
            cols.append("preset")
        if not len(runs):
            raise RuntimeError("no successful DEM run to fit the surrogate to "
                               "(see the error column of runs.csv)")
        data = runs[["run", *cols]].sort_values("run").reset_index(drop=True)
        model = self.surrogate_factory(cfg).fit(data[cols])
        assert self._progress is not None
        self._progress.note(surrogate=f"n={len(data)} {_q2_text(model, cfg.optimise.objective)}")
        return model

    def _gain(self, model: Any, new: dict[str, Any], old: dict[str, Any]) -> tuple[float, float]:
        """Predicted improvement of the objective from ``old`` to ``new`` (direction-aware) and
        its standard deviation, from the surrogate's joint latent covariance."""
        cols = list(self.cfg.design.continuous) + list(self.cfg.design.categorical)
        frame = pd.DataFrame([{k: p[k] for k in cols} for p in (new, old)])
        mean, cov = model.predict_cov(frame, self.cfg.optimise.objective, out_of_bounds="ignore")
        sign = 1.0 if self.cfg.optimise.direction == "maximize" else -1.0
        var = cov[0, 0] + cov[1, 1] - 2.0 * cov[0, 1]
        return float(sign * (mean[0] - mean[1])), float(math.sqrt(max(var, 0.0)))

    def _incumbent(self, model: Any, group: dict[str, Any]) -> float | None:
        """Best predicted objective mean at the group's observed designs (for EI)."""
        cfg = self.cfg
        df = _in_group(self.runs_frame(ok_only=True), group)
        if not len(df):
            return None
        pred = model.predict(df[list(cfg.design.continuous) + list(cfg.design.categorical)])
        m = pred[f"{cfg.optimise.objective}_mean"]
        return float(m.max() if cfg.optimise.direction == "maximize" else m.min())

    def _bounds(self) -> list[Bound]:
        return [Bound(c.output, c.min, c.max) for c in self.cfg.optimise.constraints]

    def _recommend(self, model: Any, group: dict[str, Any], iteration: int,
                   storage: Any) -> list[Candidate]:
        cfg, o = self.cfg, self.cfg.optimise
        gi = cfg.design.groups.index(group)
        return recommend(model, cfg.design.continuous, group, objective=o.objective,
                         direction=o.direction, acquisition=o.acquisition, kappa=o.kappa,
                         incumbent=self._incumbent(model, group) if o.acquisition == "ei" else None,
                         constraints=self._bounds(), n_trials=o.n_trials, top_k=o.top_k,
                         min_distance=max(2 * o.tolerance, 0.05),
                         seed=derive_seed(cfg.study.seed, STAGES["search"], iteration, gi),
                         storage=storage.storage,
                         study_name=f"iter{iteration:02d}-{group_label(group)}")

    def _pareto(self, model: Any, storage: Any) -> pd.DataFrame:
        cfg, p = self.cfg, self.cfg.optimise.pareto
        if not p.enabled:
            return pd.DataFrame()
        frames = []
        for gi, group in enumerate(cfg.design.groups):
            f = pareto_front(model, cfg.design.continuous, group, objectives=p.objectives,
                             directions=p.directions, constraints=self._bounds(),
                             n_trials=p.n_trials, population=p.population,
                             seed=derive_seed(cfg.study.seed, STAGES["pareto"], gi),
                             storage=storage.storage, study_name=f"pareto-{group_label(group)}")
            f.insert(0, "group", group_label(group))
            frames.append(f)
        out = pd.concat(frames, ignore_index=True)
        keys = ["group", *cfg.design.continuous]
        return out.drop_duplicates(subset=keys, ignore_index=True)

    # ------------------------------------------------------------------ outputs
    def _write_outputs(self, model: Any, loop: ConfirmationLoop, pareto: pd.DataFrame) -> StudyResult:
        cfg, out = self.cfg, self.out
        runs = self.runs_frame()
        model_path = out / SURROGATE_DIR
        model.save(model_path)
        recs = _recommendations(cfg, loop, model)
        confs = _confirmations(cfg, loop)
        hist = loop.history_frame()
        for name, df in (("recommendations", recs), ("confirmations", confs),
                         ("iterations", hist), ("pareto", pareto)):
            atomic_write_text(out / f"{name}.csv", df.to_csv(index=False))
        result = StudyResult(out, runs, recs, confs, hist, pareto, model, loop.status(),
                             self.executed, self.from_cache)
        if cfg.outputs.plots:
            _report.write_plots(out, cfg, runs, model, recs, hist, pareto)
        if cfg.outputs.report:
            _report.write_report(out, cfg, runs, model, recs, hist, pareto, loop.status(),
                                 manifest=self._manifest("complete"))
        return result

    # ------------------------------------------------------------------ bookkeeping files
    def _storage_url(self) -> str:
        url = self.cfg.optimise.storage
        return url if url else f"journal:{self.out / 'optuna.journal'}"

    def _prepare_dir(self) -> None:
        out = self.out
        out.mkdir(parents=True, exist_ok=True)
        resolved = out / "config.resolved.json"
        old = read_json(resolved)  # an unreadable one is set aside (and rewritten below)
        if old is not None:
            old_hash = old.get("results_hash")
            if old_hash and old_hash != self.cfg.results_hash():
                raise StudyMismatch(
                    f"{out} holds a different study (results hash {old_hash[:12]}, this one "
                    f"{self.cfg.results_hash()[:12]}); choose another --out or remove it")
        if self.source_text is not None:
            atomic_write_text(out / "study.toml", self.source_text)
        elif not (out / "study.toml").exists():
            atomic_write_text(out / "study.toml", _to_toml(self.cfg.to_dict()))
        atomic_write_text(resolved, json.dumps({"results_hash": self.cfg.results_hash(),
                                                "config": self.cfg.to_dict()}, indent=2))
        e = self.cfg.execution
        # paths relative to the results directory where they lie inside it: a moved directory
        # resumes with its own cache
        try:
            cache_dir = os.path.relpath(self.cache.root, out.resolve())
            if cache_dir.startswith(".."):
                cache_dir = str(self.cache.root)
        except ValueError:  # another drive
            cache_dir = str(self.cache.root)
        atomic_write_text(out / "run.json", json.dumps({
            "cache_dir": cache_dir,
            "jobs": e.jobs, "numba_threads": e.numba_threads, "scheduler": e.scheduler,
            "retries": e.retries}, indent=2))
        self._write_manifest("running", None)

    def _manifest(self, status: str, wall: float | None = None) -> dict[str, Any]:
        cfg = self.cfg
        df = self.runs_frame()
        n_ok = int((df["status"] == "ok").sum()) if len(df) else 0
        return {
            "study": cfg.study.name, "status": status,
            "config_hash": hashlib_sha256(canonical_json(cfg.to_dict())),
            "results_hash": cfg.results_hash(),
            "evaluator": cfg.dem.evaluator, "evaluator_version": self._eval_version,
            "analytic_evaluator": is_analytic(cfg.dem.evaluator), "preset": cfg.dem.preset,
            "fidelities": [{"preset": f.preset, "cost_core_s": f.cost, "doe_n": f.doe_n,
                            "runs": int((df["preset"] == f.preset).sum()) if len(df) else 0}
                           for f in cfg.fidelities],
            "stated_cost_core_s": self.spent_core_s() if cfg.fidelities else None,
            "seeds": {"study": cfg.study.seed, "doe": cfg.doe_seed, "surrogate": cfg.surrogate_seed,
                      "runs": "runs.csv column 'seed' (numpy SeedSequence of study seed, stage, "
                              "iteration, group, point, replicate)"},
            "versions": _versions(), "git": _git_commit(),
            "host": {"name": socket.gethostname(), "platform": platform.platform(),
                     "cpus": os.cpu_count(), "python": sys.executable},
            "execution": {"jobs": cfg.execution.jobs, "numba_threads": cfg.execution.numba_threads,
                          "scheduler": cfg.execution.scheduler, "retries": cfg.execution.retries},
            "runs": {"total": len(df), "ok": n_ok, "failed": len(df) - n_ok,
                     "executed_this_session": self.executed, "from_cache_this_session": self.from_cache},
            "started": self._started, "finished": _now() if status == "complete" else None,
            "wall_time_s": wall,
        }

    def _write_manifest(self, status: str, wall: float | None) -> None:
        atomic_write_text(self.out / "manifest.json", json.dumps(self._manifest(status, wall), indent=2))

    def _write_state(self, status: str, error: str = "") -> None:
        df = self.runs_frame()
        n_ok = int((df["status"] == "ok").sum()) if len(df) else 0
        loop = self._loop
        state = {"status": status, "phase": self._phase, "pid": os.getpid(),
                 "host": socket.gethostname(), "updated": _now(), "planned": len(self.specs),
                 "done": len(df), "ok": n_ok, "failed": len(df) - n_ok,
                 "executed_this_session": self.executed, "from_cache_this_session": self.from_cache,
                 "budget": self.cfg.optimise.budget,
                 "iteration": loop.iteration if loop else 0,
                 "groups": loop.status() if loop else {}, "error": error}
        atomic_write_text(self.out / "state.json", json.dumps(state, indent=2))


def _in_group(runs: pd.DataFrame, group: dict[str, Any]) -> pd.DataFrame:
    """The rows of ``runs`` in ``group`` (its categorical values)."""
    for k, v in group.items():
        runs = runs[runs[k] == v]
    return runs


def hashlib_sha256(text: str) -> str:
    import hashlib

    return hashlib.sha256(text.encode()).hexdigest()


def _q2_text(model: Any, objective: str) -> str:
    """``Q²=0.93`` from the model's validation table, when it has one."""
    try:
        v = model.validation
        if isinstance(v.index, pd.MultiIndex):
            row = v.loc[(objective, "all")]
            return f"Q²={float(row['q2']):.2f}"
        return ""
    except Exception:
        return ""


def _recommendations(cfg: StudyConfig, loop: ConfirmationLoop, model: Any) -> pd.DataFrame:
    rows = []
    status = loop.status()
    o = cfg.optimise.objective
    finals = loop.final()
    for group in cfg.design.groups:
        label = group_label(group)
        c = finals[label]
        row: dict[str, Any] = {"group": label, **group, "status": status[label]}
        reasons = [h.get("reason", "") for h in loop.history
                   if h["group"] == label and h["status"] == "converged"]
        row["converged_by"] = reasons[-1] if reasons else ""
        if c is None:
            rows.append(row)
            continue
        lo, hi = c.interval()
        row.update(c.design)
        row.update({"iteration": c.iteration, "objective": o,
                    "predicted_mean": c.predicted.get(f"{o}_mean"),
                    "predicted_std": c.predicted.get(f"{o}_std"),
                    "predicted_pred_std": c.predicted.get(f"{o}_pred_std"),
                    "interval_lo": lo, "interval_hi": hi,
                    "confirmed_mean": c.mean(), "confirmed_std": c.std(), "confirmed_n": c.n(),
                    "confirmed_failed": c.n_failed, "agreement": c.agrees()})
        final = model.predict(pd.DataFrame([{**c.design, **group}]))
        for out in cfg.surrogate.outputs:
            row[f"{out}_predicted_mean"] = c.predicted.get(f"{out}_mean")
            row[f"{out}_predicted_std"] = c.predicted.get(f"{out}_std")
            row[f"{out}_confirmed_mean"] = c.mean(out)
            row[f"{out}_confirmed_std"] = c.std(out)
            row[f"{out}_final_mean"] = float(final[f"{out}_mean"].iloc[0])
            row[f"{out}_final_std"] = float(final[f"{out}_std"].iloc[0])
        rows.append(row)
    return pd.DataFrame(rows)


def _confirmations(cfg: StudyConfig, loop: ConfirmationLoop) -> pd.DataFrame:
    rows = []
    for c in loop.confirmations:
        lo, hi = c.interval()
        row = {"iteration": c.iteration, "group": group_label(c.group), **c.group, "rank": c.rank,
               **c.design, "predicted_mean": c.predicted.get(f"{c.objective}_mean"),
               "predicted_std": c.predicted.get(f"{c.objective}_std"),
               "predicted_pred_std": c.predicted.get(f"{c.objective}_pred_std"),
               "interval_lo": lo, "interval_hi": hi, "confirmed_mean": c.mean(),
               "confirmed_std": c.std(), "confirmed_n": c.n(), "confirmed_failed": c.n_failed,
               "agreement": c.agrees()}
        for out in cfg.surrogate.outputs:
            if out != c.objective:
                row[f"{out}_confirmed_mean"] = c.mean(out)
        rows.append(row)
    return pd.DataFrame(rows)


def _to_toml(d: dict[str, Any]) -> str:
    """A minimal TOML writer for resolved configs (used when no source text is given)."""
    lines: list[str] = []

    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{json.dumps(k)} = {val(x)}" for k, x in v.items()) + "}"
        raise TypeError(type(v))

    def table(prefix: str, t: dict[str, Any]) -> None:
        scalars = {k: v for k, v in t.items() if not isinstance(v, dict) and v is not None
                   and not (isinstance(v, list) and v and isinstance(v[0], dict))}
        subs = {k: v for k, v in t.items() if isinstance(v, dict)}
        arrays = {k: v for k, v in t.items() if isinstance(v, list) and v and isinstance(v[0], dict)}
        if prefix:
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {val(v)}")
        lines.append("")
        for k, v in subs.items():
            table(f"{prefix}.{k}" if prefix else k, v)
        for k, items in arrays.items():
            for item in items:
                lines.append(f"[[{prefix}.{k}]]")
                for kk, vv in item.items():
                    if vv is not None:
                        lines.append(f"{kk} = {val(vv)}")
                lines.append("")

    table("", d)
    return "\n".join(lines)


# --------------------------------------------------------------------------- entry points


def run_study(study: str | Path | StudyConfig, out_dir: str | Path | None = None, *,
              jobs: int | None = None, scheduler: str | None = None,
              progress: bool | None = None, surrogate_factory: SurrogateFactory | None = None,
              retry_failed: bool = False, cache_dir: str | Path | None = None,
              allow_python_evaluator: bool = False, log_runs: bool = True) -> StudyResult:
    """Run a study (a TOML path or a :class:`StudyConfig`) and write its results directory.

    Without a progress bar (``progress`` False, or stderr not a terminal) it prints one line
    per finished run on stdout unless ``log_runs`` is False.

    A ``python:`` evaluator runs code the study names: it is refused unless
    ``allow_python_evaluator`` (the CLI's ``--allow-python-evaluator``)."""
    source_text = None
    if isinstance(study, StudyConfig):
        cfg = study
    else:
        cfg = load_config(study)
        source_text = Path(study).read_text(encoding="utf-8")
    cfg = cfg.with_execution(jobs=jobs, scheduler=scheduler)
    runner = StudyRunner(cfg, out_dir, source_text=source_text, progress=progress,
                         surrogate_factory=surrogate_factory, retry_failed=retry_failed,
                         cache_dir=cache_dir, allow_python_evaluator=allow_python_evaluator,
                         log_runs=log_runs)
    return runner.run()


def resume_study(out_dir: str | Path, *, jobs: int | None = None, scheduler: str | None = None,
                 progress: bool | None = None, surrogate_factory: SurrogateFactory | None = None,
                 retry_failed: bool = False, allow_python_evaluator: bool = False,
                 log_runs: bool = True) -> StudyResult:
    """Resume (or re-finish) the study in ``out_dir``: cached runs are loaded, not rerun.

    The directory's ``study.toml`` may come from elsewhere: a ``python:`` evaluator in it is
    refused unless ``allow_python_evaluator``."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} is a file, not a results directory; `drumopt study resume` takes "
                         f"the directory a study wrote (to start a study: `drumopt study run {out}`)")
    if not (out / "study.toml").exists():
        raise FileNotFoundError(f"{out} is not a study results directory (no study.toml)")
    cache_dir = None
    run_info = read_json(out / "run.json") or {}  # unreadable: set aside, defaults used
    if run_info.get("cache_dir"):
        cache = Path(str(run_info["cache_dir"]))
        cache_dir = cache if cache.is_absolute() else out / cache
        if cache.is_absolute() and not cache.exists() and (out / "cache").is_dir():
            # written by drumopt <= 0.3 (absolute paths) and moved since: use its own cache
            cache_dir = out / "cache"
    if jobs is None and scheduler is None:
        # the worker count, not the scheduler: a directory from elsewhere must not make this
        # process connect to (and unpickle results from) a Dask scheduler it names
        jobs = run_info.get("jobs") if isinstance(run_info.get("jobs"), int) else None
    return run_study(out / "study.toml", out, jobs=jobs, scheduler=scheduler, progress=progress,
                     surrogate_factory=surrogate_factory, retry_failed=retry_failed,
                     cache_dir=cache_dir, allow_python_evaluator=allow_python_evaluator,
                     log_runs=log_runs)
