"""``drumopt calibrate rebound | sliding | repose``: the seed's calibration tests."""
from __future__ import annotations

import argparse

from ..materials import COAL


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, e.g. 0.1,0.5,0.9 (got {text!r})")


def _out(args, name):
    return args.out or f"results/calibrate/{name}"


def _rebound(args: argparse.Namespace) -> int:
    from .rebound import run_rebound

    out = _out(args, "rebound")
    r = run_rebound(restitutions=args.restitutions, orientations=args.orientations, drop_height=args.drop_height,
                    compare_sphere=not args.no_sphere, youngs_modulus=args.youngs_modulus,
                    dt_fraction=args.dt_fraction, seed=args.seed, out=out)
    s, t = r["summary"], r["table"]
    print(f"rebound: pyramid lump dropped {s['drop_height_m'] * 1e3:.0f} mm onto steel, {s['landing']}, "
          f"E_coal = {s['youngs_modulus_coal_Pa']:.3g} Pa, dt = {s['dt_fraction_of_rayleigh']:g} x Rayleigh")
    print("  e      H1 lump (mm)        H1 sphere (mm)  sphere analytic e_r^2 H (mm)")
    for _, row in t.iterrows():
        sph = (f"{row['H1_sphere_m'] * 1e3:8.2f}        {row['H1_sphere_analytic_m'] * 1e3:8.2f}"
               if "H1_sphere_m" in t else "")
        print(f"  {row['restitution']:.2f}  {row['H1_pyramid_mean_m'] * 1e3:7.2f} ± {row['H1_pyramid_std_m'] * 1e3:5.2f}"
              f"     {sph}")
    for name, f in s["fits"].items():
        print(f"  fit {name}: H1 = {f['a'] * 1e3:.4g} mm * exp({f['b']:.4g} e), R^2 = {f['r2']:.4f}")
    print(f"  monotonic in e: {s['monotonic']}; wall time {s['wall_time_s']:.1f} s")
    print(f"wrote {out}/rebound.csv, rebound_drops.csv, rebound.json, rebound.png")
    return 0


def _sliding(args: argparse.Namespace) -> int:
    from .sliding import run_sliding

    out = _out(args, "sliding")
    from ..clumps import SHAPES

    r = run_sliding(shapes=args.shapes or SHAPES, rate=args.rate, max_angle=args.max_angle,
                    youngs_modulus=args.youngs_modulus, dt_fraction=args.dt_fraction,
                    v_threshold=args.v_threshold, seed=args.seed, out=out)
    s, t = r["summary"], r["table"]
    inp = s["input"]
    print(f"sliding: coal on steel (mu_s = {inp['mu_s']:g}: atan = {inp['atan_mu_s_deg']:.2f} deg; mu_r = "
          f"{inp['mu_r']:g}: atan = {inp['atan_mu_r_deg']:.2f} deg), tilt {s['rate_deg_per_s']:g} deg/s "
          f"(lag ~{s['ramp_lag_deg']:.3f} deg), E_coal = {s['youngs_modulus_coal_Pa']:.3g} Pa")
    for _, row in t.iterrows():
        implied = (f"implied mu_s = {row['implied_mu_s']:.4f}" if row["mode"] == "slide" else
                   f"implied mu_r = {row['implied_mu_r']:.4f}" if row["mode"] == "roll" else "")
        print(f"  {('ball' if row['shape'] == 'sphere' else row['shape']):<9} {row['critical_angle_deg']:7.3f} deg "
              f"{row['mode']:<5} (predicted {row['predicted_angle_deg']:.3f} deg {row['predicted_mode']})  {implied}")
    print(f"  wall time {s['wall_time_s']:.1f} s")
    print(f"wrote {out}/sliding.csv, sliding.json, sliding.png")
    return 0


def _repose(args: argparse.Namespace) -> int:
    from .repose import run_repose

    out = _out(args, "repose")
    r = run_repose(particles=args.particles, seeds=args.seeds, youngs_modulus=args.youngs_modulus,
                   lift_speed=args.lift_speed, cylinder_radius=args.cylinder_radius, sectors=args.sectors,
                   dt_fraction=args.dt_fraction, threads=args.threads, seed=args.seed, out=out, coal=args.coal)
    s, t = r["summary"], r["table"]
    cc = s["coal_coal"]
    print(f"repose: {s['particles']} {s['shape']} particles of coal {s['coal']!r} ({s['rolling_model']} rolling, "
          f"coal-coal mu_s {cc['sliding_friction']:g}, mu_r {cc['rolling_friction']:g}), cylinder R = {s['cylinder_radius_m']:.3f} m lifted at "
          f"{s['lift_speed_m_s']:g} m/s, E_coal = {s['youngs_modulus_coal_Pa']:.3g} Pa (reduced), "
          f"dt = {s['dt_s']:.3g} s")
    for _, row in t.iterrows():
        print(f"  seed {int(row['seed'])}: {row['angle_deg']:.2f} deg (sd over sectors {row['sector_std_deg']:.2f}; "
              f"pooled fit {row['pooled_angle_deg']:.2f}), heap height {row['heap_height_m'] * 1e3:.0f} mm, "
              f"{row['wall_time_s']:.1f} s")
    print(f"  angle of repose {s['angle_deg']:.2f} ± {s['angle_std_deg']:.2f} deg over {len(t)} seeds "
          f"(standard error {s['angle_sem_deg']:.2f}) "
          f"(source study's experiment {s['seed_experiment_deg']} deg); wall time {s['wall_time_s']:.1f} s")
    print(f"wrote {out}/repose.csv, repose.json, repose.png")
    return 0


