"""The shearer scene: config presets, overrides and validation; the drum mesh (bounding box,
barrel, vane count, lead and helix angle, no intersecting vanes); the loading-mode
convention checked kinematically on the mesh; scene output (STL, PNG, JSON); adding it to
a Simulation; one sphere conveyed towards the conveyor in both modes; the CLI.
"""
from __future__ import annotations

import json
import math

import numba
import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from dem import Material, Simulation
from dem.geometry.mesh import MeshTopology
from dem.io.stl import read_stl
from dem.shearer.config import PRESETS, ConfigError, ShearerConfig, allowed_keys, parse_set, resolve
from dem.shearer.geometry import (
    cowl_mesh,
    angular_velocity,
    drum_mesh,
    hand_sign,
    radial,
    rotation_sign,
    vane_hand,
)
from dem.shearer.scene import add_scene_to_simulation, build_scene, write_scene

MODES = ("ejection", "pushing")


def _radius(cfg: ShearerConfig, pts: np.ndarray) -> np.ndarray:
    """Distance of points (n, 3) from the drum axis (along y through the drum centre)."""
    c = np.asarray(cfg.drum_center)
    return np.hypot(pts[:, 0] - c[0], pts[:, 2] - c[2])


def _psi(cfg: ShearerConfig, pts: np.ndarray) -> np.ndarray:
    """Angle about +y from +z (right-hand rule), rad."""
    c = np.asarray(cfg.drum_center)
    return np.arctan2(pts[:, 0] - c[0], pts[:, 2] - c[2])


# --------------------------------------------------------------------------- config


@pytest.mark.parametrize("preset", list(PRESETS))
def test_presets_resolve_and_round_trip_through_json(preset):
    cfg = resolve(preset)
    assert cfg.preset == preset and cfg.loading_mode == "ejection"
    text = json.dumps(cfg.to_dict())
    back = ShearerConfig.from_dict(json.loads(text))
    assert back == cfg
    with pytest.raises(AttributeError):
        cfg.drum.barrel_ratio = 0.7  # frozen


def test_preset_values_follow_design():
    paper, lab, smoke = resolve("paper"), resolve("lab"), resolve("smoke")
    assert (paper.drum.vane_diameter, paper.drum.width, paper.drum.n_vanes) == (0.9, 0.9, 3)
    assert paper.drum.helical_angle == 15.0 and paper.drum.rpm == 45.0 and paper.haulage_speed == 1.65
    assert (paper.coal_wall.length, paper.coal_wall.depth, paper.coal_wall.height) == (2.5, 0.9, 1.05)
    assert paper.conveyor.gap == 0.1
    assert paper.drum.lead == pytest.approx(math.pi * 0.9 * math.tan(math.radians(15)))
    assert (lab.drum.vane_diameter, lab.drum.width, lab.drum.rpm, lab.haulage_speed) == (0.42, 0.45, 45.0, 1.0)
    assert 0.15 <= lab.drum.barrel_diameter <= 0.24
    assert smoke.drum.vane_diameter < lab.drum.vane_diameter
    # the seed's barrel range 0.30–0.85 m is allowed at full scale
    for dg in (0.30, 0.85):
        assert resolve("paper", {"drum.barrel_ratio": dg / 0.9}).drum.barrel_diameter == pytest.approx(dg)


def test_overrides_parse_and_apply_in_every_form():
    a = resolve("paper", {"drum.barrel_ratio": 0.6, "drum.helical_angle": 20, "drum.n_vanes": 4})
    b = resolve("paper", ["drum.barrel_ratio=0.6", "drum.helical_angle=20", "drum.n_vanes=4"])
    c = resolve("paper", {"drum": {"barrel_ratio": "0.6", "helical_angle": "20", "n_vanes": "4"}})
    assert a == b == c
    assert a.drum.barrel_ratio == 0.6 and a.drum.n_vanes == 4 and isinstance(a.drum.n_vanes, int)
    d = resolve("paper", {"drum.barrel_ratio": np.float64(0.6), "drum.helical_angle": np.int64(20),
                          "drum.n_vanes": np.int64(4)})  # numpy scalars, as from a design of experiments
    assert d == a and type(d.drum.n_vanes) is int and type(d.drum.barrel_ratio) is float
    assert a.drum.barrel_diameter == pytest.approx(0.54)
    assert resolve("smoke", ["ranging_arm.hauls=false"]).ranging_arm.hauls is False
    p = resolve("paper", loading_mode="pushing")
    assert p.loading_mode == "pushing"
    assert resolve("paper", ["loading_mode=ejection"], loading_mode="pushing").loading_mode == "pushing"
    assert parse_set(["a.b = 1", "c=x=y"]) == {"a.b": "1", "c": "x=y"}
    assert a.replace(["drum.barrel_ratio=0.4"]).drum.barrel_ratio == 0.4
    with pytest.raises(ConfigError, match="key=value"):
        parse_set(["drum.barrel_ratio"])
    with pytest.raises(ConfigError, match="unknown shearer preset"):
        resolve("huge")


