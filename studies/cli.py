"""The ``drumopt`` command line: one parser, sub-commands contributed by each package.

Each package that offers commands has a ``cli`` module with ``add_commands(subparsers)``
which registers its sub-command and sets ``func`` on the parsed namespace.
"""
from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence


def _format_warning(message, category, filename, lineno, line=None) -> str:  # noqa: ANN001
    """Warnings as one ``drumopt: warning: ...`` line (a user's terminal, not a traceback)."""
    return f"drumopt: warning: {message}\n"


def build_parser() -> argparse.ArgumentParser:
    """Return the full ``drumopt`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="drumopt",
        description="Shearer-drum design optimiser: DEM, GP surrogate, optimiser, studies.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    from dem import cli as dem_cli

    dem_cli.add_commands(sub)
    for name in ("surrogate.cli", "studies.study_cli"):
        module = __import__(name, fromlist=["add_commands"])
        module.add_commands(sub)
    from dem.calibration import cli as calibration_cli
    from studies import calibration

    # `drumopt calibrate fit` needs the surrogate and the optimiser, which dem does not know
    calibration.add_fit_command(calibration_cli.add_commands(sub))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``drumopt`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    warnings.formatwarning = _format_warning
    try:
        rc = args.func(args)
    except (ValueError, FileNotFoundError, NotADirectoryError, IsADirectoryError) as exc:
        print(f"drumopt: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("drumopt: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
