"""``drumopt calibrate fit``: calibrate the coal–coal friction pair against the angle of repose.

What a DEM practitioner does by hand, with this project's own surrogate and optimiser:

1. **Design.** A scrambled Sobol design (``doe`` points, seeded) over the box of coal–coal
   sliding friction μs and rolling friction μr, plus the base coal's own values; one repose
   heap (:func:`dem.calibration.repose.build_heap`, one seed each) per point.
2. **Surrogate.** A :class:`surrogate.GPSurrogate` of the heap angle over (μs, μr), its noise
   learned from the seed-to-seed scatter of the heaps.
3. **Ask.** optuna (TPE, seeded) searches the surrogate for the point that minimises
   ``((m − target)² + s²)/tol² + w·d²``: m and s the predicted mean and standard deviation of
   the angle, ``tol`` the tolerance, d the distance from the base coal's values in units of the
   box (the heap angle alone does not pin two parameters down; among the pairs that give the
   angle, the one nearest the source study's values is kept), ``w`` = ``prior_weight``.
   **A cone, not a pile:** an angle of repose is the slope of a conical heap. Where the lifted
   column no longer flows into a cone (high rolling friction), the flanks of the 8 sectors
   differ by 10–22° and their mean angle scatters by ±5–7° from seed to seed; there the angle is
   not a material property. With ``max_sector_std`` > 0 a second GP models the heaps' sector
   scatter and the search only asks where it is predicted below that (default 8°: twice the
   3–6° of the conical heaps of ``docs/calibration.md``); a confirmation must meet it too.
4. **Tell.** That point is heaped (a new seed), joins the data, the surrogate is refitted —
   except when the asked point is predicted within ``tol/2`` of the target with s < ``tol/2``
   (or in the last of ``rounds``): then it is confirmed instead.
5. **Confirm.** ``seeds`` fresh heaps at the asked point; the calibration holds when their mean
   is within ``tol`` of the target. If not, the confirmation heaps join the data — replicates,
   from which the surrogate learns the seed-to-seed scatter that single heaps cannot show — and
   the loop goes on. The result is a named :class:`dem.coals.CoalModel`.

The coal–steel pair is not fitted: its sliding friction is what the sliding test measures
(``drumopt calibrate sliding`` reproduces it) and the heap stands on one particle layer, not
on the plate. Every heap is cached by the hash of its full config (coal, particles, stiffness,
seed, code version) in ``cache_dir``, so a re-run or an interrupted fit costs nothing for
what was done. ``evaluate`` replaces the heap by any ``{"mu_s", "mu_r", "seed"} -> angle``
callable (the tests use a cheap stand-in).
"""
from __future__ import annotations

import concurrent.futures as cf
import json
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import pandas as pd
from scipy.stats import qmc

from dem.calibration import check_range
from dem.coals import CoalModel, load_coal, save_coal
from studies.cache import RunCache, atomic_write_text, code_version, run_key

__all__ = ["fit_coal", "repose_evaluator", "DEFAULT_BOUNDS"]

optuna.logging.set_verbosity(optuna.logging.WARNING)

DEFAULT_BOUNDS = {"mu_s": (0.3, 1.0), "mu_r": (0.05, 0.8)}
TARGET_DEG = 37.8  # the source study's measured angle of repose
Evaluate = Callable[[Mapping[str, float]], float]