def add_commands(subparsers: argparse._SubParsersAction) -> argparse._SubParsersAction:
    """Register ``drumopt calibrate`` and its sub-commands; returns its sub-parsers (``fit`` is
    added by :mod:`studies.calibration`)."""
    from ..coals import coal_names
    from .repose import DEFAULT_COAL, DEFAULT_PARTICLES, DEFAULT_YOUNGS_MODULUS
    from .rebound import DEFAULT_RESTITUTIONS, DROP_HEIGHT

    parser = subparsers.add_parser("calibrate", help="the seed's calibration tests (rebound, sliding, repose)")
    sub = parser.add_subparsers(dest="calibrate_command", metavar="TEST")
    parser.set_defaults(func=lambda args: parser.print_help() or 2)

    def common(p, name, e_default, e_help):
        p.add_argument("--out", default=None, help=f"output directory (default results/calibrate/{name})")
        p.add_argument("--youngs-modulus", type=float, default=e_default, metavar="PA",
                       help=f"Young's modulus of coal in Pa ({e_help})")
        p.add_argument("--seed", type=int, default=0)

    reb = sub.add_parser("rebound", help="drop test: first rebound height vs coal-steel restitution, exp fit")
    common(reb, "rebound", COAL.youngs_modulus, f"default Table 1's {COAL.youngs_modulus:g}")
    reb.add_argument("--restitutions", type=_floats, default=list(DEFAULT_RESTITUTIONS), metavar="E1,E2,...",
                     help="coal-steel restitutions (default 0.1,...,0.9)")
    reb.add_argument("--orientations", type=int, default=5,
                     help="random landing orientations averaged per restitution; 0 = flat, base down (default 5)")
    reb.add_argument("--drop-height", type=float, default=DROP_HEIGHT, metavar="M",
                     help=f"drop height of the lowest point in m (default {DROP_HEIGHT})")
    reb.add_argument("--no-sphere", action="store_true", help="skip the sphere comparison")
    reb.add_argument("--dt-fraction", type=float, default=0.05,
                     help="time step as a fraction of the Rayleigh time (default 0.05: ~70 steps per impact)")
    reb.set_defaults(func=_rebound)

    sl = sub.add_parser("sliding", help="tilted plane: critical angle and roll/slide per particle shape")
    common(sl, "sliding", COAL.youngs_modulus, f"default Table 1's {COAL.youngs_modulus:g}")
    sl.add_argument("--shapes", type=lambda s: [v for v in s.split(",") if v], default=None,
                    metavar="S1,S2,...", help="shapes from sphere,pyramid,straight,square (default all)")
    sl.add_argument("--rate", type=float, default=2.0, help="tilt rate in deg/s (default 2)")
    sl.add_argument("--max-angle", type=float, default=45.0, help="stop the ramp here, deg (default 45)")
    sl.add_argument("--v-threshold", type=float, default=1e-5, metavar="M_S",
                    help="centre speed that marks the onset, m/s (default 1e-5)")
    sl.add_argument("--dt-fraction", type=float, default=0.2,
                    help="time step as a fraction of the Rayleigh time (default 0.2)")
    sl.set_defaults(func=_sliding)

    rp = sub.add_parser("repose", help="angle of repose of a heap of a named coal (lifted cylinder)")
    common(rp, "repose", DEFAULT_YOUNGS_MODULUS,
           f"default {DEFAULT_YOUNGS_MODULUS:g}, reduced from Table 1's {COAL.youngs_modulus:g} for speed")
    rp.add_argument("--particles", type=int, default=DEFAULT_PARTICLES,
                    help=f"number of particles (default {DEFAULT_PARTICLES})")
    rp.add_argument("--seeds", type=int, default=3, help="number of seeds, seed ... seed+seeds-1 (default 3)")
    rp.add_argument("--lift-speed", type=float, default=0.1, metavar="M_S",
                    help="cylinder lifting speed in m/s (default 0.1)")
    rp.add_argument("--cylinder-radius", type=float, default=None, metavar="M",
                    help="cylinder radius in m (default: settled column about as tall as wide)")
    rp.add_argument("--sectors", type=int, default=8, help="azimuthal sectors of the measurement (default 8)")
    rp.add_argument("--dt-fraction", type=float, default=0.2,
                    help="time step as a fraction of the Rayleigh time (default 0.2)")
    rp.add_argument("--threads", type=int, default=1,
                    help="numba threads (default 1: faster than 2 on a shared 2-core machine)")
    rp.add_argument("--coal", default=DEFAULT_COAL, metavar="NAME",
                    help=f"named coal to heap: {', '.join(coal_names())} (default {DEFAULT_COAL}, the shearer's)")
    rp.set_defaults(func=_repose)
    return sub

