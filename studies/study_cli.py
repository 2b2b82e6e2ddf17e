"""``drumopt study run|resume|report|status|validate``."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["add_commands"]


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``drumopt study`` and its sub-commands."""
    parser = subparsers.add_parser("study", help="run design studies (DEM -> surrogate -> optimiser)",
                                   description="Run, resume, report on and inspect design studies.")
    sub = parser.add_subparsers(dest="study_command", metavar="STUDY_COMMAND")
    parser.set_defaults(func=lambda args: parser.print_help() or 2)

    def execution_flags(p: argparse.ArgumentParser) -> None:
        p.add_argument("--jobs", type=int, default=None,
                       help="local worker processes (default: the study's, else one per core)")
        p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 (default: local processes)")
        p.add_argument("--quiet", action="store_true",
                       help="no progress bar, and no line per finished run when not on a terminal")
        p.add_argument("--retry-failed", action="store_true",
                       help="run again the runs the cache records as failed")
        p.add_argument("--allow-python-evaluator", action="store_true",
                       help="allow a dem.evaluator = \"python:MODULE:ATTR\" to import and run that "
                            "code (only for study files you trust; refused without this flag)")

    p = sub.add_parser("run", help="run a study file",
                       description="Run a study: design of experiments, surrogate, search, "
                                   "confirmations; writes a results directory.")
    p.add_argument("study", metavar="STUDY.toml")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="results directory (default: outputs.dir, else results/<study name>)")
    execution_flags(p)
    p.set_defaults(func=_run)

    p = sub.add_parser("resume", help="resume an interrupted study from its results directory")
    p.add_argument("dir", metavar="DIR")
    execution_flags(p)
    p.set_defaults(func=_resume)

    p = sub.add_parser("report", help="rebuild the plots and report.md of a results directory")
    p.add_argument("dir", metavar="DIR")
    p.set_defaults(func=_report)

    p = sub.add_parser("status", help="show the progress of a study")
    p.add_argument("dir", metavar="DIR")
    p.add_argument("--json", action="store_true", help="print state.json")
    p.set_defaults(func=_status)

    p = sub.add_parser("keys", help="list every key of a study file: its default, allowed range and meaning")
    p.add_argument("grep", nargs="?", default="", help="only keys or descriptions containing this text")
    p.set_defaults(func=_keys)

    p = sub.add_parser("validate", help="check a study file without running it")
    p.add_argument("study", metavar="STUDY.toml")
    p.set_defaults(func=_validate)


def _print_result(result, cfg) -> None:  # noqa: ANN001
    print(f"results: {result.out_dir}  ({len(result.runs)} DEM runs: {result.executed} run now, "
          f"{result.from_cache} from the cache; {result.wall_time_s:.1f} s)")
    o = cfg.optimise.objective
    for _, r in result.recommendations.iterrows():
        if "predicted_mean" not in r or r.get("predicted_mean") != r.get("predicted_mean"):
            print(f"  {r['group']}: {r['status']} (no confirmed recommendation)")
            continue
        design = ", ".join(f"{k} = {r[k]:.4g}" for k in cfg.design.continuous)
        print(f"  {r['group']}: {design}; {o} predicted {r['predicted_mean']:.4g} ± "
              f"{r['predicted_std']:.2g}, confirmed {r['confirmed_mean']:.4g} "
              f"(n={int(r['confirmed_n'])}, {'agrees' if r['agreement'] else 'outside the interval'})"
              f" [{r['status']}]")
    print(f"report: {result.out_dir / 'report.md'}")


def _failed(exc: Exception) -> int:
    print(f"drumopt: study failed: {exc}", file=sys.stderr)
    return 1


def _exit_code(result) -> int:  # noqa: ANN001
    """1 when some group got no recommendation because all its runs failed, else 0."""
    from studies.runner import GROUP_FAILED

    failed = [g for g, st in result.status.items() if st == GROUP_FAILED]
    if failed:
        print(f"drumopt: warning: every run failed in {', '.join(failed)}: no recommendation "
              "there (errors in runs.csv)", file=sys.stderr)
        return 1
    return 0


def _run(args: argparse.Namespace) -> int:
    from studies.config import load_config
    from studies.runner import StudyFailed, run_study

    cfg = load_config(args.study)
    try:
        result = run_study(args.study, args.out, jobs=args.jobs, scheduler=args.scheduler,
                           progress=False if args.quiet else None, retry_failed=args.retry_failed,
                           allow_python_evaluator=args.allow_python_evaluator,
                           log_runs=not args.quiet)
    except StudyFailed as exc:
        return _failed(exc)
    _print_result(result, cfg)
    return _exit_code(result)


