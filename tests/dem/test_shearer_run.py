"""The shearer scenario end to end (issue 4): a short smoke run and its summary's rules, the
conveying direction of both loading modes, determinism, bad input before any work."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dem import Simulation
from dem.shearer import build_scene, resolve, run_scenario
from dem.shearer.config import ConfigError
from dem.shearer.geometry import hand_sign, vane_hand

SHORT = {"run.duration": 0.6, "run.sample_interval": 0.05, "metrics.steady_window_start": 0.1,
         "metrics.steady_window_end": 0.6}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    import os

    d = tmp_path_factory.mktemp("drumopt-cache")
    old = os.environ.get("DRUMOPT_CACHE")
    os.environ["DRUMOPT_CACHE"] = str(d)
    yield d
    if old is None:
        os.environ.pop("DRUMOPT_CACHE")
    else:
        os.environ["DRUMOPT_CACHE"] = old


@pytest.fixture(scope="module")
def smoke_run(cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke-run")
    s = run_scenario({"preset": "smoke", "seed": 3, "barrel_ratio": 0.55, **SHORT}, out=out)
    return s, out


def test_summary_holds_the_issue_keys(smoke_run):
    s, out = smoke_run
    from dem.shearer.run import SUMMARY_KEYS

    for k in SUMMARY_KEYS + ("loading_rate_mass_interval", "youngs_modulus", "status", "crush_events"):
        assert k in s, k
    assert set(s["zone_mass"]) == {"conveyor", "gap", "drum_track", "other"}
    assert len(s["section_loading_rate"]) == len(s["section_share"]) == 6
    assert set(s["filling_rate"]) == {"input", "conveying", "front", "rear"}
    assert set(s["fate"]["run"]["count"]) == {"conveyor", "gap", "drum_track", "other", "crushed", "none"}
    assert s["scale"]["froude"] == pytest.approx(0.34, abs=0.005) and "smoke" not in s["scale"]["scope"]
    assert s["steady_info"]["window"][0] == pytest.approx(0.1) and s["steady_info"]["batch_s"] > 0
    assert s["config"]["drum"]["barrel_ratio"] == 0.55 and s["barrel_ratio"] == 0.55
    assert s["simulated_time"] == pytest.approx(0.6, abs=s["dt"])
    ce = s["crush_events"]  # every crush event listed, each of one kind
    assert ce["n"] == len(ce["events"]) == sum(ce["kinds"].values())
    assert all(e["kind"] in ("jam", "impact") and e["overlap"] > 0 for e in ce["events"])
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["loading_rate"] == s["loading_rate"]
    assert (out / "timeseries.csv").read_text().count("\n") == 14  # header + 13 samples: t = 0, 0.05, …, 0.6
    assert (out / "final.png").stat().st_size > 10_000


def test_zone_masses_sum_to_excavated_and_the_fates_add_up(smoke_run):
    s, _ = smoke_run
    assert s["excavated_mass"] > 0.0  # the drum cut something in 0.6 s
    assert sum(s["zone_mass"].values()) == pytest.approx(s["excavated_mass"], rel=1e-12)
    assert 0.0 <= s["loading_rate_cumulative"] <= 100.0
    assert s["loading_rate_cumulative"] == pytest.approx(100.0 * s["zone_mass"]["conveyor"] / s["excavated_mass"],
                                                         rel=1e-12)
    f = s["fate"]
    run = f["run"]["count"]
    # the cut coal is fated, in the drum or unsettled at the end; the drum fully engaged cuts from t = 0
    assert run["none"] == f["in_reach_at_end"]["count"] + f["unsettled_at_end"]["count"]
    assert run["none"] > 0 and f["in_reach_at_end"]["count"] > 0
    # the drum really removes the coal of its swept envelope: 0.6 s into the cut at least 80 % of
    # the lumps the pick circle has reached are off their bonded place (excavated), fated or
    # crushed (measured 87 %; the rest is the sliver grazed in the last vane passages)
    assert f["n_cut"] > 100 and f["n_cut_removed"] >= 0.8 * f["n_cut"], (f["n_cut_removed"], f["n_cut"])
    for k, v in f["window"]["count"].items():
        assert 0 <= v <= run[k], k
    fated = sum(v for k, v in run.items() if k != "none")
    if fated:
        assert s["loading_rate_run"] == pytest.approx(100.0 * run["conveyor"] / fated)
    if s["loading_rate"] is not None:
        assert sum(x for x in s["section_share"] if x is not None) == pytest.approx(s["loading_rate"])


def test_same_seed_same_summary(smoke_run, cache):
    s, _ = smoke_run
    again = run_scenario({"preset": "smoke", "seed": 3, "barrel_ratio": 0.55, **SHORT})
    for k in ("loading_rate", "loading_rate_cumulative", "fate", "axial_velocity", "zone_mass", "excavated_mass",
              "n_particles", "steps"):
        assert again[k] == s[k], k
    assert again["build"]["packing"]["cached"]  # the second run reused the settled wall


def test_a_retry_draws_another_drum_start_phase(cache):
    """attempt > 0 (the study runner's retry) changes the drum's start phase and nothing else
    about the scene, so that a retry does not repeat a deterministic failure; attempt 0 is the
    run as it always was."""
    from dem.shearer.run import _build

    cfg = resolve("smoke")
    phases = [_build(cfg, 5, a)[1]["drum_start_phase_deg"] for a in (0, 1, 2, 0)]
    assert phases[0] == phases[3] and len(set(phases[:3])) == 3
    assert all(0.0 <= p < 360.0 / cfg.drum.n_vanes for p in phases)
    with pytest.raises(ConfigError, match="attempt"):
        run_scenario({"preset": "smoke", "attempt": -1})


def test_the_gap_starts_full_and_its_fill_is_not_cut_coal(cache):
    from dem.shearer.run import _build

    cfg = resolve("smoke")
    sim, info = _build(cfg, 0)
    n_wall, n_fill = info["n_wall"], info["n_gap_fill"]
    assert n_fill > 50 and sim.n_particles == n_wall + n_fill
    p, r = sim.positions[n_wall:], sim.radii[n_wall:]
    c = cfg.conveyor
    assert np.all(p[:, 1] - r > -c.gap) and np.all(p[:, 1] + r < 0.0)  # between the sidewall and the face
    assert np.all(p[:, 2] - r > 0.0) and np.all(p[:, 2] + r <= c.sidewall_height)
    assert np.all(p[:, 0] <= cfg.drum_center[0] + r)  # behind the drum axis
    assert not sim.frozen[n_wall:].any() and sim.frozen[:n_wall].all()
    _, off = _build(cfg.replace({"conveyor.prefill_gap": False}), 0)
    assert off["n_gap_fill"] == 0 and off["n_wall"] == n_wall


@pytest.mark.parametrize("mode", ["ejection", "pushing"])
def test_a_particle_in_the_blade_envelope_is_conveyed_towards_the_conveyor(mode):
    """One coal sphere between two vanes at mid-height and mid-width, the drum turning in
    ``mode`` (no wall, no gravity: only the vane acts on it): the vane sweeping into it
    drives it towards the conveyor (−y)."""
    cfg = resolve("smoke", loading_mode=mode)
    scene = build_scene(cfg)
    d = cfg.drum
    chi = hand_sign(vane_hand(mode))
    r = 0.25 * (d.vane_diameter + d.barrel_diameter)  # mid vane height
    y = 0.5 * d.width
    psi = 2 * math.pi * 0.5 / d.n_vanes + chi * 2 * math.pi * y / d.lead  # half way between vanes 0 and 1
    c = np.asarray(cfg.drum_center)
    p0 = c + np.array([r * math.sin(psi), y - 0.5 * d.width, r * math.cos(psi)])
    sim = Simulation(gravity=(0.0, 0.0, 0.0), seed=0)
    sim.add_spheres([p0], 0.006, material="coal")
    part = scene.parts["drum"]
    m = part.motion
    sim.add_mesh(part.vertices, part.triangles, material="steel", center=m.center, velocity=m.velocity,
                 angular_velocity=m.angular_velocity)
    sim.run(duration=0.6)
    dy = sim.positions[0, 1] - p0[1]
    assert dy < -0.05, f"{mode}: moved {dy:+.4f} m along y"
    assert sim.velocities[0, 1] < 0.0


@pytest.mark.parametrize("override, match", [
    ({"barrel_ratio": 1.2}, "drum.barrel_ratio"),
    ({"helical_angle": 75.0}, "drum.helical_angle"),
    ({"drum.vane_thickness": 0.2}, "intersect"),
    ({"coal_wall.depth": 0.05}, "coal_wall.depth"),
    ({"bonds.radius_multiplier": 2.0}, "bonds.radius_multiplier"),
    ({"bonds.modulus_ratio": 0.0}, "bonds.modulus_ratio"),
    ({"coal.radius": -0.01}, "coal.radius"),
    ({"no_such_key": 1}, "unknown"),
    ({"seed": "x"}, "seed"),
])
def test_bad_config_is_refused_before_any_work(override, match, monkeypatch):
    import dem.shearer.coal_wall as cw

    monkeypatch.setattr(cw, "packing", lambda *a, **k: pytest.fail("packing built for a bad config"))
    with pytest.raises(ConfigError, match=match):
        run_scenario({"preset": "smoke", **override})


def test_cli_run_writes_the_run_directory(cache, tmp_path, capsys):
    from studies.cli import main

    sets = [f"--set={k}={v}" for k, v in SHORT.items()]
    rc = main(["dem", "run", "--preset", "smoke", "--mode", "pushing", "--seed", "3", "--quiet",
               "--out", str(tmp_path), *sets, "--set", "drum.barrel_ratio=0.55"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "loading rate" in printed and "axial velocity" in printed
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["loading_mode"] == "pushing" and s["seed"] == 3
    rc = main(["dem", "run", "--preset", "smoke", "--set", "drum.helical_angle=90", "--out", str(tmp_path)])
    assert rc == 2
    assert "drum.helical_angle" in capsys.readouterr().err


def test_a_smoke_run_in_each_mode_reaches_a_steady_cut_and_ejection_loads_more(cache):
    """Issue #16's "Done when" for `smoke`, in the default suite: the default smoke run (4 s of
    the fully engaged cut, Dg/Dy 0.5, α 15°, seed 0; ~1 min each on 2 threads) in each mode
    passes the steadiness test, and its loading rate is the fate-based share over the steady
    window (conveyor-fated cut coal over all fated cut coal, by count) with a 95 % interval
    around it. And the source study's headline (its Table 2: ejection loads ~20 points more
    than pushing): ejection lies above pushing by more than both intervals' half-widths
    together. (These seeds were steady in 0.5.0's four-seed table, `docs/performance.md`.)"""
    ej, pu = (run_scenario({"preset": "smoke", "loading_mode": m, "seed": 0}) for m in ("ejection", "pushing"))
    for s in (ej, pu):
        assert s["status"] == "finished" and s["steady"] is True, (s["loading_mode"], s["steady_info"]["reason"])
        start, end = s["steady_info"]["window"]  # whole batches from the window's start
        assert start == pytest.approx(2.0) and 3.0 < end <= 4.0 + 1e-9
        lo, hi = s["loading_rate_interval"]
        assert lo <= s["loading_rate"] <= hi and hi - lo > 0
        window = s["fate"]["window"]["count"]
        assert sum(window.values()) == s["steady_info"]["n_fated"] > 0
        assert s["loading_rate"] == pytest.approx(100.0 * window["conveyor"] / sum(window.values()), rel=1e-12)
    h = sum(0.5 * (s["loading_rate_interval"][1] - s["loading_rate_interval"][0]) for s in (ej, pu))
    assert ej["loading_rate"] - pu["loading_rate"] > h, (ej["loading_rate"], pu["loading_rate"], h)


@pytest.mark.slow
def test_a_cowl_holds_pushing_mode_coal_for_the_vanes(cache):
    """In pushing mode the drum's bottom sweeps backwards, and without a cowl most of the cut
    coal leaves the drum at its back bottom into the cut track (docs/shearer.md). A cowl behind
    the drum holds it in the vanes' reach: on the smoke drum at Dg/Dy 0.5, α 15°, seed 0 (two 4-s
    runs, ~5 min each on one core) the steady loading rate with the cowl lies above the one without
    by more than both 95 % intervals' half-widths together, and the drum track takes less of the
    fated coal. (Measured: 40.1 % [28.9, 51.4] with the cowl against 5.7 % [0, 13.5] without.) The cowl's
    runs crush more coal between the picks and the floor, hence the higher crush limit."""
    base = {"preset": "smoke", "loading_mode": "pushing", "seed": 0}
    plain = run_scenario(base)
    cowl = run_scenario(base | {"cowl.enabled": True, "run.crush_limit": 0.05})
    h = sum(0.5 * (s["loading_rate_interval"][1] - s["loading_rate_interval"][0]) for s in (plain, cowl))
    assert cowl["loading_rate"] - plain["loading_rate"] > h, (cowl["loading_rate"], plain["loading_rate"], h)

    def track_share(s):
        count = s["fate"]["window"]["count"]
        return count["drum_track"] / sum(count.values())

    assert track_share(cowl) < 0.5 * track_share(plain)


@pytest.mark.slow
def test_full_scale_screw_chokes_at_the_largest_barrel(cache):
    """Full scale (`paper`, ejection, α 15°, 10-s cut; two runs of ~35–50 min each on one core):
    a helical conveyor chokes once its fill ratio ψ ∝ 1 / ((1 − (Dg/Dy)²) tan α) passes ~0.3–0.4
    (docs/shearer.md: ψ 0.08–0.25 at Dg/Dy ≤ 0.79, 0.68–0.86 at 0.94). So at Dg/Dy 850/900 the
    steady loading rate lies below that at 0.49 by more than both 95 % intervals' half-widths
    together, and so does the axial velocity. (The seeds are the full-scale sweep's,
    `studies/paper_sweep.toml`, whose 0.6.0 runs gave 82.2 % [80.7, 83.7] and 55.7 % [53.2, 58.2],
    axial velocity 0.572 and 0.335 m/s.)"""
    runs = [run_scenario({"preset": "paper", "loading_mode": "ejection", "barrel_ratio": br, "helical_angle": 15.0},
                         seed=seed) for br, seed in ((0.4861111111111111, 2454031904), (0.9444444444444444, 1414150138))]
    mid, big = runs
    h = sum(0.5 * (s["loading_rate_interval"][1] - s["loading_rate_interval"][0]) for s in runs)
    assert mid["loading_rate"] - big["loading_rate"] > h, (mid["loading_rate"], big["loading_rate"], h)
    assert big["axial_velocity"] < 0.8 * mid["axial_velocity"]


def test_the_chain_carries_off_the_coal_in_the_groove_and_it_stays_loaded():
    """conveyor.carries_away: a free particle whose centre is in the groove (between the
    sidewalls' inner faces, below the near sidewall's top) is taken out at the sample — frozen,
    parked below the floor — and is classified in the conveyor zone from then on; coal above the
    groove, in the gap, or held, is left alone; with carries_away false nothing is taken."""
    from dem.materials import Material
    from dem.shearer import metrics
    from dem.shearer.run import _Bodies, _Chain

    cfg = resolve("smoke")
    zones = metrics.Zones.from_config(cfg)
    c = cfg.conveyor
    y_mid = -c.gap - 0.5 * c.width
    pts = np.array([[0.0, y_mid, c.pan_height + 0.01],  # in the groove: carried
                    [0.1, y_mid, c.sidewall_height + 0.03],  # above the groove (in flight): left
                    [0.0, -0.5 * c.gap, 0.02],  # in the gap: left
                    [0.2, y_mid, c.pan_height + 0.01]])  # in the groove but held: left
    sim = Simulation(gravity=(0.0, 0.0, -9.81))
    sim.add_material(Material("coal", density=1280.0, youngs_modulus=1e7, poisson_ratio=0.3))
    sim.add_spheres(pts, np.full(4, 0.008), material="coal")
    # a lump whose centre is in the groove, and one whose centre is above it: taken whole, or left whole
    sim.add_clumps([[-0.1, y_mid, c.pan_height + 0.02], [-0.2, y_mid, c.sidewall_height + 0.004]], "pyramid",
                   material="coal", scale=0.01)
    sim.freeze([3])
    bodies = _Bodies(sim, 1280.0)
    chain = _Chain(sim, cfg, zones, pitch=0.05)
    chain.advance(sim, bodies, exclude=np.array([], dtype=np.int64))
    assert chain.mask.tolist() == [0, 4, 5, 6, 7, 8]
    assert sim.frozen.tolist() == [True, False, False, True] + [True] * 5 + [False] * 5
    assert sim.positions[0, 2] < 0.0 and np.all(sim.positions[4:9, 2] < 0.0)  # parked below the floor
    assert sim.clump_positions[0, 2] < 0.0
    np.testing.assert_allclose(bodies.mass[4:9].sum(), sim.clump_masses[0], rtol=1e-12)  # shares sum to the lump
    off = _Chain(sim, cfg.replace({"conveyor.carries_away": False}), zones, pitch=0.05)
    sim.unfreeze([0])
    off.advance(sim, bodies, exclude=np.array([], dtype=np.int64))
    assert off.mask.size == 0


def test_the_carried_count_only_grows_and_is_reported(smoke_run):
    s, out = smoke_run
    import csv

    rows = list(csv.DictReader((out / "timeseries.csv").open()))
    carried = [int(r["n_carried_away"]) for r in rows]
    assert carried == sorted(carried) and s["n_carried_away"] == carried[-1]


def test_a_lump_wall_run_counts_each_lump_whole(tmp_path, monkeypatch):
    """coal.shape = "pyramid": the wall is bonded five-sphere lumps, and every member of a lump
    carries the lump's zone and fate (the metrics read lumps as bodies), so each count of cut,
    loaded or lost particles is five times a count of lumps; masses are the lumps' own."""
    monkeypatch.setenv("DRUMOPT_CACHE", str(tmp_path))  # a fresh packing of ~270 25-mm lumps
    s = run_scenario({"preset": "smoke", "loading_mode": "ejection", "coal.shape": "pyramid",
                      "coal.model": "table1-pyramid", "coal.radius": 0.025, "coal.radius_spread": 0.0,
                      "metrics.bulk_density": 650.0,
                      "run.duration": 1.0, "metrics.steady_window_start": 0.5, "metrics.steady_window_end": 1.0},
                     seed=0)
    assert s["status"] == "finished" and s["build"]["coal"]["shape"] == "pyramid"
    assert s["n_particles"] == 5 * (s["build"]["n_bodies_wall"] + s["build"]["n_gap_fill"] // 5)
    f = s["fate"]
    assert f["n_cut"] > 0 and f["n_cut"] % 5 == 0
    for part in ("run", "window"):
        assert all(v % 5 == 0 for v in f[part]["count"].values()), f[part]["count"]
    # a lump of r_eq 25 mm (± 10 %) weighs 0.084 kg (ρ 4/3 π r³, 0.061–0.11): the cut mass is whole lumps'
    lump = 1280.0 * 4.0 / 3.0 * np.pi * 0.025**3
    n_lumps = sum(f["run"]["count"].values()) / 5
    assert 0.75 * lump < sum(f["run"]["mass"].values()) / n_lumps < 1.3 * lump


def test_the_crush_report_counts_and_lists_every_event():
    """crush_events: counts by what was touched and by kind, and each event's figures."""
    from types import SimpleNamespace

    from dem.shearer.run import _crush_report

    def event(t, walls, held, kind):
        return {"time": t, "particle": 7, "overlap": 0.31234567, "speed": 0.5, "approach_speed": 2.6,
                "impact_overlap": 0.04, "step_overlap": 0.005, "kind": kind, "walls": walls, "held": held,
                "bonded": 1, "free": 2}

    crusher = SimpleNamespace(events=[event(0.4, ["drum", "floor"], 0, "jam"), event(0.2, [], 3, "jam"),
                                      event(0.9, [], 0, "impact")], limit=50, escaped=[11])
    r = _crush_report(crusher)
    assert r["n"] == 3 and r["against_held"] == 1 and r["in_free_chains"] == 1
    assert r["against_walls"] == {"drum": 1, "floor": 1} and r["kinds"] == {"jam": 2, "impact": 1}
    assert r["first_time"] == 0.2 and r["escaped"] == 1 and r["limit"] == 50
    assert [e["time"] for e in r["events"]] == [0.4, 0.2, 0.9] and r["events"][0]["overlap"] == 0.3123
    assert r["events"][1] == {"time": 0.2, "particle": 7, "overlap": 0.3123, "speed": 0.5, "approach_speed": 2.6,
                              "impact_overlap": 0.04, "step_overlap": 0.005, "kind": "jam", "walls": [],
                              "held": 3, "bonded": 1, "free": 2}
    json.dumps(r)  # it goes into summary.json
