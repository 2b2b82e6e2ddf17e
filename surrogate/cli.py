"""``drumopt surrogate ...``: fit a surrogate to a runs table, query and show a saved one.

::

    drumopt surrogate fit RUNS.csv --out DIR [--inputs barrel_ratio=0.3:0.95,helical_angle=8:30]
        [--categorical loading_mode=ejection,pushing] [--outputs loading_rate,axial_velocity]
    drumopt surrogate query DIR --barrel-ratio 0.6 --helical-angle 15 --mode ejection
    drumopt surrogate show DIR

``query`` flags are generated from the saved model: one per continuous input (dashes for
underscores; several values give a grid), one per categorical input (``--mode`` too when there
is a single categorical; omitted = every level).
"""
from __future__ import annotations

import argparse
import itertools
import sys
import warnings

import pandas as pd

DEFAULT_INPUTS = "barrel_ratio=0.3:0.95,helical_angle=8:30"
DEFAULT_CATEGORICAL = "loading_mode=ejection,pushing"
DEFAULT_OUTPUTS = "loading_rate,axial_velocity"


def parse_inputs_spec(spec: str) -> dict[str, tuple[float, float] | None]:
    """``"a=0.3:0.95,b=8:30,c"`` -> ``{"a": (0.3, 0.95), "b": (8, 30), "c": None}`` (None: data range)."""
    out: dict[str, tuple[float, float] | None] = {}
    for item in filter(None, (s.strip() for s in spec.split(","))):
        name, sep, rng = item.partition("=")
        if not sep:
            out[name] = None
            continue
        lo, sep2, hi = rng.partition(":")
        try:
            if not sep2:
                raise ValueError
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise ValueError(f"--inputs: {item!r} must look like name=low:high (e.g. barrel_ratio=0.3:0.95)") from None
    if not out:
        raise ValueError("--inputs: give at least one input, e.g. barrel_ratio=0.3:0.95")
    return out


def parse_categorical_spec(specs: list[str] | None) -> dict[str, list[str] | None]:
    """``["loading_mode=ejection,pushing"]`` -> mapping; ``"none"`` -> no categorical input."""
    specs = specs if specs else [DEFAULT_CATEGORICAL]
    out: dict[str, list[str] | None] = {}
    for spec in specs:
        if spec.strip().lower() == "none":
            continue
        name, sep, levels = spec.partition("=")
        values = [v.strip() for v in levels.split(",") if v.strip()]
        out[name.strip()] = values if sep and values else None
    return out


def parse_fidelity_spec(spec: str | None) -> dict[str, list[str]] | None:
    """``"preset=smoke,paper"`` -> ``{"preset": ["smoke", "paper"]}`` (None: one fidelity)."""
    if spec is None:
        return None
    name, sep, levels = spec.partition("=")
    values = [v.strip() for v in levels.split(",") if v.strip()]
    if not sep or not name.strip() or len(values) < 2:
        raise ValueError(f"--fidelity: {spec!r} must look like column=cheap,...,expensive "
                         "(e.g. preset=smoke,paper), with at least two levels")
    return {name.strip(): values}


def _fit(args: argparse.Namespace) -> int:
    from .gp import GPSurrogate
    from .io import check_save_target

    check_save_target(args.out)  # a bad --out is an error before the fit, not after it
    runs = read_runs_csv(args.runs)
    model = GPSurrogate(
        inputs=parse_inputs_spec(args.inputs),
        categorical=parse_categorical_spec(args.categorical),
        outputs=[o.strip() for o in args.outputs.split(",") if o.strip()],
        seed=args.seed,
        treatment=args.treatment,
        interval_calibration=args.interval_calibration,
        n_restarts=args.restarts,
        missing="drop" if args.drop_missing else "error",
        out_of_bounds=args.out_of_bounds,
        prior_mean=args.prior_mean,
        fidelity=parse_fidelity_spec(args.fidelity),
    )
    try:
        model.fit(runs)
    except ValueError as exc:  # the library's hint names its keyword; here the flag is the knob
        raise ValueError(f"{args.runs}: {exc}".replace("pass missing='drop'", "pass --drop-missing")) from None
    model.save(args.out)
    with pd.option_context("display.width", 160, "display.max_columns", 30, "display.float_format", "{:.4g}".format):
        print(model.summary().to_string())
        print()
        print(model.validation.to_string())
    print(f"\nsaved surrogate ({len(runs)} runs) to {args.out}")
    return 0


