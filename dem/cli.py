"""``drumopt dem ...`` sub-commands."""
from __future__ import annotations

import argparse


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``drumopt dem`` and its sub-commands."""
    parser = subparsers.add_parser("dem", help="run the DEM engine")
    dem_sub = parser.add_subparsers(dest="dem_command", metavar="DEM_COMMAND")
    parser.set_defaults(func=lambda args: parser.print_help() or 2)
    del dem_sub
