"""Chung & Ooi (2011) benchmark tests of the DEM engine — all eight — plus energy conservation.

Y. C. Chung and J. Y. Ooi, Granular Matter 13 (2011) 643–656; parameters as in
``shared/references/chung_ooi_2011.md`` (Yade's and Kratos' ports). Each impact is a
fresh ``Simulation`` stepped one step at a time through the public API; set-ups, the
measurements and the analytic references are in ``chung_ooi_helpers.py``.

References used:

* Hertz (tests 1, 2): force–overlap law, peak overlap/force and contact time.
* The damped-Hertz law *with the no-attraction clamp* (test 3): the 1-DOF ODE solved
  with scipy's ``solve_ivp`` (``restitution_ode``).
* Rigid-body impulse limits (tests 4–8): in gross sliding Δv_t = −μ(1+e)v_n and
  Δω = (5/2)μ(1+e)v_n/R, with e the realised normal restitution measured in the same run
  (the clamp makes it differ from the input at low e, see test 3).
* Outside gross sliding the rebound depends on the tangential compliance, for which
  there is no closed form; there the engine is compared with ``reference_impact``, an
  independent two-degree-of-freedom solution of the docs/design.md §3.2 law (normal overlap +
  contact-point slip, Mindlin spring, damping, Coulomb cap) at a ~40× finer step, and
  with bounds that hold for any friction law (Coulomb: |J_t| ≤ μ J_n; angular momentum
  about the contact point) and the known trends.

Notes on the set-ups (also in the helpers): the "rigid plane" is a plane 1000× stiffer
than the sphere (as in Yade's scripts). Test 5 uses e = 1 (as the PySPH port), tests
6–8 e = 0.5 (as Kratos). In test 7 both spheres spin with the same angular velocity
vector, so that their surfaces slide past each other at 2ωR (with opposite vectors, as
some ports write it, the surfaces co-move and nothing tangential happens).
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest

import chung_ooi_helpers as H

M = H.MATERIALS

# Time steps. Curves and peaks (tests 1, 2) at 2 % of the Rayleigh time: ~140–340 steps
# per contact. Restitution and oblique impacts at 5 %: ~75–125 steps per contact; the
# default 20 % (15–35 steps) is used by the energy test.
DT_CURVE = 0.02
DT_IMPACT = 0.05
DT_DEFAULT = 0.2


# =========================================================================== tests 1 and 2
# e = 1 and μ = 0: the contact force is the Hertz spring alone.
CURVE_REL_TOL = 1e-9  # force vs 4/3 E*√R* δ^1.5 at the same step, relative to F_max: round-off only
PEAK_REL_TOL = 1e-3   # peak overlap and force: the sampled peak at ≥ 140 steps/contact misses the
#                       true one by ≤ (π/140)²/2 ≈ 2.5e-4; integration error is of the same order
TC_STEPS_TOL = 1.5    # contact time = steps in contact × dt: the contact opens and closes inside a step
TC_REL_TOL = 1e-3     # ... plus the 2.868 prefactor (exact 2.9432·(15/16)^0.4 = 2.8682)


def _check_hertz_impact(s: H.Setup, r: H.Record, v_rel: float):
    ovl, fn = r.arrays()
    t_c, d_max, f_max = H.hertz_anchors(s.e_star, s.r_eff, s.m_eff, v_rel)
    assert r.steps_in_contact >= 100, "the curve needs a fine step: use a smaller dt_fraction"
    # the force–overlap curve, sampled at every step, loading and unloading
    assert np.all(ovl > 0)
    curve_err = np.max(np.abs(fn - H.hertz_force(s.e_star, s.r_eff, ovl))) / f_max
    assert curve_err <= CURVE_REL_TOL, f"Hertz curve off by {curve_err:.2e} of F_max"
    peak = int(np.argmax(ovl))
    assert 0 < peak < ovl.size - 1, "the curve has both a loading and an unloading branch"
    assert abs(ovl.max() / d_max - 1) <= PEAK_REL_TOL, (ovl.max(), d_max)
    assert abs(fn.max() / f_max - 1) <= PEAK_REL_TOL, (fn.max(), f_max)
    assert abs(r.contact_time - t_c) <= TC_STEPS_TOL * r.dt + TC_REL_TOL * t_c, (r.contact_time, t_c, r.dt)
    return r


@pytest.mark.parametrize("name", ["glass", "limestone"])
def test1_two_identical_spheres_head_on(name):
    """Test 1: R = 10 mm, ±10 m/s, e = 1: Hertz curve, peak force and overlap, contact time."""
    v = 10.0
    s = H.two_spheres(M[name], 1.0, 0.0, 0.01, 0.01, (v, 0.0, 0.0), (-v, 0.0, 0.0), dt_fraction=DT_CURVE)
    _check_hertz_impact(s, H.run_impact(s), 2.0 * v)


@functools.lru_cache(maxsize=None)
def _t2(name: str):
    s = H.sphere_plane(M[name], 1.0, 0.0, 0.1, 0.2, dt_fraction=DT_CURVE)
    return s, H.run_impact(s)


@pytest.mark.parametrize("name", ["al_alloy_t2", "mg_alloy"])
def test2_sphere_onto_rigid_plane(name):
    """Test 2: R = 0.1 m, 0.2 m/s, μ = 0: Hertz curve, peak force and overlap, contact time."""
    s, r = _t2(name)
    _check_hertz_impact(s, r, 0.2)


@pytest.mark.parametrize("name", ["al_alloy_t2", "mg_alloy"])
def test2_wall_contacts_reports_the_contact(name):
    """``sim.wall_contacts()`` counts the plane contact at every step the sphere overlaps it
    (an experimenter's contact time from the public count equals the geometric one)."""
    _, r = _t2(name)
    counts = np.asarray(r.wall_contact_counts)
    geometric = np.zeros(counts.size, bool)
    geometric[r.first_step - 1:r.last_step] = True
    assert np.all(counts[geometric] == 1) and np.all(counts[~geometric] == 0), (
        f"sim.wall_contacts() reported {np.unique(counts[geometric]).tolist()} during the "
        f"{r.steps_in_contact} steps in which the sphere overlapped the plane")


# =========================================================================== test 3
E_IN = [0.1, 0.3, 0.5, 0.7, 0.9, 1.0]
ODE_ABS_TOL = 0.002  # DEM vs ODE at dt_fraction 0.05: the dashpot sees the half-step velocity, an
#                      O(dt) error; measured ≤ 8e-4 at 0.05 (≤ 6e-3 at 0.2)
ANCHOR_ABS_TOL = 0.01  # docs/design.md §3.2 quotes the realised e to two digits
EXACT_ABS_TOL = 0.005  # "exact above e ≈ 0.9": the ODE gives 0.9020 for 0.9


@functools.lru_cache(maxsize=None)
def _restitution_run(name: str, e_in: float):
    s = H.sphere_plane(M[name], e_in, 0.0, 0.0025, 3.9, dt_fraction=DT_IMPACT)
    r = H.run_impact(s)
    return r, r.v1[0, 2] / 3.9


@functools.lru_cache(maxsize=None)
def _restitution_ode(e_in: float):
    return H.restitution_ode(e_in)


@pytest.mark.parametrize("e_in", E_IN)
@pytest.mark.parametrize("name", ["al_oxide", "cast_iron"])
def test3_restitution_out_vs_in(name, e_in):
    """Test 3: R = 2.5 mm, 3.9 m/s onto the plane: realised e vs the clamped damped-Hertz ODE."""
    r, e_dem = _restitution_run(name, e_in)
    e_ode = _restitution_ode(e_in)
    assert abs(e_dem - e_ode) <= ODE_ABS_TOL, (e_dem, e_ode)
    # no attraction: the normal force never pulls
    assert min(r.normal_force) >= 0.0
    assert r.v1[0, 2] > 0 and abs(r.v1[0, 0]) < 1e-12 and abs(r.w1[0, 1]) < 1e-9


@pytest.mark.parametrize("e_in, expected", [(0.1, 0.25), (0.3, 0.40), (0.5, 0.55), (0.9, 0.90), (1.0, 1.0)])
def test3_restitution_anchors(e_in, expected):
    """The no-attraction effect as docs/design.md §3.2 states it: above the input at low e, exact above 0.9."""
    e_ode = _restitution_ode(e_in)
    for name in ("al_oxide", "cast_iron"):
        _, e_dem = _restitution_run(name, e_in)
        for e_out in (e_ode, e_dem):
            if e_in >= 0.9:
                assert abs(e_out - e_in) <= EXACT_ABS_TOL, (name, e_in, e_out)
            else:
                assert e_out > e_in + 0.02, (name, e_in, e_out)
                assert abs(e_out - expected) <= ANCHOR_ABS_TOL, (name, e_in, e_out)


# =========================================================================== tests 4–6: sphere onto plane
SLIDE_REL_TOL = 2e-3   # Δv_t in gross sliding is μ × the normal impulse exactly; the rest is the
#                        time discretisation of Σ Fn dt vs m(1+e)v_n (measured ≤ 1e-4)
COULOMB_REL_TOL = 2e-3  # |J_t| ≤ μ J_n, same discretisation
ANGMOM_ABS_TOL = 1e-3   # the torque lever is R − δ, not R: −(2/5)RΔω/Δv_t ∈ [1 − δmax/R, 1]
REF_ABS_TOL = 0.04      # engine vs reference_impact, on velocities normalised by the incoming
#                         tangential scale. Stick–slip switching converges at first order: at
#                         5° incidence (stuck almost throughout) the engine at dt_fraction 0.05
#                         differs by 0.011 (v_t) and 0.026 (ωR); elsewhere ≤ 0.005


BETA_ABS_TOL = 0.005    # slip ratio u'/u0 in gross sliding vs 1 − χ (rigid body; measured ≤ 5e-4)
TREND_MARGIN = 0.05     # trend checks compare values that differ by ≥ 0.1 in this law


@functools.lru_cache(maxsize=None)
def _plane(name: str, e: float, mu: float, radius: float, v_n: float, v_t: float, omega_y: float) -> dict:
    """One sphere–plane impact, measured, with the reference solution of the same law."""
    s = H.sphere_plane(M[name], e, mu, radius, v_n, v_t=v_t, omega_y=omega_y, dt_fraction=DT_IMPACT)
    r = H.run_impact(s)
    m = s.masses[0]
    inertia = 0.4 * m * radius**2
    u0 = v_t - omega_y * radius
    _, j, ja, _, e_ref = H.reference_impact(H.Body(m, radius), H.Body(math.inf, 0.0), s.e_star, s.g_star,
                                           e, mu, v_n, u0)
    vt1, wy1, vn1 = r.v1[0, 0], r.w1[0, 1], r.v1[0, 2]
    return dict(
        v_n=v_n, v_t=v_t, omega_y=omega_y, R=radius, mu=mu, u0=u0,
        e=vn1 / v_n,                       # realised normal restitution
        vt1=vt1, wy1=wy1, vn1=vn1, u1=vt1 - wy1 * radius,
        d_over_R=max(r.overlap) / radius,
        ref_vt1=v_t + j / m, ref_wy1=omega_y - ja / inertia, ref_e=e_ref,
        side=(abs(r.v1[0, 1]), abs(r.w1[0, 0]), abs(r.w1[0, 2])),
    )


def _check_plane_bounds(c: dict):
    """Bounds for any impact on the plane: Coulomb, angular momentum about the contact point."""
    jn = 1.0 + c["e"]                     # normal impulse / (m v_n)
    dvt = c["vt1"] - c["v_t"]
    dwr = (c["wy1"] - c["omega_y"]) * c["R"]
    assert abs(dvt) <= c["mu"] * jn * c["v_n"] * (1 + COULOMB_REL_TOL), ("Coulomb", dvt)
    assert abs(dwr) <= 2.5 * c["mu"] * jn * c["v_n"] * (1 + COULOMB_REL_TOL), ("Coulomb", dwr)
    # friction opposes the slip: Δv_t against u0, and the spin change reduces the slip
    assert dvt * c["u0"] < 0 and dwr * c["u0"] > 0, (dvt, dwr, c["u0"])
    ratio = -0.4 * dwr / dvt               # = mean lever / R, weighted by the tangential impulse
    assert 1 - c["d_over_R"] - ANGMOM_ABS_TOL <= ratio <= 1 + ANGMOM_ABS_TOL, ("angular momentum", ratio)
    assert max(c["side"]) < 1e-12, "out-of-plane motion appeared"


def _check_gross_sliding(c: dict):
    """Rigid-body gross sliding: |Δv_t| = μ(1+e)v_n, |Δω|R = (5/2)μ(1+e)v_n (lever R − δ ≤ R)."""
    lim = c["mu"] * (1 + c["e"]) * c["v_n"]
    dvt = c["vt1"] - c["v_t"]
    dwr = (c["wy1"] - c["omega_y"]) * c["R"]
    sign = math.copysign(1.0, c["u0"])
    assert abs(-sign * dvt / lim - 1) <= SLIDE_REL_TOL, ("Δv_t / μ(1+e)v_n", -sign * dvt / lim)
    spin = sign * dwr / (2.5 * lim)
    assert 1 - c["d_over_R"] - SLIDE_REL_TOL <= spin <= 1 + SLIDE_REL_TOL, ("ΔωR / (5/2)μ(1+e)v_n", spin)


def _check_reference(c: dict, scale: float):
    """Engine vs the reference solution, velocities divided by ``scale``."""
    assert abs(c["e"] - c["ref_e"]) <= ODE_ABS_TOL, ("e_n", c["e"], c["ref_e"])
    dv = (c["vt1"] - c["ref_vt1"]) / scale
    dw = (c["wy1"] - c["ref_wy1"]) * c["R"] / scale
    assert abs(dv) <= REF_ABS_TOL and abs(dw) <= REF_ABS_TOL, (
        f"v_t' {c['vt1']:.5g} (reference {c['ref_vt1']:.5g}), ωR' {c['wy1'] * c['R']:.5g} "
        f"(reference {c['ref_wy1'] * c['R']:.5g}), scale {scale:.3g} m/s")


# --------------------------------------------------------------------------- test 4
T4_SPEED, T4_MU, T4_E, T4_R = 3.9, 0.092, 0.98, 0.0025
T4_ANGLES = [5, 15, 25, 45, 60, 80]
T4_THRESHOLD = math.degrees(math.atan(3.5 * T4_MU * (1 + T4_E)))  # 32.5°: gross sliding above
T4_MATERIALS = ["al_oxide", "al_alloy"]


def _t4(name: str, angle: float) -> dict:
    a = math.radians(angle)
    return _plane(name, T4_E, T4_MU, T4_R, T4_SPEED * math.cos(a), T4_SPEED * math.sin(a), 0.0)


@pytest.mark.parametrize("angle", T4_ANGLES)
@pytest.mark.parametrize("name", T4_MATERIALS)
def test4_oblique_impact_constant_speed(name, angle):
    """Test 4: 3.9 m/s at 5°–85°, μ = 0.092, e = 0.98: rebound tangential velocity and spin."""
    c = _t4(name, angle)
    _check_plane_bounds(c)
    _check_reference(c, c["v_t"])
    if angle > T4_THRESHOLD + 10:
        _check_gross_sliding(c)


@pytest.mark.parametrize("name", T4_MATERIALS)
def test4_trend_with_incidence(name):
    """The known shape (Kharaz et al. 2001, Chung & Ooi Figs.): e_t = v_t'/v_t dips in the
    transition and rises towards 1 at grazing incidence; the spin grows with incidence up to
    the transition and then falls with v_n = V cos θ, as (5/2)μ(1+e)V cos θ / R."""
    cs = {a: _t4(name, a) for a in T4_ANGLES}
    et = {a: c["vt1"] / c["v_t"] for a, c in cs.items()}
    wr = {a: c["wy1"] * T4_R for a, c in cs.items()}
    low = min(et, key=et.get)
    assert low in (15, 25), et
    assert et[5] > et[low] + TREND_MARGIN, et
    sliding = [a for a in T4_ANGLES if a > T4_THRESHOLD]
    assert all(et[a] < et[b] for a, b in zip(sliding, sliding[1:])), et
    assert wr[5] < wr[15] < wr[25], wr
    assert max(wr, key=wr.get) in (25, 45), wr
    assert all(wr[a] > wr[b] for a, b in zip(sliding, sliding[1:])), wr


# --------------------------------------------------------------------------- test 5
T5_VN, T5_MU, T5_E, T5_R = 5.0, 0.3, 1.0, 0.01
T5_PSI = [1.0, 3.0, 5.0, 10.0, 14.0]  # incident Ψ = v_t / (μ v_n); gross sliding above 3.5(1+e) = 7
T5_MATERIALS = ["co_steel", "polyethylene"]


def _t5(name: str, psi: float) -> dict:
    return _plane(name, T5_E, T5_MU, T5_R, T5_VN, psi * T5_MU * T5_VN, 0.0)


@pytest.mark.parametrize("psi", T5_PSI)
@pytest.mark.parametrize("name", T5_MATERIALS)
def test5_constant_normal_varying_tangential(name, psi):
    """Test 5: v_n = 5 m/s, μ = 0.3, e = 1: normalised tangential and angular rebound velocities."""
    c = _t5(name, psi)
    _check_plane_bounds(c)
    _check_reference(c, c["u0"])
    psi_out = c["u1"] / (T5_MU * c["vn1"])          # recoil Ψ' = v_s' / (μ v_n')
    spin_out = c["wy1"] * T5_R / (T5_MU * T5_VN)   # R ω' / (μ v_n)
    assert psi_out >= (psi - 3.5 * (1 + c["e"])) / c["e"] - 0.01  # Coulomb
    assert spin_out <= 2.5 * (1 + c["e"]) * (1 + COULOMB_REL_TOL)
    if psi > 3.5 * (1 + c["e"]) + 2:
        _check_gross_sliding(c)
    if psi in (3.0, 5.0):
        # Maw et al. (1976), Chung & Ooi Fig. 11: below the sliding limit the contact point
        # rebounds reversed (Ψ' < 0)
        assert psi_out < -TREND_MARGIN, psi_out


# --------------------------------------------------------------------------- test 6
T6_VN, T6_MU, T6_E, T6_R = 0.2, 0.4, 0.5, 0.1
T6_CHI = [0.3, 0.6, 0.9, 1.5, 3.0]  # χ = 3.5μ(1+e)v_n / v_s (realised e ≈ 0.55); sliding below 1
T6_MATERIALS = ["al_alloy", "nylon"]
T6_E_NOMINAL = 0.55  # the realised restitution for e_in = 0.5 (test 3), used only to place the runs


def _t6(name: str, chi: float) -> dict:
    v_s = 3.5 * T6_MU * (1 + T6_E_NOMINAL) * T6_VN / chi   # initial surface (slip) speed
    return _plane(name, T6_E, T6_MU, T6_R, T6_VN, 0.0, -v_s / T6_R)


@pytest.mark.parametrize("chi", T6_CHI)
@pytest.mark.parametrize("name", T6_MATERIALS)
def test6_normal_impact_with_spin(name, chi):
    """Test 6: v_n = 0.2 m/s with spin only, μ = 0.4, e = 0.5: recoil angle vs 3.5μ(1+e)v_n/v_s."""
    c = _t6(name, chi)
    v_s = c["u0"]
    chi_r = 3.5 * T6_MU * (1 + c["e"]) * T6_VN / v_s       # with the realised e
    beta = -c["u1"] / v_s                                  # Kratos' β: −v_s'/v_s
    tan_recoil = c["u1"] / c["vn1"]                        # contact-patch recoil angle
    _check_plane_bounds(c)
    _check_reference(c, v_s)
    if chi_r < 1:
        _check_gross_sliding(c)
        assert abs(beta - (chi_r - 1)) <= BETA_ABS_TOL, (beta, chi_r - 1)
        expected = (v_s / T6_VN - 3.5 * T6_MU * (1 + c["e"])) / c["e"]
        # the β tolerance carried over: δ(tan) = δβ v_s / (e v_n)
        assert abs(tan_recoil - expected) <= BETA_ABS_TOL * v_s / (c["e"] * T6_VN), (tan_recoil, expected)
        # the centre recoils at tan⁻¹(μ(1+e)/e) whatever the spin
        centre = -c["vt1"] / c["vn1"]
        assert abs(centre / (T6_MU * (1 + c["e"]) / c["e"]) - 1) <= SLIDE_REL_TOL, centre
    elif chi_r < 2:
        assert beta > TREND_MARGIN, ("no reversal just past the sliding limit", beta)


# =========================================================================== tests 7, 8: two spheres
MOMENTUM_REL_TOL = 1e-11  # pair forces are equal and opposite and the torques use levers that
#                           add up to the centre distance: conservation holds to round-off


@functools.lru_cache(maxsize=None)
def _pair(name: str, e: float, mu: float, r0: float, r1: float, v0x: float, v1x: float,
          w0y: float, w1y: float) -> dict:
    s = H.two_spheres(M[name], e, mu, r0, r1, (v0x, 0.0, 0.0), (v1x, 0.0, 0.0), (0.0, w0y, 0.0),
                      (0.0, w1y, 0.0), dt_fraction=DT_IMPACT)
    r = H.run_impact(s)
    m0, m1 = s.masses
    i0, i1 = 0.4 * m0 * r0**2, 0.4 * m1 * r1**2
    v_n = v0x - v1x
    u0 = -(w0y * r0 + w1y * r1)
    _, j, ja, jb, e_ref = H.reference_impact(H.Body(m0, r0), H.Body(m1, r1), s.e_star, s.g_star, e, mu,
                                             v_n, u0)
    masses = np.array([m0, m1])
    inertia = np.array([i0, i1])

    def momenta(pos, v, w):
        p = (masses[:, None] * v).sum(axis=0)
        ang = np.cross(pos, masses[:, None] * v).sum(axis=0) + (inertia[:, None] * w).sum(axis=0)
        return p, ang

    p0, l0 = momenta(r.pos0, r.v0, r.w0)
    p1, l1 = momenta(r.pos1, r.v1, r.w1)
    v, w = r.v1, r.w1
    return dict(
        m0=m0, m1=m1, r0=r0, r1=r1, mu=mu, v_n=v_n, u0=u0, w0y=w0y, w1y=w1y,
        e=(v[1, 0] - v[0, 0]) / v_n,
        v=v, w=w, u1=v[0, 2] - w[0, 1] * r0 - v[1, 2] - w[1, 1] * r1,
        d_over_R=max(r.overlap) / min(r0, r1),
        ref=dict(v0z=j / m0, v1z=-j / m1, w0y=w0y - ja / i0, w1y=w1y - jb / i1, e=e_ref),
        dp=np.abs(p1 - p0).max() / (m0 * abs(v_n)),
        dl=np.abs(l1 - l0).max() / (m0 * abs(v_n) * r0 + i0 * abs(w0y) + i1 * abs(w1y)),
        side=np.abs(np.r_[v[:, 1], w[:, 0], w[:, 2]]).max(),
    )


def _check_pair_common(c: dict):
    assert c["dp"] <= MOMENTUM_REL_TOL, ("linear momentum", c["dp"])
    assert c["dl"] <= MOMENTUM_REL_TOL, ("angular momentum", c["dl"])
    assert c["side"] < 1e-12
    assert abs(c["e"] - c["ref"]["e"]) <= ODE_ABS_TOL
    # Coulomb: tangential impulse ≤ μ × normal impulse m*(1+e)v_n
    m_eff = c["m0"] * c["m1"] / (c["m0"] + c["m1"])
    jt = c["m0"] * c["v"][0, 2]
    assert abs(jt) <= c["mu"] * m_eff * (1 + c["e"]) * abs(c["v_n"]) * (1 + COULOMB_REL_TOL)
    # against the reference, normalised by the initial slip
    scale = abs(c["u0"])
    ref = c["ref"]
    errs = [(c["v"][0, 2] - ref["v0z"]) / scale, (c["v"][1, 2] - ref["v1z"]) / scale,
            (c["w"][0, 1] - ref["w0y"]) * c["r0"] / scale, (c["w"][1, 1] - ref["w1y"]) * c["r1"] / scale]
    assert max(abs(x) for x in errs) <= REF_ABS_TOL, (errs, ref, c["v"][:, 2], c["w"][:, 1])


def _check_pair_sliding(c: dict):
    """Rigid-body gross sliding: J_t = μ m*(1+e)v_n against the slip."""
    m_eff = c["m0"] * c["m1"] / (c["m0"] + c["m1"])
    jt = -math.copysign(c["mu"] * m_eff * (1 + c["e"]) * abs(c["v_n"]), c["u0"])  # on sphere 0, along z
    v, w = c["v"], c["w"]
    assert abs(v[0, 2] * c["m0"] / jt - 1) <= SLIDE_REL_TOL, (v[0, 2], jt / c["m0"])
    assert abs(-v[1, 2] * c["m1"] / jt - 1) <= SLIDE_REL_TOL, (v[1, 2], -jt / c["m1"])
    # Δω = −lever J_t / I with lever R − δ/2
    for k, (r, m, w_in) in enumerate(((c["r0"], c["m0"], c["w0y"]), (c["r1"], c["m1"], c["w1y"]))):
        rigid = -2.5 * jt / (m * r)
        ratio = (w[k, 1] - w_in) / rigid
        assert 1 - c["d_over_R"] - SLIDE_REL_TOL <= ratio <= 1 + SLIDE_REL_TOL, (k, w[k, 1], w_in + rigid)


# --------------------------------------------------------------------------- test 7
T7_VN, T7_MU, T7_E, T7_R = 0.2, 0.4, 0.5, 0.1
T7_OMEGA = [1.0, 3.0, 10.0, 20.0]  # rad/s; gross sliding above 3.5μ(1+e)v_n/R ≈ 4.3 rad/s
T7_MATERIALS = ["al_alloy", "copper"]


@pytest.mark.parametrize("omega", T7_OMEGA)
@pytest.mark.parametrize("name", T7_MATERIALS)
def test7_two_identical_spheres_with_spin(name, omega):
    """Test 7: ±0.2 m/s, both spinning at ω about y, μ = 0.4, e = 0.5: tangential and angular
    velocities after impact."""
    c = _pair(name, T7_E, T7_MU, T7_R, T7_R, T7_VN, -T7_VN, omega, omega)
    _check_pair_common(c)
    v, w = c["v"], c["w"]
    # identical spheres: mirror images
    assert abs(v[0, 2] + v[1, 2]) <= 1e-12 * abs(v[0, 2]) + 1e-15 and abs(w[0, 1] - w[1, 1]) <= 1e-12 * omega
    chi = 3.5 * T7_MU * (1 + c["e"]) * c["v_n"] / abs(c["u0"])
    if chi < 0.8:
        _check_pair_sliding(c)
        assert abs(v[0, 2] / (T7_MU * (1 + c["e"]) * T7_VN) - 1) <= SLIDE_REL_TOL
    else:
        # sticking: the spin is not reversed and the tangential velocity stays under its limit
        assert 0 < w[0, 1] < omega and 0 < v[0, 2] < T7_MU * (1 + c["e"]) * T7_VN


# --------------------------------------------------------------------------- test 8
T8_VN, T8_MU, T8_E, T8_R = 0.2, 0.4, 0.5, 0.1
T8_CASES = [(ratio, chi) for ratio in (1.0, 5.0) for chi in (0.5, 2.0)]
T8_MATERIALS = ["al_alloy", "nylon"]


@pytest.mark.parametrize("ratio, chi", T8_CASES)
@pytest.mark.parametrize("name", T8_MATERIALS)
def test8_spheres_of_different_size(name, ratio, chi):
    """Test 8: a spinning sphere (R = 0.1 m, 0.2 m/s) onto a resting sphere of R or 5R, μ = 0.4,
    e = 0.5: recoil angle and rebound velocities; momentum conserved to round-off."""
    v_s = 3.5 * T8_MU * (1 + T6_E_NOMINAL) * T8_VN / chi
    c = _pair(name, T8_E, T8_MU, T8_R, ratio * T8_R, T8_VN, 0.0, -v_s / T8_R, 0.0)
    _check_pair_common(c)
    chi_r = 3.5 * T8_MU * (1 + c["e"]) * T8_VN / c["u0"]
    ratio_out = c["u1"] / c["u0"]
    tan_recoil = c["u1"] / (c["e"] * T8_VN)                  # slip after / normal separation speed
    # normal rebound of two free spheres
    m0, m1 = c["m0"], c["m1"]
    assert abs(c["v"][0, 0] - T8_VN * (m0 - c["e"] * m1) / (m0 + m1)) <= 1e-12 * T8_VN
    if chi_r < 1:
        _check_pair_sliding(c)
        assert abs(ratio_out - (1 - chi_r)) <= BETA_ABS_TOL, (ratio_out, 1 - chi_r)
        expected = (v_s / T8_VN - 3.5 * T8_MU * (1 + c["e"])) / c["e"]
        assert abs(tan_recoil - expected) <= BETA_ABS_TOL * v_s / (c["e"] * T8_VN), (tan_recoil, expected)
    else:
        assert ratio_out < -TREND_MARGIN, ("the contact point should rebound reversed", ratio_out)


# =========================================================================== energy
ENERGY_REL_TOL = 5e-3  # e = 1, μ = 0 at dt_fraction 0.2 (15–35 steps per contact): velocity
#                        Verlet's error over one contact comes from the steps in which the force
#                        switches on and off mid-step, ~(dt/t_c)² ≈ 4e-3 at worst; measured ≤ 1.8e-3


@pytest.mark.parametrize("case", ["glass-pair", "limestone-pair", "al_alloy_t2-plane", "mg_alloy-plane"])
def test_elastic_impact_conserves_kinetic_energy(case):
    name, kind = case.split("-")
    if kind == "pair":
        s = H.two_spheres(M[name], 1.0, 0.0, 0.01, 0.01, (10.0, 0.0, 0.0), (-10.0, 0.0, 0.0),
                          dt_fraction=DT_DEFAULT)
    else:
        s = H.sphere_plane(M[name], 1.0, 0.0, 0.1, 0.2, dt_fraction=DT_DEFAULT)
    r = H.run_impact(s)
    assert r.steps_in_contact >= 10
    assert abs(r.ke1 / r.ke0 - 1) <= ENERGY_REL_TOL, r.ke1 / r.ke0 - 1