class _HeapEvaluator:
    """Angle (deg) of one repose heap of ``base`` with the point's coal–coal friction; picklable,
    so it runs in worker processes."""

    def __init__(self, base: CoalModel, particles: int, youngs_modulus: float, lift_speed: float,
                 threads: int = 1) -> None:
        self.base, self.particles, self.youngs_modulus = base, particles, youngs_modulus
        self.lift_speed, self.threads = lift_speed, threads

    def config(self, point: Mapping[str, float]) -> dict[str, Any]:
        coal = self.base.with_friction("trial", mu_s=point["mu_s"], mu_r=point["mu_r"])
        return {"test": "repose", "coal": coal.to_dict(), "particles": self.particles,
                "youngs_modulus": self.youngs_modulus, "lift_speed": self.lift_speed, "seed": int(point["seed"])}

    def __call__(self, point: Mapping[str, float]) -> dict[str, Any]:
        import numba

        from dem.calibration.repose import SCALE, build_heap, measure_repose_angle

        numba.set_num_threads(max(1, min(self.threads, numba.config.NUMBA_NUM_THREADS)))
        coal = self.base.with_friction("trial", mu_s=point["mu_s"], mu_r=point["mu_r"])
        h = build_heap(self.particles, int(point["seed"]), self.youngs_modulus, self.lift_speed, coal=coal)
        m = measure_repose_angle(h["positions"], h["radii"], base_layer=2.0 * SCALE)
        return {"angle_deg": m["angle_deg"], "sector_std_deg": m["sector_std_deg"],
                "pooled_angle_deg": m["pooled_angle_deg"], "heap_height_m": m["height"],
                "wall_time_s": h["wall_time_s"]}


def repose_evaluator(base: CoalModel | str, particles: int = 2000, youngs_modulus: float = 1e8,
                     lift_speed: float = 0.1) -> _HeapEvaluator:
    """The repose-heap evaluator of :func:`fit_coal` for the coal ``base``."""
    return _HeapEvaluator(load_coal(base) if isinstance(base, str) else base, particles, youngs_modulus,
                          lift_speed)


class _Runner:
    """Evaluates points (cached when the evaluator has a ``config``), ``jobs`` at a time."""

    def __init__(self, evaluate, cache_dir, jobs: int) -> None:
        self.evaluate, self.jobs = evaluate, jobs
        self.cache = RunCache(cache_dir) if cache_dir is not None and hasattr(evaluate, "config") else None
        self.cached = 0

    def __call__(self, points: list[dict[str, float]]) -> list[dict[str, Any]]:
        out: list[dict[str, Any] | None] = [None] * len(points)
        keys = [run_key(self.evaluate.config(p)) if self.cache is not None else None for p in points]
        todo = []
        for k, (p, key) in enumerate(zip(points, keys)):
            hit = self.cache.get(key) if self.cache is not None else None
            if hit is not None:
                out[k] = hit
                self.cached += 1
            else:
                todo.append(k)

        def done(k: int, r: Any) -> None:  # cached as soon as it is done: an interrupted fit keeps it
            r = r if isinstance(r, dict) else {"angle_deg": float(r)}
            out[k] = r
            if self.cache is not None:
                self.cache.put(keys[k], self.evaluate.config(points[k]), r)

        if self.jobs > 1 and len(todo) > 1:
            import multiprocessing

            ctx = multiprocessing.get_context("spawn")
            with cf.ProcessPoolExecutor(min(self.jobs, len(todo)), mp_context=ctx) as ex:
                futures = {ex.submit(self.evaluate, points[k]): k for k in todo}
                for f in cf.as_completed(futures):
                    done(futures[f], f.result())
        else:
            for k in todo:
                done(k, self.evaluate(points[k]))
        return [dict(p, **r) for p, r in zip(points, out)]


SCATTER = "sector_std_deg"  # the heap's sector-to-sector scatter of its flank angles (deg)


def _fit(df: pd.DataFrame, bounds, seed: int, scatter: bool = False):
    from surrogate import GPSurrogate

    outputs = ["angle_deg"] + ([SCATTER] if scatter else [])
    return GPSurrogate(inputs=dict(bounds), outputs=outputs, seed=seed, cv="row",
                       out_of_bounds="ignore").fit(df[list(bounds) + outputs])