def test_a_named_coal_brings_its_particle():
    """coal.model alone sets the particle the named coal was calibrated on (shape and size spread);
    the sphere default is untouched."""
    lump = resolve("smoke", {"coal.model": "table1-pyramid", "metrics.bulk_density": 650.0}).coal
    assert (lump.shape, lump.radius_spread) == ("pyramid", 0.0)
    default = resolve("smoke").coal
    assert (default.model, default.shape, default.radius_spread) == ("coal-calibrated", "sphere", 0.1)


@pytest.mark.parametrize("overrides, key, allowed", [
    ({"drum.barrel_ratio": 1.0}, "drum.barrel_ratio", "(0, 1)"),  # Dg = Dy
    ({"drum.barrel_ratio": 1.2}, "drum.barrel_ratio", "(0, 1)"),  # Dg > Dy
    ({"drum.barrel_ratio": 0.97}, "drum.barrel_ratio", "(0, 0.9556]"),  # vane lower than the minimum
    ({"drum.helical_angle": 0}, "drum.helical_angle", "(0, 60)"),
    ({"drum.helical_angle": 60}, "drum.helical_angle", "(0, 60)"),
    ({"drum.helical_angle": -10}, "drum.helical_angle", "(0, 60)"),
    ({"drum.n_vanes": 1}, "drum.n_vanes", "[2, 4]"),
    ({"drum.n_vanes": 5}, "drum.n_vanes", "[2, 4]"),
    ({"drum.n_vanes": 4, "drum.helical_angle": 5, "drum.vane_thickness": 0.07}, "drum.vane_thickness",
     "intersect"),
    ({"coal_wall.depth": 0.6}, "coal_wall.depth", ">= 0.9"),  # web depth B = 0.9 does not fit
    ({"coal_wall.height": 0.8}, "coal_wall.height", ">= 1.03"),
    ({"run.duration": 120.0, "metrics.steady_window_end": 100.0}, "coal_wall.length", ">= 4.32"),
    ({"drum.start_engagement": 1.2}, "drum.start_engagement", "[0, 1]"),
    ({"coal.model": "table1-epsd2"}, "metrics.bulk_density", "has none"),  # no measured pour: say so
    ({"coal.shape": "pyramid"}, "coal.model 'coal-calibrated'", "calibrated for sphere particles"),
    ({"coal.shape": "cube"}, "coal.shape", "sphere, pyramid, straight, square"),
    ({"coal.model": "table1-pyramid", "coal.radius_spread": 0.1, "metrics.bulk_density": 650.0},
     "coal.radius_spread", "set coal.radius_spread = 0"),  # the lump the heap calibrated has one size
    ({"drum.start_embedment": 0.2}, "drum.start_embedment", "replaced by drum.start_engagement"),
    ({"drum.width": -0.9}, "drum.width", "> 0"),
    ({"drum.vane_thickness": 0}, "drum.vane_thickness", "> 0"),
    ({"picks.size": -0.01}, "picks.size", "> 0"),
    ({"conveyor.gap": -0.1}, "conveyor.gap", "> 0"),
    ({"coal_wall.length": -2.5}, "coal_wall.length", "> 0"),
    ({"picks.per_vane": 100}, "picks.per_vane", "do not fit"),
    ({"ranging_arm.height": 0.6}, "ranging_arm", "intersects the conveyor"),
    ({"metrics.steady_window_start": 8.0, "metrics.steady_window_end": 6.0}, "metrics.steady_window_start",
     "start < end"),
    ({"loading_mode": "sideways"}, "loading_mode", "ejection, pushing"),
    ({"drum.n_vanes": 3.5}, "drum.n_vanes", "integer"),
    ({"drum.n_vanes": "three"}, "drum.n_vanes", "integer"),
    ({"drum.width": "wide"}, "drum.width", "number"),
    ({"drum.width": True}, "drum.width", "number"),
    ({"loading_mode": 3}, "loading_mode", "one of ejection, pushing (got 3)"),
    ({"ranging_arm.hauls": "maybe"}, "ranging_arm.hauls", "true or false"),
])
def test_bad_config_is_a_clear_error_naming_the_key_and_range(overrides, key, allowed):
    with pytest.raises(ValueError) as info:
        resolve("paper", overrides)
    msg = str(info.value)
    assert key in msg and allowed in msg, msg


