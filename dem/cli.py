"""``drumopt dem ...`` sub-commands."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def out_dir_problem(out: str | os.PathLike) -> str | None:
    """Why the output directory ``out`` cannot be written (None when it can): checked before
    any work, so a bad --out costs seconds, not a simulation."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        return f"--out {path}: exists and is not a directory (the run writes several files into a directory)"
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                return f"--out {path}: {parent} is not a directory"
            if not os.access(parent, os.W_OK | os.X_OK):
                return f"--out {path}: {parent} is not writable"
            break
    if path.is_dir() and not os.access(path, os.W_OK | os.X_OK):
        return f"--out {path}: not writable"
    return None


_SET_RESERVED = {"preset": "use --preset", "seed": "use --seed"}


def _demo(args: argparse.Namespace) -> int:
    problem = out_dir_problem(args.out)
    if problem:
        print(f"drumopt dem demo: {problem}", file=sys.stderr)
        return 2
    from .demo import run_demo

    s = run_demo(args.out, n_particles=args.particles, duration=args.duration, seed=args.seed,
                 vtk=args.vtk, progress=not args.quiet)
    print(f"{s['n_particles']} spheres, dt = {s['dt']:.3g} s ({s['dt_fraction_of_rayleigh']:.2f} x Rayleigh), "
          f"{s['steps']} steps = {s['simulated_time']:.3g} s simulated in {s['wall_time_s']:.1f} s wall "
          f"({s['particle_steps_per_s']:.3g} particle-steps/s); {s['n_contacts']} contacts, "
          f"mean speed {s['mean_speed']:.3f} m/s (start-up incl. compilation {s['startup_s']:.1f} s)")
    print(f"wrote {args.out}/summary.json" + (f" and {args.out}/vtk/series.pvd" if args.vtk else ""))
    return 0