def read_runs_csv(path: str) -> pd.DataFrame:
    """The runs table at ``path``; ValueError naming the file when it is not a usable CSV."""
    from pathlib import Path

    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{p} is a directory; give the runs table (a CSV file), e.g. {p / 'runs.csv'}")
    if not p.exists():
        raise FileNotFoundError(f"runs table not found: {p}")
    try:
        runs = pd.read_csv(p)
    except pd.errors.EmptyDataError:
        raise ValueError(f"{p} is empty (no header, no rows)") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p} is not a readable CSV file ({exc})") from None
    if runs.empty:
        raise ValueError(f"{p} has a header but no rows: nothing to fit")
    return runs


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def query_parser(model, prog: str = "drumopt surrogate query DIR") -> argparse.ArgumentParser:
    """The parser of ``query`` for a loaded model: flags from its inputs."""
    p = argparse.ArgumentParser(prog=prog, description="Predict the saved surrogate's outputs.")
    for name, (lo, hi) in model.bounds_.items():
        p.add_argument(_flag(name), dest=name, type=float, nargs="+", metavar="X",
                       help=f"{name}, bounds [{lo:g}, {hi:g}] (several values: grid)")
    single = len(model.categories_) == 1 and "mode" not in model.bounds_
    for name, levels in model.categories_.items():
        flags = [_flag(name)]
        if single and name != "mode":
            flags.append("--mode")
        p.add_argument(*flags, dest=name, nargs="+", choices=[str(v) for v in levels], metavar="LEVEL",
                       help=f"{name}, one or more of {[str(v) for v in levels]} (default: all)")
    p.add_argument("--format", choices=["table", "csv", "json"], default="table", help="output format")
    p.add_argument("--strict", action="store_true", help="error (not warn) for inputs outside their bounds")
    return p


def _query(args: argparse.Namespace) -> int:
    from .gp import GPSurrogate

    model = GPSurrogate.load(args.model_dir)
    q = query_parser(model).parse_args(args.rest)
    missing = [n for n in model.bounds_ if getattr(q, n) is None]
    if missing:
        lo, hi = model.bounds_[missing[0]]
        raise ValueError(f"give {_flag(missing[0])} (bounds [{lo:g}, {hi:g}])")
    axes = {n: getattr(q, n) for n in model.bounds_}
    for name, levels in model.categories_.items():
        chosen = getattr(q, name) or [str(v) for v in levels]
        by_text = {str(v): v for v in levels}
        axes[name] = [by_text[c] for c in chosen]
    frame = pd.DataFrame(list(itertools.product(*axes.values())), columns=list(axes))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        pred = model.predict(frame, out_of_bounds="error" if q.strict else "warn")
    for w in caught:
        print(f"drumopt: warning: {w.message}", file=sys.stderr)
    table = pd.concat([frame, pred], axis=1)
    if q.format == "csv":
        print(table.to_csv(index=False), end="")
    elif q.format == "json":
        print(table.to_json(orient="records", indent=2))
    else:
        print(table.to_string(index=False, float_format="{:.4g}".format))
    return 0


