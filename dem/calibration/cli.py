"""``drumopt calibrate rebound | sliding | repose | bulk-density``: the seed's calibration tests."""
from __future__ import annotations

import argparse
import json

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


def _bulk_density(args: argparse.Namespace) -> int:
    from ._common import _plain
    from .pour import run_bulk_density

    out = _out(args, "bulk-density")
    r = run_bulk_density(seeds=args.seeds, seed=args.seed, out=out, coal=args.coal, n_particles=args.particles,
                         radius=args.radius, radius_spread=args.radius_spread, density=args.density,
                         youngs_modulus=args.youngs_modulus, box_side=args.box_side, margin=args.margin,
                         cloud_fraction=args.cloud_fraction, ke_threshold=args.ke_threshold,
                         max_settle_time=args.max_settle_time, dt_fraction=args.dt_fraction, threads=args.threads)
    s = r["summary"]
    if args.json:
        print(json.dumps(_plain(s), indent=2))
        return 0
    cc = s["coal_coal"]
    print(f"bulk density: {s['particles']} {s['shape']} particles of coal {s['coal']!r} ({s['rolling_model']} rolling, "
          f"coal-coal mu_s {cc['sliding_friction']:g}, mu_r {cc['rolling_friction']:g}), r = {s['radius_m'] * 1e3:g} mm "
          f"(spread {s['radius_spread']:g}), particle density {s['particle_density_kg_m3']:g} kg/m3, poured into a "
          f"{s['box_side_m']:.3f} m steel box, E_coal = {s['youngs_modulus_coal_Pa']:.3g} Pa, dt = {s['dt_s']:.3g} s")
    for res in r["results"]:
        print(f"  seed {res.seed}: rho_bulk {res.bulk_density:.1f} +- {res.bulk_density_sem:.1f} kg/m3 (solid fraction "
              f"{res.solid_fraction:.4f} +- {res.solid_fraction_sem:.4f} over {len(res.sub_fractions)} sub-volumes), "
              f"measured {res.measured_volume * 1e3:.1f} L, bed {res.bed_height * 1e3:.0f} mm, "
              f"{'at rest' if res.settled else 'NOT at rest'} after {res.simulated_time:.2f} s, {res.wall_time_s:.1f} s")
    print(f"  loose bulk density {s['bulk_density_kg_m3']:.1f} +- {s['bulk_density_std_kg_m3']:.1f} kg/m3 over "
          f"{len(s['seeds'])} seeds (standard error {s['bulk_density_sem_kg_m3']:.1f}); solid fraction "
          f"{s['solid_fraction']:.4f}; assumed until now {s['assumed_bulk_density_kg_m3']:g}; wall time "
          f"{s['wall_time_s']:.1f} s")
    print(f"wrote {out}/bulk_density.csv, bulk_density.json, bulk_density.png")
    return 0


def add_commands(subparsers: argparse._SubParsersAction) -> argparse._SubParsersAction:
    """Register ``drumopt calibrate`` and its sub-commands; returns its sub-parsers (``fit`` is
    added by :mod:`studies.calibration`)."""
    from ..coals import coal_names
    from . import pour
    from .repose import DEFAULT_COAL, DEFAULT_PARTICLES, DEFAULT_YOUNGS_MODULUS
    from .rebound import DEFAULT_RESTITUTIONS, DROP_HEIGHT

    parser = subparsers.add_parser("calibrate", help="the seed's calibration tests (rebound, sliding, repose, bulk-density)")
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

    bd = sub.add_parser("bulk-density", help="loose poured bulk density of a named coal (pour into a box)")
    common(bd, "bulk-density", DEFAULT_YOUNGS_MODULUS,
           f"default {DEFAULT_YOUNGS_MODULUS:g}, the shearer runs' reduced stiffness")
    bd.add_argument("--coal", default=DEFAULT_COAL, metavar="NAME",
                    help=f"named coal to pour: {', '.join(coal_names())} (default {DEFAULT_COAL}, the shearer's)")
    bd.add_argument("--particles", "--n-particles", type=int, default=pour.DEFAULT_PARTICLES, dest="particles",
                    help=f"number of particles (default {pour.DEFAULT_PARTICLES})")
    bd.add_argument("--seeds", type=int, default=3, help="number of seeds, seed ... seed+seeds-1 (default 3)")
    bd.add_argument("--radius", type=float, default=pour.DEFAULT_RADIUS, metavar="M",
                    help=f"volume-equivalent particle radius in m (default {pour.DEFAULT_RADIUS})")
    bd.add_argument("--radius-spread", type=float, default=None,
                    help="sphere radii uniform in radius x (1 +- spread) (default: the coal's)")
    bd.add_argument("--density", type=float, default=COAL.density, metavar="KG_M3",
                    help=f"particle density in kg/m3 (default Table 1's {COAL.density:g})")
    bd.add_argument("--box-side", type=float, default=None, metavar="M",
                    help="side of the square box in m (default: 10 diameters, or the bed as tall as wide)")
    bd.add_argument("--margin", type=float, default=2.0,
                    help="distance of the measurement volume from walls, floor and surface, in diameters (default 2)")
    bd.add_argument("--cloud-fraction", type=float, default=0.35,
                    help="solid fraction of the initial random cloud (default 0.35, near the densest: the least fall)")
    bd.add_argument("--ke-threshold", type=float, default=1e-6, metavar="J",
                    help="at rest below this mean kinetic energy per particle (default 1e-6 J)")
    bd.add_argument("--max-settle-time", type=float, default=5.0, metavar="S",
                    help="settle at most this long after the fall, s (default 5)")
    bd.add_argument("--dt-fraction", type=float, default=0.2,
                    help="time step as a fraction of the Rayleigh time (default 0.2)")
    bd.add_argument("--threads", type=int, default=1,
                    help="numba threads (default 1: faster than 2 on a shared 2-core machine)")
    bd.add_argument("--json", action="store_true", help="print the summary (bulk_density.json) instead of the table")
    bd.set_defaults(func=_bulk_density)
    return sub