def _scene(args: argparse.Namespace) -> int:
    from .shearer.config import ConfigError, resolve
    from .shearer.scene import build_scene, write_scene

    problem = out_dir_problem(args.out)
    if problem:
        print(f"drumopt dem scene: {problem}", file=sys.stderr)
        return 2
    try:
        for key, hint in _SET_RESERVED.items():
            if any(item.partition("=")[0].strip() == key for item in args.set or []):
                raise ConfigError(f"--set {key}=...: {key} is not a config value; {hint}")
        cfg = resolve(args.preset, args.set or [], loading_mode=args.mode)
    except ConfigError as exc:
        print(f"drumopt dem scene: {exc}", file=sys.stderr)
        return 2
    scene = build_scene(cfg)
    write_scene(scene, args.out, png=not args.no_png)
    d = cfg.drum
    print(f"{cfg.preset} scene, {cfg.loading_mode}: Dy = {d.vane_diameter:g} m, B = {d.width:g} m, "
          f"Dg = {d.barrel_diameter:.4g} m, alpha = {d.helical_angle:g} deg, Z = {d.n_vanes}, "
          f"lead = {d.lead:.4g} m, vane clearance at the barrel = {d.vane_clearance():.4g} m")
    for part in scene.parts.values():
        lo, hi = part.bounds
        m = part.motion
        what = ("region, not a wall" if not part.is_wall else
                "static" if m.is_static else
                f"omega = ({', '.join(f'{w:+.4g}' for w in m.angular_velocity)}) rad/s, "
                f"v = ({', '.join(f'{v:+.4g}' for v in m.velocity)}) m/s")
        print(f"  {part.name:<12} {part.n_triangles:>6} triangles  bbox x [{lo[0]:+.3f}, {hi[0]:+.3f}] "
              f"y [{lo[1]:+.3f}, {hi[1]:+.3f}] z [{lo[2]:+.3f}, {hi[2]:+.3f}] m  {what}")
    files = "*.stl, scene.json" + ("" if args.no_png else ", scene.png")
    print(f"wrote {args.out}/{{{files}}}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from .shearer.config import ConfigError, parse_set
    from .shearer.run import run_scenario
    from .simulation import SimulationError

    problem = out_dir_problem(args.out)
    if problem:
        print(f"drumopt dem run: {problem}", file=sys.stderr)
        return 2
    try:
        overrides = parse_set(args.set or [])
        for key, hint in _SET_RESERVED.items():
            if key in overrides:
                raise ConfigError(f"--set {key}={overrides[key]}: {key} is not a config value; {hint}")
        config = {"preset": args.preset, **overrides}
        if args.mode:
            config["loading_mode"] = args.mode
        s = run_scenario(config, seed=args.seed, out=args.out, progress=not args.quiet, vtk=args.vtk)
    except ConfigError as exc:
        print(f"drumopt dem run: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"drumopt dem run: {exc}\n(the timeseries so far is in {args.out}/timeseries.csv)", file=sys.stderr)
        return 1

    def f(x, fmt=".1f"):
        return "n/a" if x is None else format(x, fmt)

    print(f"{s['preset']} {s['loading_mode']}, Dg/Dy = {s['barrel_ratio']:g}, alpha = {s['helical_angle']:g} deg, "
          f"seed {s['seed']}: {s['simulated_time']:.3g} s simulated in {s['wall_time_s']:.1f} s wall "
          f"({s['steps']} steps of {s['dt']:.3g} s; E = {s['youngs_modulus']:.3g} Pa)")
    w, iv, fate = s["steady_info"]["window"], s["loading_rate_interval"], s["fate"]
    print(f"  loading rate {f(s['loading_rate'])} % [{f(iv[0])}, {f(iv[1])}] (fate-based, by count, over "
          f"{w[0]:g}-{w[1]:g} s: {'steady' if s['steady'] else 'NOT steady: ' + s['steady_info']['reason']}); "
          f"by mass {f(s['loading_rate_mass'])} %; cumulative {f(s['loading_rate_cumulative'])} %")
    print(f"  axial velocity {f(s['axial_velocity'], '.3f')} m/s; cut coal by fate over the run: "
          + ", ".join(f"{k} {int(v)}" for k, v in fate["run"]["count"].items() if k != "none")
          + f"; in the drum or its path at the end {fate['in_reach_at_end']['count']}, loosened (not counted) "
          f"{fate['loosened']['count']}")
    print("  section share (face → end plate): " + " ".join(f(x, ".1f") for x in s["section_share"])
          + " %; filling rate " + ", ".join(f"{k} {f(v)} %" for k, v in s["filling_rate"].items()))
    if s["scale"].get("scope"):
        print(f"  scale: {s['scale']['scope']}")
    print(f"wrote {args.out}/summary.json, timeseries.csv, final.png" + (", vtk/series.pvd" if args.vtk else ""))
    return 0


def _keys(args: argparse.Namespace) -> int:
    """Every shearer config key with its preset value, allowed range and meaning (from the schema)."""
    from .schema import field_table, key_lines
    from .shearer.config import ShearerConfig, resolve

    rows = [r for r in field_table(ShearerConfig) if r["key"] != "preset"]
    print("\n".join(key_lines(rows, resolve(args.preset).flat(), args.grep)))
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
    scene = sub.add_parser("scene", help="write the shearer scene (STL per part, three-view PNG, JSON) to check "
                                         "the geometry before a run")
    scene.add_argument("--preset", default="paper", choices=("smoke", "lab", "paper"),
                       help="fidelity preset (default paper)")
    scene.add_argument("--out", default="results/scene", help="output directory (default results/scene)")
    scene.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a config value, e.g. --set drum.barrel_ratio=0.6 (repeatable)")
    scene.add_argument("--mode", choices=("ejection", "pushing"), default=None,
                       help="loading mode (default: the preset's, ejection)")
    scene.add_argument("--no-png", action="store_true", help="skip the PNG")
    scene.set_defaults(func=_scene)
    keys = sub.add_parser("keys", help="list every shearer config key (--set KEY=VALUE): the preset's value, the "
                                       "allowed range and what it means, with its unit")
    keys.add_argument("--preset", default="paper", choices=("smoke", "lab", "paper"),
                      help="whose values to show (default paper)")
    keys.add_argument("grep", nargs="?", default="", help="only keys or descriptions containing this text")
    keys.set_defaults(func=_keys)
    run = sub.add_parser("run", help="run the shearer scenario: drum cutting and loading a bonded coal wall")
    run.add_argument("--preset", default="smoke", choices=("smoke", "lab", "paper"),
                     help="fidelity preset (default smoke)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a config value, e.g. --set drum.barrel_ratio=0.6 (repeatable)")
    run.add_argument("--mode", choices=("ejection", "pushing"), default=None,
                     help="loading mode (default: the preset's, ejection)")
    run.add_argument("--seed", type=int, default=0, help="seed: wall packing and drum start phase (default 0)")
    run.add_argument("--out", default="results/run", help="run directory (default results/run)")
    run.add_argument("--vtk", action="store_true", help="also write ParaView files (vtk/series.pvd)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_run)