def _ask(model, bounds, base: Mapping[str, float], target: float, tol: float, prior_weight: float,
         seed: int, n_trials: int = 300, max_scatter: float = 0.0) -> dict[str, float]:
    """optuna (TPE) on the surrogate: the point minimising the calibration loss (module docstring);
    with ``max_scatter`` > 0 a point whose predicted sector scatter exceeds it is penalised so
    heavily (10³ per degree², in units of tol²) that it is never chosen while any other is."""
    names = list(bounds)
    lo = np.array([bounds[k][0] for k in names])
    span = np.array([bounds[k][1] - bounds[k][0] for k in names])
    b = np.array([base[k] for k in names])

    def loss(x: np.ndarray) -> np.ndarray:
        p = model.predict(pd.DataFrame(x, columns=names))
        m, s = p["angle_deg_mean"].to_numpy(), p["angle_deg_std"].to_numpy()
        d2 = (((x - b) / span) ** 2).sum(axis=1)
        over = np.maximum(p[f"{SCATTER}_mean"].to_numpy() - max_scatter, 0.0) if max_scatter > 0 else 0.0
        return ((m - target) ** 2 + s**2) / tol**2 + prior_weight * d2 + 1e3 * over**2

    sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=64)
    study = optuna.create_study(sampler=sampler, direction="minimize")
    for _ in range(n_trials // 16):
        trials = [study.ask({k: optuna.distributions.FloatDistribution(*bounds[k]) for k in names})
                  for _ in range(16)]
        x = np.array([[t.params[k] for k in names] for t in trials])
        for t, v in zip(trials, loss(x)):
            study.tell(t, float(v))
    # polish on a fine grid around the best trial (2 inputs: cheap and exact enough)
    best = np.array([study.best_params[k] for k in names])
    g = np.linspace(-0.05, 0.05, 21)
    cand = np.clip(best + np.array(np.meshgrid(g, g)).reshape(2, -1).T * span, lo, lo + span)
    x = cand[np.argmin(loss(cand))]
    return dict(zip(names, (float(v) for v in x)))


def fit_coal(base: CoalModel | str = "table1", name: str = "coal-calibrated", *, target: float = TARGET_DEG,
             tolerance: float = 1.5, bounds: Mapping[str, tuple[float, float]] | None = None, doe: int = 8,
             rounds: int = 6, seeds: int = 3, particles: int = 2000, youngs_modulus: float = 1e8,
             lift_speed: float = 0.1, prior_weight: float = 1.0, max_sector_std: float = 8.0,
             jobs: int = 1, seed: int = 0,
             cache_dir: str | Path | None = None, out: str | Path | None = None, save: bool = False,
             evaluate: Evaluate | None = None, progress: Callable[[str], None] | None = print) -> dict[str, Any]:
    """Calibrate ``base``'s coal–coal (μs, μr) so its repose heap stands at ``target`` ± ``tolerance``
    degrees (module docstring). Returns ``{"coal", "runs", "confirm", "summary", "model"}``; with
    ``out`` writes ``runs.csv``, ``confirm.csv``, ``fit.json``, ``coal.json`` and ``fit.png``; with
    ``save`` stores the coal under ``name`` in the package's named coals (``dem/data/coals.json``).
    All options are checked before any heap is built."""
    base = load_coal(base) if isinstance(base, str) else base
    bounds = dict(DEFAULT_BOUNDS if bounds is None else bounds)
    if set(bounds) != {"mu_s", "mu_r"}:
        raise ValueError(f"bounds must give exactly mu_s and mu_r (got {sorted(bounds)})")
    for k, (lo, hi) in bounds.items():
        check_range(f"bounds.{k}[0]", lo, 0.0, 5.0)
        check_range(f"bounds.{k}[1]", hi, 0.0, 5.0)
        if not lo < hi:
            raise ValueError(f"bounds.{k} must be (low, high) with low < high (got {(lo, hi)!r})")
    target = check_range("target", target, 5.0, 80.0)
    tolerance = check_range("tolerance", tolerance, 0.1, 20.0)
    doe = check_range("doe", doe, 3, 200, integer=True)
    rounds = check_range("rounds", rounds, 0, 100, integer=True)
    seeds = check_range("seeds", seeds, 1, 50, integer=True)
    particles = check_range("particles", particles, 20, 20000, integer=True)
    youngs_modulus = check_range("youngs_modulus", youngs_modulus, 1e5, 1e12)
    lift_speed = check_range("lift_speed", lift_speed, 1e-3, 2.0)
    prior_weight = check_range("prior_weight", prior_weight, 0.0, 1e3)
    max_sector_std = check_range("max_sector_std", max_sector_std, 0.0, 90.0)
    jobs = check_range("jobs", jobs, 1, 64, integer=True)
    seed = check_range("seed", seed, 0, 2**31 - 1, integer=True)
    if not isinstance(name, str) or not name:
        raise ValueError("name must be a non-empty string")
    evaluate = evaluate or repose_evaluator(base, particles, youngs_modulus, lift_speed)
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    run = _Runner(evaluate, cache_dir, jobs)
    basept = {"mu_s": base.coal_coal.sliding_friction, "mu_r": base.coal_coal.rolling_friction}
    for k, v in basept.items():  # the base enters the design only if it lies in the box
        if not bounds[k][0] <= v <= bounds[k][1]:
            basept = None
            break
    names = ["mu_s", "mu_r"]
    lo = np.array([bounds[k][0] for k in names])
    hi = np.array([bounds[k][1] for k in names])
    x = qmc.scale(qmc.Sobol(2, scramble=True, seed=seed).random(doe), lo, hi)
    design = [dict(zip(names, map(float, r))) for r in x] + ([dict(basept)] if basept else [])
    next_seed = seed
    pts = []
    for p in design:
        pts.append(dict(p, seed=next_seed))
        next_seed += 1
    say(f"calibrate fit: {len(pts)} design heaps ({particles} {base.shape} particles, {base.rolling_model} rolling)")
    rows = run(pts)
    for r in rows:
        r["stage"] = "design"
    history = []
    model = None
    ask = None
    conf: list[dict[str, Any]] = []
    ok = False
    mean = sd = math.nan
    # the cone rule needs heaps that report their sector scatter (a stand-in evaluator may not)
    cone = max_sector_std > 0 and all(np.isfinite(r.get(SCATTER, np.nan)) for r in rows)
    q_conf = math.nan
    for rnd in range(rounds + 1):
        df = pd.DataFrame(rows)
        model = _fit(df, bounds, seed, scatter=cone)
        ask = _ask(model, bounds, basept or {k: 0.5 * (bounds[k][0] + bounds[k][1]) for k in names}, target,
                   tolerance, prior_weight, seed + rnd, max_scatter=max_sector_std if cone else 0.0)
        pred = model.predict(pd.DataFrame([ask]))
        m, s = float(pred["angle_deg_mean"].iloc[0]), float(pred["angle_deg_std"].iloc[0])
        q = float(pred[f"{SCATTER}_mean"].iloc[0]) if cone else math.nan
        history.append({"round": rnd, **ask, "predicted_deg": m, "predicted_std_deg": s,
                        "predicted_sector_std_deg": q, "n_runs": len(rows)})
        say(f"  round {rnd}: ask mu_s = {ask['mu_s']:.3f}, mu_r = {ask['mu_r']:.3f}: predicted {m:.2f} ± {s:.2f} deg "
            + (f"(sector scatter {q:.1f} deg) " if cone else "") + f"({len(rows)} heaps)")
        if abs(m - target) < 0.5 * tolerance and s < 0.5 * tolerance or rnd == rounds:
            # confirm with fresh seeds; if it fails, the replicates join the data (they also teach
            # the surrogate the seed-to-seed scatter) and the search goes on
            conf = run([dict(ask, seed=next_seed + k) for k in range(seeds)])
            next_seed += seeds
            ang = np.array([r["angle_deg"] for r in conf], float)
            mean = float(np.nanmean(ang))
            sd = float(np.nanstd(ang, ddof=1)) if seeds > 1 else 0.0
            q_conf = float(np.nanmean([r.get(SCATTER, np.nan) for r in conf])) if cone else math.nan
            ok = bool(abs(mean - target) <= tolerance) and (not cone or q_conf <= max_sector_std)
            history[-1].update(confirmed_deg=mean, confirmed_std_deg=sd, confirmed_sector_std_deg=q_conf,
                               confirmed=ok)
            say(f"  confirm at mu_s = {ask['mu_s']:.3f}, mu_r = {ask['mu_r']:.3f}: {mean:.2f} ± {sd:.2f} deg over "
                f"{seeds} seeds (target {target} ± {tolerance})"
                + (f", sector scatter {q_conf:.1f} deg (at most {max_sector_std:g})" if cone else "")
                + f": {'confirmed' if ok else 'NOT confirmed'}")
            for r in conf:
                r["stage"] = f"confirm {rnd}"
            if ok or rnd == rounds:
                break
            rows += conf
            continue
        new = run([dict(ask, seed=next_seed)])
        next_seed += 1
        for r in new:
            r["stage"] = f"round {rnd}"
        rows += new
    calib = {"test": "repose (lifted cylinder)", "target_deg": target, "tolerance_deg": tolerance,
             "angle_deg": mean, "angle_std_deg": sd, "angles_deg": ang.tolist(),
             "seeds": [int(r["seed"]) for r in conf], "confirmed": ok, "particles": particles,
             "max_sector_std_deg": max_sector_std if cone else None, "sector_std_deg": q_conf if cone else None,
             "pooled_angles_deg": [float(r["pooled_angle_deg"]) for r in conf if "pooled_angle_deg" in r],
             "youngs_modulus_Pa": youngs_modulus, "lift_speed_m_s": lift_speed, "base": base.name,
             "fitted": "coal_coal sliding_friction and rolling_friction", "bounds": {k: list(v) for k, v in bounds.items()},
             "n_heaps": len(rows) + len(conf), "prior_weight": prior_weight, "code_version": code_version(),
             "command": "drumopt calibrate fit"}
    coal = base.with_friction(
        name, mu_s=round(ask["mu_s"], 4), mu_r=round(ask["mu_r"], 4), calibration=calib,
        description=f"{base.shape.capitalize()}s with {base.rolling_model} rolling, coal-steel as Table 1; coal-coal "
                    f"friction calibrated to the source study's {target} deg heap by `drumopt calibrate fit`.")
    val = model.validation
    summary = {**calib, "mu_s": coal.coal_coal.sliding_friction, "mu_r": coal.coal_coal.rolling_friction,
               "rounds": history, "wall_time_s": time.perf_counter() - t0, "cached_heaps": run.cached,
               "surrogate_validation": json.loads(val.to_json(orient="records")) if val is not None else None}
    runs = pd.DataFrame(rows)
    confirm = pd.DataFrame(conf)
    if out is not None:
        d = Path(out)
        d.mkdir(parents=True, exist_ok=True)
        atomic_write_text(d / "runs.csv", runs.to_csv(index=False, float_format="%.6g"))
        atomic_write_text(d / "confirm.csv", confirm.to_csv(index=False, float_format="%.6g"))
        atomic_write_text(d / "fit.json", json.dumps(summary, indent=2, default=float))
        atomic_write_text(d / "coal.json", json.dumps({name: coal.to_dict()}, indent=2, sort_keys=True))
        _plot(d / "fit.png", model, runs, confirm, coal, bounds, target, tolerance)
    if save:
        save_coal(coal)
    return {"coal": coal, "runs": runs, "confirm": confirm, "summary": summary, "model": model}


def _plot(path: Path, model, runs, confirm, coal: CoalModel, bounds, target: float, tol: float) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.subplots()
    gs = np.linspace(*bounds["mu_s"], 60)
    gr = np.linspace(*bounds["mu_r"], 60)
    S, Rr = np.meshgrid(gs, gr)
    p = model.predict(pd.DataFrame({"mu_s": S.ravel(), "mu_r": Rr.ravel()}))
    M = p["angle_deg_mean"].to_numpy().reshape(S.shape)
    cs = ax.contourf(S, Rr, M, levels=20, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="predicted angle of repose (deg)")
    ax.contour(S, Rr, M, levels=[target - tol, target, target + tol], colors=["w", "r", "w"],
               linestyles=[":", "-", ":"])
    ax.scatter(runs["mu_s"], runs["mu_r"], c="k", s=14, label="heaps (design + rounds)")
    ax.scatter(confirm["mu_s"].iloc[:1], confirm["mu_r"].iloc[:1], marker="*", c="r", s=160,
               label=f"{coal.name}: μs {coal.coal_coal.sliding_friction:.3g}, μr {coal.coal_coal.rolling_friction:.3g}")
    ax.set_xlabel("coal–coal sliding friction μs")
    ax.set_ylabel(f"coal–coal rolling friction μr ({coal.rolling_model})")
    ax.set_title(f"{coal.shape} heap angle; red: {target}° target, white: ± {tol}°", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.savefig(path, dpi=120)


def add_fit_command(calibrate: Any) -> None:
    """Register ``drumopt calibrate fit`` under the ``calibrate`` sub-parsers."""
    from dem.coals import coal_names

    p = calibrate.add_parser("fit", help="calibrate the coal-coal friction pair to the 37.8 deg angle of repose "
                                         "(GP surrogate + optuna over repose heaps)")
    p.add_argument("--base", default="table1", help=f"coal to start from: {', '.join(coal_names())} (default table1)")
    p.add_argument("--name", default="coal-calibrated", help="name of the calibrated coal (default coal-calibrated)")
    p.add_argument("--target", type=float, default=TARGET_DEG, help=f"angle of repose, deg (default {TARGET_DEG})")
    p.add_argument("--tolerance", type=float, default=1.5, help="accepted |angle - target|, deg (default 1.5)")
    p.add_argument("--mu-s", type=float, nargs=2, default=DEFAULT_BOUNDS["mu_s"], metavar=("LO", "HI"),
                   help=f"coal-coal sliding friction range (default {DEFAULT_BOUNDS['mu_s']})")
    p.add_argument("--mu-r", type=float, nargs=2, default=DEFAULT_BOUNDS["mu_r"], metavar=("LO", "HI"),
                   help=f"coal-coal rolling friction range (default {DEFAULT_BOUNDS['mu_r']})")
    p.add_argument("--doe", type=int, default=8, help="Sobol design heaps besides the base coal (default 8)")
    p.add_argument("--rounds", type=int, default=6, help="most ask/tell rounds (default 6)")
    p.add_argument("--seeds", type=int, default=3, help="confirmation heaps (default 3)")
    p.add_argument("--particles", type=int, default=2000, help="particles per heap (default 2000)")
    p.add_argument("--youngs-modulus", type=float, default=1e8, metavar="PA",
                   help="coal's reduced Young's modulus, Pa (default 1e8, the shearer's)")
    p.add_argument("--prior-weight", type=float, default=1.0,
                   help="weight of the distance from the base coal's values (default 1)")
    p.add_argument("--max-sector-std", type=float, default=8.0, metavar="DEG",
                   help="ask and confirm only where the heap is a cone: its sectors' flank angles scatter by "
                        "at most this (default 8; 0: no such rule)")
    p.add_argument("--jobs", type=int, default=1, help="heaps at once, one thread each (default 1)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="results/calibrate/fit", help="output directory (default results/calibrate/fit)")
    p.add_argument("--cache", default=None, metavar="DIR", help="heap cache (default OUT/cache)")
    p.add_argument("--save", action="store_true",
                   help="store the calibrated coal among the named coals (dem/data/coals.json)")

    def run(args) -> int:
        r = fit_coal(args.base, args.name, target=args.target, tolerance=args.tolerance,
                     bounds={"mu_s": tuple(args.mu_s), "mu_r": tuple(args.mu_r)}, doe=args.doe, rounds=args.rounds,
                     seeds=args.seeds, particles=args.particles, youngs_modulus=args.youngs_modulus,
                     prior_weight=args.prior_weight, max_sector_std=args.max_sector_std, jobs=args.jobs,
                     seed=args.seed,
                     cache_dir=args.cache or str(Path(args.out) / "cache"), out=args.out, save=args.save)
        s = r["summary"]
        print(f"{args.name}: coal-coal mu_s = {s['mu_s']:.4g}, mu_r = {s['mu_r']:.4g}; heap {s['angle_deg']:.2f} ± "
              f"{s['angle_std_deg']:.2f} deg over {len(s['seeds'])} seeds ({'confirmed' if s['confirmed'] else 'NOT confirmed'}); "
              f"{s['n_heaps']} heaps ({s['cached_heaps']} cached), {s['wall_time_s']:.0f} s")
        print(f"wrote {args.out}/runs.csv, confirm.csv, fit.json, coal.json, fit.png"
              + ("; saved to the named coals" if args.save else ""))
        return 0 if s["confirmed"] else 1

    p.set_defaults(func=run)