def _show(args: argparse.Namespace) -> int:
    from .gp import GPSurrogate

    model = GPSurrogate.load(args.model_dir)
    print(model.describe())
    with pd.option_context("display.width", 160, "display.max_columns", 30, "display.float_format", "{:.4g}".format):
        print(model.summary().to_string())
        print()
        print(model.validation.to_string())
    return 0


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``drumopt surrogate`` with ``fit``, ``query`` and ``show``."""
    from .gp import DEFAULT_TREATMENT, INTERVAL_CALIBRATIONS, PRIOR_MEANS
    from .kernels import TREATMENTS

    parser = subparsers.add_parser("surrogate", help="fit, query and inspect GP surrogates",
                                   description="Gaussian-process surrogate of DEM runs.")
    sub = parser.add_subparsers(dest="surrogate_command", metavar="SURROGATE_COMMAND")
    parser.set_defaults(func=lambda args: parser.print_help() or 2)

    fit = sub.add_parser("fit", help="fit a surrogate to a runs table (CSV)",
                         description="Fit one GP per output to RUNS.csv and save it to DIR.")
    fit.add_argument("runs", metavar="RUNS.csv", help="runs table, one row per DEM run")
    fit.add_argument("--out", required=True, metavar="DIR", help="directory to save the model to")
    fit.add_argument("--inputs", default=DEFAULT_INPUTS, metavar="SPEC",
                     help=f"continuous inputs name=low:high,... (name alone: data range; default {DEFAULT_INPUTS})")
    fit.add_argument("--categorical", action="append", metavar="SPEC",
                     help=f"categorical input name=level,level (repeatable; 'none' for none; default {DEFAULT_CATEGORICAL})")
    fit.add_argument("--outputs", default=DEFAULT_OUTPUTS, metavar="LIST",
                     help=f"output columns, comma-separated (default {DEFAULT_OUTPUTS})")
    fit.add_argument("--seed", type=int, default=0, help="seed of the hyper-parameter restarts")
    fit.add_argument("--restarts", type=int, default=5, help="restarts of the hyper-parameter search")
    fit.add_argument("--treatment", choices=TREATMENTS, default=DEFAULT_TREATMENT,
                     help=f"kernel treatment of categorical inputs (default {DEFAULT_TREATMENT})")
    fit.add_argument("--interval-calibration", choices=INTERVAL_CALIBRATIONS, default=INTERVAL_CALIBRATIONS[0],
                     help="widening of the interval of the mean for few designs: auto (default: t with one "
                          "fidelity, cv with --fidelity), t (Student-t), cv (5-fold refit), none "
                          "(docs/surrogate.md)")
    fit.add_argument("--prior-mean", choices=PRIOR_MEANS, default=PRIOR_MEANS[0],
                     help="constant (default), screw_conveyor (a trend in the screw conveyor's fill; needs "
                          "barrel_ratio and helical_angle), auto (the one that cross-validates better)")
    fit.add_argument("--fidelity", metavar="SPEC", default=None,
                     help="runs of several fidelities: column=level,level,... cheapest first "
                          "(e.g. preset=smoke,paper); predictions at the last")
    fit.add_argument("--drop-missing", action="store_true",
                     help="drop rows with a missing output value (for that output) instead of failing")
    fit.add_argument("--out-of-bounds", choices=["warn", "error", "ignore"], default="warn",
                     help="training inputs outside their bounds")
    fit.set_defaults(func=_fit)

    query = sub.add_parser(
        "query", help="predict a saved surrogate at given inputs",
        usage="drumopt surrogate query DIR --<input> X [X ...] [--mode LEVEL ...] [--format {table,csv,json}]",
        description="Predict a saved surrogate. The input flags come from the model: "
                    "run 'drumopt surrogate query DIR --help' to list them.")
    query.add_argument("model_dir", metavar="DIR", help="directory (or .pkl file) of a saved surrogate")
    query.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    query.set_defaults(func=_query)

    show = sub.add_parser("show", help="print a saved surrogate's summary and validation")
    show.add_argument("model_dir", metavar="DIR", help="directory (or .pkl file) of a saved surrogate")
    show.set_defaults(func=_show)
