"""``drumopt dem ...`` sub-commands."""
from __future__ import annotations

import argparse


def _demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    s = run_demo(args.out, n_particles=args.particles, duration=args.duration, seed=args.seed,
                 vtk=args.vtk, progress=not args.quiet)
    print(f"{s['n_particles']} spheres, dt = {s['dt']:.3g} s ({s['dt_fraction_of_rayleigh']:.2f} x Rayleigh), "
          f"{s['steps']} steps = {s['simulated_time']:.3g} s simulated in {s['wall_time_s']:.1f} s wall "
          f"({s['particle_steps_per_s']:.3g} particle-steps/s); {s['n_contacts']} contacts, "
          f"mean speed {s['mean_speed']:.3f} m/s")
    print(f"wrote {args.out}/summary.json" + (f" and {args.out}/vtk/series.pvd" if args.vtk else ""))
    return 0


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``drumopt dem`` and its sub-commands."""
    parser = subparsers.add_parser("dem", help="run the DEM engine")
    sub = parser.add_subparsers(dest="dem_command", metavar="DEM_COMMAND")
    parser.set_defaults(func=lambda args: parser.print_help() or 2)
    demo = sub.add_parser("demo", help="coal spheres tumbling in a rotating drum shell (a quick engine demo)")
    demo.add_argument("--out", default="results/demo", help="output directory (default results/demo)")
    demo.add_argument("--particles", type=int, default=1500, help="number of spheres (default 1500)")
    demo.add_argument("--duration", type=float, default=1.0, help="simulated time in s (default 1.0)")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--vtk", action="store_true", help="also write ParaView files")
    demo.add_argument("--quiet", action="store_true", help="no progress bar")
    demo.set_defaults(func=_demo)