def _resume(args: argparse.Namespace) -> int:
    from studies.config import load_config
    from studies.runner import StudyFailed, resume_study

    d = Path(args.dir)
    if d.exists() and not d.is_dir():
        raise ValueError(f"{d} is a file, not a results directory; `drumopt study resume` takes "
                         f"the directory a study wrote (to start a study: `drumopt study run {d}`)")
    if not (d / "study.toml").exists():
        raise FileNotFoundError(f"{d} is not a study results directory (no study.toml)")
    cfg = load_config(d / "study.toml")
    try:
        result = resume_study(args.dir, jobs=args.jobs, scheduler=args.scheduler,
                              progress=False if args.quiet else None, retry_failed=args.retry_failed,
                              allow_python_evaluator=args.allow_python_evaluator,
                              log_runs=not args.quiet)
    except StudyFailed as exc:
        return _failed(exc)
    _print_result(result, cfg)
    return _exit_code(result)


def _report(args: argparse.Namespace) -> int:
    from studies.report import regenerate

    print(f"report: {regenerate(args.dir)}")
    return 0


def _status(args: argparse.Namespace) -> int:
    import pandas as pd

    from studies.results import read_state

    state = read_state(args.dir)
    if args.json:
        print(json.dumps(state, indent=2))
        return 0
    status = state["status"]
    if status == "running" and state.get("alive") is False:
        status = f"interrupted (process {state['pid']} is gone; `drumopt study resume {args.dir}`)"
    print(f"{args.dir}: {status}; phase: {state.get('phase')}; updated {state.get('updated')}")
    print(f"  DEM runs: {state['done']} done ({state['ok']} ok, {state['failed']} failed) of "
          f"{state['planned']} planned; budget {state['budget']}")
    for g, st in (state.get("groups") or {}).items():
        print(f"  {g}: {st}")
    recs = Path(args.dir) / "recommendations.csv"
    if recs.exists() and status == "complete":
        df = pd.read_csv(recs)
        cols = [c for c in df.columns if c in ("group", "predicted_mean", "confirmed_mean", "agreement")]
        print(df[cols].to_string(index=False))
    if state.get("error"):
        print(f"  error: {state['error']}", file=sys.stderr)
        return 1
    return 0


def _validate(args: argparse.Namespace) -> int:
    from studies.config import load_config

    from studies.evaluators import (PYTHON_OPT_IN, EvaluatorUnavailable, check_available,
                                    is_python)

    cfg = load_config(args.study)
    if is_python(cfg.dem.evaluator):
        # validate runs nothing: a python: evaluator is neither imported nor called here
        print(f"note: dem.evaluator {cfg.dem.evaluator!r} is Python code named by the file; it was "
              f"not imported or checked, and `study run` needs {PYTHON_OPT_IN} to run it")
    else:
        try:
            for preset in cfg.presets:
                check_available(cfg.dem.evaluator, preset, cfg.dem.overrides, cfg.design)
        except EvaluatorUnavailable as exc:
            print(f"note: it cannot run here yet: {exc}")
    if cfg.execution.scheduler:
        print(f"note: execution.scheduler = {cfg.execution.scheduler!r}: `study run` would send runs "
              "to that Dask scheduler and accept its results (pickles): only for schedulers you trust")
    print(f"{args.study}: valid; {cfg.doe_runs} design-of-experiments runs, budget "
          f"{cfg.optimise.budget}, evaluator {cfg.dem.evaluator}")
    if cfg.fidelities:
        levels = " + ".join(f"{f.preset} ({f.doe_n} points × {f.cost:g} core-s)" for f in cfg.fidelities)
        budget = f", budget {cfg.optimise.budget_core_s:g} core-s" if cfg.optimise.budget_core_s else ""
        print(f"fidelities: {levels} per group; design of experiments {cfg.doe_cost:g} stated core-s"
              f"{budget}; confirmations at {cfg.dem.preset}")
    return 0


def _keys(args) -> int:
    """Every study-file key (dotted: ``optimise.budget``) from the schema of studies.config."""
    from dem.schema import field_table, key_lines
    from studies.config import StudyConfig

    print("\n".join(key_lines(field_table(StudyConfig), grep=args.grep)))
    return 0