def test_unknown_keys_list_the_allowed_ones():
    with pytest.raises(ConfigError) as info:
        resolve("smoke", {"drum.barel_ratio": 0.5})
    msg = str(info.value)
    assert "drum.barel_ratio" in msg
    for k in ("drum.barrel_ratio", "drum.helical_angle", "conveyor.gap", "loading_mode"):
        assert k in msg
    assert "drum.barrel_ratio" in allowed_keys() and "preset" not in allowed_keys()


def test_vane_intersection_rule_is_at_the_barrel():
    """Normal gap (S/Z)·cos β(r) − t is smallest at the barrel (tan β_g = S/(π·Dg))."""
    d = resolve("paper", {"drum.n_vanes": 4, "drum.helical_angle": 8.0}).drum
    tan_bg = d.lead / (math.pi * d.barrel_diameter)
    assert d.hub_helix_angle == pytest.approx(math.degrees(math.atan(tan_bg)))
    assert d.vane_clearance() == pytest.approx(d.lead / 4 * math.cos(math.atan(tan_bg)) - d.vane_thickness)
    radii = np.linspace(0.5 * d.barrel_diameter, 0.5 * d.vane_diameter, 7)
    gaps = [d.vane_clearance(r) for r in radii]
    assert np.all(np.diff(gaps) > 0)
    t_max = d.vane_clearance() + d.vane_thickness
    resolve("paper", {"drum.n_vanes": 4, "drum.helical_angle": 8.0, "drum.vane_thickness": 0.99 * t_max})
    with pytest.raises(ConfigError, match="drum.vane_thickness"):
        resolve("paper", {"drum.n_vanes": 4, "drum.helical_angle": 8.0, "drum.vane_thickness": 1.01 * t_max})


# --------------------------------------------------------------------------- drum mesh


def _shells(vertices: np.ndarray, triangles: np.ndarray) -> int:
    """Number of edge-connected triangle shells."""
    topo = MeshTopology(vertices, triangles)
    nb = topo.tri_neighbors
    t = np.repeat(np.arange(nb.shape[0]), 3)
    ok = nb.ravel() >= 0
    g = coo_matrix((np.ones(ok.sum()), (t[ok], nb.ravel()[ok])), shape=(nb.shape[0],) * 2)
    return int(connected_components(g, directed=False)[0])


@pytest.mark.parametrize("preset", list(PRESETS))
@pytest.mark.parametrize("mode", MODES)
def test_drum_mesh_is_valid_closed_and_has_the_right_parts(preset, mode):
    cfg = resolve(preset, loading_mode=mode)
    dm = drum_mesh(cfg)
    topo = MeshTopology(dm.vertices, dm.triangles, name="drum")  # no degenerate triangles
    assert topo.is_closed and topo.signed_volume() > 0
    d, p = cfg.drum, cfg.picks
    assert dm.component_names == ("barrel", *(f"vane{k}" for k in range(d.n_vanes)), "end_plate", "pick")
    n_picks = d.n_vanes * p.per_vane + p.end_plate
    assert _shells(dm.vertices, dm.triangles) == 2 + d.n_vanes + n_picks
    for name in dm.component_names:
        part = MeshTopology(dm.vertices, dm.triangles[dm.select(name)])
        assert part.is_closed and part.signed_volume() > 0, name


@pytest.mark.parametrize("preset", list(PRESETS))
def test_drum_bounding_box_matches_dy_and_b_and_barrel_radius(preset):
    cfg = resolve(preset)
    d = cfg.drum
    dm = drum_mesh(cfg)
    c = np.asarray(cfg.drum_center)
    Ry, Rg = 0.5 * d.vane_diameter, 0.5 * d.barrel_diameter
    body = dm.triangles[~dm.select("pick")]
    v = dm.vertices[np.unique(body)]
    lo, hi = v.min(axis=0) - c, v.max(axis=0) - c
    assert lo[1] + c[1] == pytest.approx(0.0, abs=1e-12) and hi[1] + c[1] == pytest.approx(d.width)
    for k in (0, 2):
        assert -lo[k] == pytest.approx(Ry, rel=1e-9) and hi[k] == pytest.approx(Ry, rel=1e-9)
    assert _radius(cfg, v).max() == pytest.approx(Ry, rel=1e-9)
    # barrel: radius Dg/2, from the face end into the end plate
    vb = dm.vertices[np.unique(dm.triangles[dm.select("barrel")])]
    rb = _radius(cfg, vb)
    assert rb.max() == pytest.approx(Rg, rel=1e-9)
    assert np.all((rb < 1e-12) | np.isclose(rb, Rg, rtol=1e-9))
    assert vb[:, 1].min() == pytest.approx(0.0, abs=1e-12)
    assert d.width - d.end_plate_thickness < vb[:, 1].max() <= d.width
    # vanes reach from inside the barrel to Dy/2
    for k in range(d.n_vanes):
        rv = _radius(cfg, dm.vertices[np.unique(dm.triangles[dm.select(f"vane{k}")])])
        assert rv.min() < Rg and rv.max() == pytest.approx(Ry, rel=1e-9)
    # picks stick out beyond the vane tips, up to the cutting radius; the lowest tip is above the floor
    all_r = _radius(cfg, dm.vertices)
    assert Ry < all_r.max() <= cfg.cutting_radius * (1 + 1e-9)
    assert dm.vertices[:, 2].min() >= cfg.drum.floor_clearance - 1e-12


@pytest.mark.parametrize("overrides", [{}, {"drum.n_vanes": 2, "drum.helical_angle": 8.0},
                                       {"drum.n_vanes": 4, "drum.helical_angle": 30.0, "drum.barrel_ratio": 0.35}])
@pytest.mark.parametrize("mode", MODES)
def test_vane_lead_helix_angle_and_hand(overrides, mode):
    """Vertices on the vane tips lie on helices of lead S = πDy·tanα: the angle from the plane
    perpendicular to the axis at Dy is α; the sense of winding is the mode's hand."""
    cfg = resolve("paper", overrides, loading_mode=mode)
    d = cfg.drum
    dm = drum_mesh(cfg)
    Ry = 0.5 * d.vane_diameter
    chi = hand_sign(vane_hand(mode))
    for k in range(d.n_vanes):
        tri = dm.triangles[dm.select(f"vane{k}") & dm.helicoid]
        n = np.cross(dm.vertices[tri[:, 1]] - dm.vertices[tri[:, 0]], dm.vertices[tri[:, 2]] - dm.vertices[tri[:, 0]])
        for face in (n[:, 1] > 0, n[:, 1] < 0):  # the two helicoidal faces
            ids = np.unique(tri[face])
            v = dm.vertices[ids]
            tip = np.isclose(_radius(cfg, v), Ry, rtol=1e-9)
            v = v[tip][np.argsort(v[tip][:, 1])]
            psi = np.unwrap(_psi(cfg, v))
            slope, _ = np.polyfit(v[:, 1], psi, 1)  # dψ/dy = χ·2π/S
            assert np.ptp(psi - slope * v[:, 1]) < 1e-9  # exactly a helix
            assert np.sign(slope) == chi
            assert 2 * math.pi / abs(slope) == pytest.approx(d.lead, rel=1e-9)
            alpha = math.degrees(math.atan(1.0 / (Ry * abs(slope))))
            assert alpha == pytest.approx(d.helical_angle, abs=1e-6)
        # vane k starts at angle 2πk/Z at the face end (mid-thickness)
        v0 = dm.vertices[np.unique(tri)]
        at_face = v0[np.isclose(v0[:, 1], 0.0) & np.isclose(_radius(cfg, v0), Ry)]
        mid = math.atan2(*np.sin(_psi(cfg, at_face)).sum(keepdims=True), *np.cos(_psi(cfg, at_face)).sum(keepdims=True))
        assert math.remainder(mid - 2 * math.pi * k / d.n_vanes, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def _winding(points: np.ndarray, tri_pts: np.ndarray) -> np.ndarray:
    """Generalised winding number of each point with respect to a closed triangle mesh."""
    out = np.empty(points.shape[0])
    for s in range(0, points.shape[0], 64):
        p = points[s:s + 64, None, None, :]
        a, b, c = (tri_pts[None, :, i, :] - p[:, :, 0] for i in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("ijk,ijk->ij", a, np.cross(b, c))
        den = la * lb * lc + np.einsum("ijk,ijk->ij", a, b) * lc + np.einsum("ijk,ijk->ij", a, c) * lb \
            + np.einsum("ijk,ijk->ij", b, c) * la
        out[s:s + 64] = (2 * np.arctan2(det, den)).sum(axis=1) / (4 * math.pi)
    return out


@pytest.mark.parametrize("overrides", [
    {},  # paper defaults
    {"drum.n_vanes": 4, "drum.helical_angle": 8.0, "drum.barrel_ratio": 0.35},  # gap at the barrel ≈ 0.03 m
    {"drum.n_vanes": 4, "drum.helical_angle": 5.0, "drum.barrel_ratio": 0.35, "drum.vane_thickness": "limit"},
])
def test_vanes_do_not_intersect(overrides):
    """No vertex of another vane lies inside vane 0 (winding number), and outside the barrel
    the closest vertices of two vanes are no nearer than the normal clearance the config
    derives ((S/Z)·cos β_g − t, here down to 2 mm)."""
    overrides = {"mesh.segments_per_turn": 36, **overrides}
    if overrides.get("drum.vane_thickness") == "limit":  # 2 mm short of touching at the barrel
        d = resolve("paper", {**overrides, "drum.vane_thickness": 0.01}).drum
        overrides["drum.vane_thickness"] = d.vane_clearance() + d.vane_thickness - 0.002
    cfg = resolve("paper", overrides)
    d = cfg.drum
    assert d.vane_clearance() > 0
    dm = drum_mesh(cfg)
    Rg, Ry = 0.5 * d.barrel_diameter, 0.5 * d.vane_diameter
    vanes = [dm.triangles[dm.select(f"vane{k}")] for k in range(d.n_vanes)]
    t0 = dm.vertices[vanes[0]]
    own = dm.vertices[np.unique(vanes[0])]
    own = own[_radius(cfg, own) >= Rg * (1 - 1e-9)]
    # the winding number sees vane 0's solid: its mid-surface at mid-radius is inside
    chi = hand_sign(vane_hand(cfg.loading_mode))
    y = np.linspace(0.05, d.width - d.end_plate_thickness - 0.05, 5)
    mid = np.asarray(cfg.drum_center) + 0.5 * (Rg + Ry) * radial(chi * 2 * math.pi * y / d.lead)
    mid[:, 1] = y
    assert np.allclose(_winding(mid, t0), 1.0, atol=1e-6)
    for j in range(1, d.n_vanes):
        other = dm.vertices[np.unique(vanes[j])]
        w = _winding(other[::2], t0)
        assert np.all(np.abs(w) < 0.5), (j, np.abs(w).max())
        other = other[_radius(cfg, other) >= Rg * (1 - 1e-9)]
        dist = np.linalg.norm(other[:, None, :] - own[None, :, :], axis=-1).min()
        assert dist >= 0.99 * d.vane_clearance(), (dist, d.vane_clearance())


def test_the_intersection_check_sees_vanes_that_intersect():
    """The same check on a drum built from an unvalidated, too-thick config finds vertices of
    one vane inside another (so the test above can fail), and validation refuses it."""
    import dataclasses

    cfg = resolve("paper", {"drum.n_vanes": 4, "drum.helical_angle": 8.0, "mesh.segments_per_turn": 36})
    t_max = cfg.drum.vane_clearance() + cfg.drum.vane_thickness
    bad = dataclasses.replace(cfg, drum=dataclasses.replace(cfg.drum, vane_thickness=1.3 * t_max))
    with pytest.raises(ConfigError, match="drum.vane_thickness"):
        bad.replace({})
    dm = drum_mesh(bad)
    t0 = dm.vertices[dm.triangles[dm.select("vane0")]]
    other = dm.vertices[np.unique(dm.triangles[dm.select("vane1")])]
    assert (np.abs(_winding(other[::2], t0)) > 0.5).any()


# --------------------------------------------------------------------------- loading mode


def test_face_side_moves_up_in_ejection_and_down_in_pushing():
    for mode, up in (("ejection", True), ("pushing", False)):
        cfg = resolve("paper", loading_mode=mode)
        w = angular_velocity(cfg)
        assert np.allclose(w, [0.0, rotation_sign(mode) * 45 * 2 * math.pi / 60, 0.0])
        r_face = np.array([cfg.drum.vane_diameter / 2, 0.0, 0.0])  # +x: towards the uncut coal
        vz = np.cross(w, r_face)[2]
        assert (vz > 0) == up and abs(vz) == pytest.approx(cfg.drum.omega * cfg.drum.vane_diameter / 2)
        scene = build_scene(cfg)
        assert np.allclose(scene.parts["drum"].motion.angular_velocity, w)
    assert (vane_hand("ejection"), vane_hand("pushing")) == ("left", "right")
    with pytest.raises(ValueError, match="loading_mode"):
        rotation_sign("upcut")


@pytest.mark.parametrize("overrides", [{}, {"drum.n_vanes": 2, "drum.helical_angle": 30.0},
                                       {"drum.n_vanes": 4, "drum.helical_angle": 8.0, "drum.barrel_ratio": 0.8}])
@pytest.mark.parametrize("mode", MODES)
def test_vanes_convey_towards_the_conveyor_kinematically(overrides, mode):
    """On each vane face the rotation drives into the coal (outward normal n with v·n > 0,
    v = ω × r the surface velocity), n — the direction it pushes a particle — points to −y;
    on the trailing face (v·n < 0) n points to +y. So (v·n)·n_y < 0 on every vane face."""
    cfg = resolve("paper", overrides, loading_mode=mode)
    dm = drum_mesh(cfg)
    w = angular_velocity(cfg)
    p = dm.vertices[dm.triangles[dm.helicoid]]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    r = p.mean(axis=1) - np.asarray(cfg.drum_center)
    v = np.cross(w, r) + np.array([cfg.haulage_velocity, 0.0, 0.0])  # haulage is along x: no y part
    vn = np.einsum("ij,ij->i", v, n)
    leading = vn > 0
    assert 0.3 < leading.mean() < 0.7  # half the helicoid faces lead
    assert np.all(n[leading, 1] < 0) and np.all(n[~leading, 1] > 0)
    assert np.all(vn * n[:, 1] < 0)
    # the push on a particle at the leading face has a −y component of the order of Ω·S/(2π)·cos²β
    push_y = vn[leading] * n[leading, 1]
    assert np.median(-push_y) > 0.2 * cfg.drum.omega * cfg.drum.lead / (2 * math.pi)
    # the opposite hand would convey away from the conveyor
    assert hand_sign(vane_hand(mode)) == rotation_sign(mode)


@pytest.fixture(scope="module")
def one_thread():
    n = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(n)


@pytest.mark.parametrize("mode", MODES)
def test_a_sphere_on_the_barrel_ahead_of_a_vane_is_conveyed_towards_the_conveyor(mode, one_thread):
    """DEM: one coal sphere resting on top of the barrel just ahead of a vane's leading face,
    the whole smoke scene turning and hauling: within 0.15 s it moves towards −y."""
    cfg = resolve("smoke", loading_mode=mode)
    scene = build_scene(cfg)
    sim = Simulation(seed=0)
    sim.add_material(Material("coal", density=1280.0, youngs_modulus=5e7, poisson_ratio=0.28))
    add_scene_to_simulation(sim, scene)
    d = cfg.drum
    r0, Rg, S, Z = 0.01, 0.5 * d.barrel_diameter, d.lead, d.n_vanes
    rm = Rg + r0 + 0.001
    s, chi = rotation_sign(mode), hand_sign(vane_hand(mode))
    half = d.vane_thickness * math.hypot(2 * math.pi * rm, S) / (2 * S * rm)  # vane half-width, rad
    ahead = s * (half + (r0 + 0.002) / math.sin(math.atan(S / (2 * math.pi * rm))) / rm)
    # the vane centre line ψ = χ·2πy/S + 2πk/Z; put the sphere at the top (ψ = 0) ahead of it
    ys = [(-ahead - 2 * math.pi * k / Z) * S / (2 * math.pi * chi) for k in range(-6, 7)]
    y0 = min(ys, key=lambda y: abs(y - 0.6 * d.width))
    pos = np.asarray(cfg.drum_center) + rm * radial(0.0)
    pos[1] = y0
    sim.add_spheres(pos[None], r0)
    sim.run(duration=0.15)
    end = sim.positions[0]
    assert end[1] < y0 - 0.01, (y0, end)
    assert sim.velocities[0, 1] < 0
    assert _radius(cfg, end[None])[0] < 0.5 * d.vane_diameter  # still in the blade envelope


# --------------------------------------------------------------------------- scene


def test_scene_writes_stl_png_and_json(tmp_path):
    cfg = resolve("smoke", ["drum.barrel_ratio=0.6"], loading_mode="pushing")
    scene = build_scene(cfg)
    files = write_scene(scene, tmp_path / "scene")
    assert set(scene.parts) == {"drum", "ranging_arm", "conveyor", "floor", "coal_wall"}
    for name, part in scene.parts.items():
        v, t = read_stl(files[name])
        assert t.shape[0] == part.n_triangles
        assert np.allclose(v.min(axis=0), part.bounds[0], atol=1e-6)
        assert np.allclose(v.max(axis=0), part.bounds[1], atol=1e-6)
    assert files["scene.png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = json.loads(files["scene.json"].read_text())
    assert ShearerConfig.from_dict(doc["config"]) == cfg
    assert doc["derived"]["vane_hand"] == "right" and doc["derived"]["rotation_sign"] == 1
    assert doc["derived"]["parts"]["drum"]["triangles"] == scene.parts["drum"].n_triangles


def test_static_parts_are_where_design_puts_them():
    cfg = resolve("paper")
    scene = build_scene(cfg)
    c = cfg.conveyor
    lo, hi = scene.parts["conveyor"].bounds
    assert hi[1] == pytest.approx(-c.gap) and lo[1] == pytest.approx(-c.gap - c.width)
    assert hi[2] == pytest.approx(c.far_sidewall_height) and lo[2] == 0.0
    lo, hi = scene.parts["ranging_arm"].bounds
    assert hi[1] < 0.0 and lo[2] > c.sidewall_height  # beside the drum, over the conveyor's near sidewall
    lo, hi = scene.parts["floor"].bounds
    assert lo[2] == hi[2] == 0.0
    wl, wh = scene.parts["coal_wall"].bounds
    assert np.allclose(wh - wl, [2.5, 0.9, 1.05])
    assert wl[0] == pytest.approx(0.0)  # fully engaged: the wall starts at the drum axis (a cut under way)
    tangent = resolve("paper", {"drum.start_engagement": 0.0})
    assert tangent.coal_wall_bounds[0][0] == pytest.approx(cfg.cutting_radius)  # sump-in: the circle touches it
    for name in ("conveyor", "floor"):
        assert scene.parts[name].motion.is_static
    assert np.array_equal(scene.parts["ranging_arm"].motion.velocity, scene.parts["drum"].motion.velocity)
    assert not any(scene.parts["ranging_arm"].motion.angular_velocity)


def test_add_scene_to_simulation_adds_the_walls_with_their_motion():
    from dem.walls import Mesh, Plane

    cfg = resolve("smoke", loading_mode="ejection")
    scene = build_scene(cfg)
    sim = Simulation()
    ids = add_scene_to_simulation(sim, scene)
    assert list(ids) == ["drum", "ranging_arm", "conveyor", "floor"]
    meshes = [w for w in sim.walls if isinstance(w, Mesh)]
    assert len(meshes) == 4
    drum = sim.walls[ids["drum"]]
    assert np.allclose(drum.motion.angular_velocity, angular_velocity(cfg))
    assert np.allclose(drum.motion.velocity, [1.65 / 60, 0, 0])
    assert np.allclose(drum.motion.center, cfg.drum_center)
    sim2 = Simulation()
    add_scene_to_simulation(sim2, scene, floor="plane")
    assert sum(isinstance(w, Mesh) for w in sim2.walls) == 3 and sum(isinstance(w, Plane) for w in sim2.walls) == 1


def test_cli_scene(tmp_path, capsys):
    from studies.cli import main

    out = tmp_path / "s"
    rc = main(["dem", "scene", "--preset", "smoke", "--out", str(out), "--mode", "pushing",
               "--set", "drum.barrel_ratio=0.6", "--set", "drum.helical_angle=20", "--no-png"])
    assert rc == 0
    text = capsys.readouterr().out
    for name in ("drum", "ranging_arm", "conveyor", "floor", "coal_wall"):
        assert (out / f"{name}.stl").exists() and name in text
    assert "triangles" in text and "bbox" in text
    cfg = ShearerConfig.from_dict(json.loads((out / "scene.json").read_text())["config"])
    assert cfg.drum.helical_angle == 20 and cfg.loading_mode == "pushing"
    assert main(["dem", "scene", "--preset", "smoke", "--out", str(out), "--set", "drum.n_vanes=7"]) == 2
    assert "drum.n_vanes" in capsys.readouterr().err


@pytest.mark.parametrize("seed", [-1, 2.5, "x", True, float("nan"), 2**63])
def test_a_bad_seed_is_named_before_any_work(seed):
    """Issue 17: seed = -1 used to fail deep inside numpy's generator without naming it."""
    from dem.shearer.run import scenario_config

    with pytest.raises(ConfigError, match=r"seed must be a whole number in \[0, "):
        scenario_config({"preset": "smoke", "seed": seed})


def test_a_whole_seed_is_accepted_in_any_numeric_form():
    from dem.shearer.run import scenario_config

    for seed in (0, 7, 7.0, "7", np.int64(7)):
        assert scenario_config({"preset": "smoke", "seed": seed})[1] == (0 if seed == 0 else 7)


# --------------------------------------------------------------------------- cowl


def test_the_cowl_wraps_the_back_of_the_drum_clear_of_the_picks_and_the_floor():
    """A closed plate on the cylinder ``clearance`` outside the pick circle, behind the axis,
    over the drum width, from ``floor_gap`` above the floor to ``top_angle`` above the axis."""
    cfg = resolve("paper", {"cowl.enabled": True})
    c, (xc, _, zc) = cfg.cowl, cfg.drum_center
    v, t = cowl_mesh(cfg)
    topo = MeshTopology(v, t)
    assert topo.is_closed
    r_in, r_out = cfg.cutting_radius + c.clearance, cfg.cutting_radius + c.clearance + c.thickness
    r = np.hypot(v[:, 0] - xc, v[:, 2] - zc)
    assert np.allclose(np.sort(np.unique(np.round(r, 12))), [r_in, r_out])
    lo, hi = cfg.cowl_edges
    n = (t.shape[0] - 4) // 8  # angular segments: 4 faces of 2 triangles each, and 2 end caps of 2
    # the volume of the polygonal annular sector (outward normals: positive)
    assert topo.signed_volume() == pytest.approx(0.5 * n * (r_out ** 2 - r_in ** 2) * math.sin((hi - lo) / n)
                                                 * cfg.drum.width, rel=1e-9)
    assert v[:, 2].min() == pytest.approx(c.floor_gap)  # the outer lower corner, just clear of the floor
    assert v[:, 2].max() == pytest.approx(zc + r_out * math.sin(math.radians(c.top_angle)))
    assert v[:, 0].max() < xc  # all behind the axis: nothing in the uncut coal
    assert (v[:, 1].min(), v[:, 1].max()) == (0.0, cfg.drum.width)


def test_the_cowl_is_a_part_only_when_enabled_and_newer_keys_leave_earlier_run_keys_alone():
    plain = resolve("smoke", loading_mode="pushing")
    cowl = plain.replace({"cowl.enabled": True})
    assert "cowl" not in build_scene(plain).parts
    part = build_scene(cowl).parts["cowl"]
    assert part.motion == build_scene(cowl).parts["ranging_arm"].motion  # carried by the arm
    # a disabled cowl is not in the config's dict (the run cache key): runs cached before it stay valid
    assert "cowl" not in plain.to_dict() and cowl.to_dict()["cowl"]["enabled"] is True
    assert ShearerConfig.from_dict(cowl.to_dict()) == cowl
    assert ShearerConfig.from_dict(plain.to_dict()) == plain
    # so is a key added after 0.5.0 at its default
    assert "crush_limit" not in plain.to_dict()["run"]
    assert plain.replace({"run.crush_limit": 0.05}).to_dict()["run"]["crush_limit"] == 0.05
    with pytest.raises(ConfigError, match="cowl.top_angle"):
        resolve("paper", {"cowl.enabled": True, "cowl.top_angle": -60.0, "cowl.floor_gap": 0.5})
