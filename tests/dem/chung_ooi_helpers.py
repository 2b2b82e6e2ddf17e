"""Set-ups, measurements and analytic references for the Chung & Ooi (2011) benchmarks.

Everything here drives the engine through its public API only (``Simulation``,
``Material``, ``Interaction``, ``dem.materials.effective_moduli``) and measures the way an
experimenter would: a time series recorded one step at a time, the state read back after
the bodies have separated.

Conventions of the set-ups below (all impacts with gravity 0, rolling resistance off):

* sphere–plane: the plane is z = 0 with normal +z; the sphere starts just touching it
  (centre at z = R) with velocity (v_t, 0, −v_n) and spin (0, ω_y, 0). Its contact
  point then slides at u = v_x − ω_y R along x.
* sphere–sphere: sphere 0 at x = −R0 and sphere 1 at x = +R1, just touching at the
  origin; the normal is x and the tangential direction z. With spins ω about y the
  contact-point velocity of 0 relative to 1 along z is u = v0z − v1z − (ω0y R0 + ω1y R1).

"Rigid plane": Chung & Ooi's plane is rigid. As in Yade's 2023 scripts of these tests,
the plane is given a material 1000× stiffer than the sphere with the same ν and density,
so E* and G* are those of the sphere on a rigid plane to 0.1 %. The analytic values are
always computed from ``effective_moduli`` of the very pair that was simulated.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from dem import Interaction, Material, Simulation
from dem.materials import effective_moduli

# Materials of the benchmarks (density kg/m³, E Pa, ν), as Yade's and Kratos' ports use them.
MATERIALS = {
    "glass": Material("glass", density=2800.0, youngs_modulus=4.8e10, poisson_ratio=0.20),
    "limestone": Material("limestone", density=2500.0, youngs_modulus=2.0e10, poisson_ratio=0.25),
    # test 2's Al alloy has ν = 0.30, ρ = 2699; tests 4, 6–8 use ν = 0.33, ρ = 2700
    "al_alloy_t2": Material("al_alloy_t2", density=2699.0, youngs_modulus=7.0e10, poisson_ratio=0.30),
    "mg_alloy": Material("mg_alloy", density=1800.0, youngs_modulus=4.0e10, poisson_ratio=0.35),
    "al_oxide": Material("al_oxide", density=4000.0, youngs_modulus=3.8e11, poisson_ratio=0.23),
    "cast_iron": Material("cast_iron", density=7000.0, youngs_modulus=1.0e11, poisson_ratio=0.25),
    "al_alloy": Material("al_alloy", density=2700.0, youngs_modulus=7.0e10, poisson_ratio=0.33),
    # named apart from the engine's built-in "steel" (206 GPa), which stays untouched
    "co_steel": Material("co_steel", density=7850.0, youngs_modulus=2.08e11, poisson_ratio=0.30),
    "polyethylene": Material("polyethylene", density=1400.0, youngs_modulus=1.0e9, poisson_ratio=0.40),
    "nylon": Material("nylon", density=1000.0, youngs_modulus=2.5e9, poisson_ratio=0.40),
    "copper": Material("copper", density=8900.0, youngs_modulus=1.2e11, poisson_ratio=0.35),
}

RIGID_FACTOR = 1000.0  # plane stiffness / sphere stiffness (Yade's choice for a rigid plane)


def rigid_wall(mat: Material) -> Material:
    """The near-rigid plane material for a sphere of ``mat``."""
    return Material(mat.name + "_wall", density=mat.density,
                    youngs_modulus=RIGID_FACTOR * mat.youngs_modulus, poisson_ratio=mat.poisson_ratio)


def sphere_mass(mat: Material, r: float) -> float:
    return mat.density * 4.0 / 3.0 * math.pi * r**3


def new_simulation(dt_fraction: float) -> Simulation:
    return Simulation(gravity=(0.0, 0.0, 0.0), dt_fraction=dt_fraction, rolling_model="none")


# --------------------------------------------------------------------------- set-ups
@dataclass
class Setup:
    sim: Simulation
    kind: str                      # "wall" or "pair"
    e_star: float
    g_star: float
    r_eff: float
    m_eff: float
    radii: tuple
    masses: tuple


def sphere_plane(mat: Material, restitution: float, friction: float, radius: float, v_n: float,
                 v_t: float = 0.0, omega_y: float = 0.0, dt_fraction: float = 0.2) -> Setup:
    """A sphere of ``mat`` just touching the near-rigid plane z = 0, moving at (v_t, 0, −v_n)."""
    sim = new_simulation(dt_fraction)
    wall = rigid_wall(mat)
    sim.add_material(mat)
    sim.add_material(wall)
    inter = Interaction(restitution=restitution, sliding_friction=friction, rolling_friction=0.0)
    sim.set_interaction(mat.name, mat.name, inter)  # the engine asks for it even for one sphere
    sim.set_interaction(mat.name, wall.name, inter)
    sim.add_plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), material=wall.name)
    sim.add_spheres([[0.0, 0.0, radius]], radius, material=mat.name,
                    velocities=[[v_t, 0.0, -v_n]], angular_velocities=[[0.0, omega_y, 0.0]])
    e_star, g_star = effective_moduli(mat, wall)
    m = sphere_mass(mat, radius)
    return Setup(sim, "wall", e_star, g_star, radius, m, (radius,), (m,))


def two_spheres(mat: Material, restitution: float, friction: float, r0: float, r1: float,
                v0, v1, w0=(0.0, 0.0, 0.0), w1=(0.0, 0.0, 0.0), dt_fraction: float = 0.2) -> Setup:
    """Spheres at x = −r0 and x = +r1 (just touching at the origin) with the given velocities/spins."""
    sim = new_simulation(dt_fraction)
    sim.add_material(mat)
    sim.set_interaction(mat.name, mat.name,
                        Interaction(restitution=restitution, sliding_friction=friction, rolling_friction=0.0))
    sim.add_spheres([[-r0, 0.0, 0.0], [r1, 0.0, 0.0]], np.array([r0, r1]), material=mat.name,
                    velocities=[list(v0), list(v1)], angular_velocities=[list(w0), list(w1)])
    e_star, g_star = effective_moduli(mat, mat)
    m0, m1 = sphere_mass(mat, r0), sphere_mass(mat, r1)
    return Setup(sim, "pair", e_star, g_star, r0 * r1 / (r0 + r1), m0 * m1 / (m0 + m1), (r0, r1), (m0, m1))


# --------------------------------------------------------------------------- measuring
@dataclass
class Record:
    """Time series of one impact (one row per step with a contact) and the state around it."""
    dt: float
    steps_in_contact: int = 0
    first_step: int = -1
    last_step: int = -1
    overlap: list = field(default_factory=list)      # m
    normal_force: list = field(default_factory=list)  # N, on the sphere (0), along the normal
    force: list = field(default_factory=list)         # N, total contact force on sphere 0
    v0: np.ndarray | None = None                      # velocities before (n,3)
    w0: np.ndarray | None = None
    v1: np.ndarray | None = None                      # velocities after
    w1: np.ndarray | None = None
    pos0: np.ndarray | None = None
    pos1: np.ndarray | None = None
    wall_contact_counts: list = field(default_factory=list)  # sim.wall_contacts()[0] at every step
    ke0: float = 0.0
    ke1: float = 0.0

    @property
    def contact_time(self) -> float:
        """Each step found in contact stands for dt of contact (s)."""
        return self.steps_in_contact * self.dt

    def arrays(self):
        return np.asarray(self.overlap), np.asarray(self.normal_force)


def run_impact(s: Setup, max_steps: int = 200_000) -> Record:
    """Step one at a time through the impact; stop a few steps after the bodies have separated."""
    sim = s.sim
    rec = Record(dt=sim.dt)
    rec.v0, rec.w0, rec.pos0 = sim.velocities, sim.angular_velocities, sim.positions
    rec.ke0 = sim.kinetic_energy
    radius0 = s.radii[0]
    step = 0
    after = 0
    while step < max_steps:
        sim.run(steps=1)
        step += 1
        if s.kind == "wall":
            # geometric contact (centre closer to the plane than R); the engine's own count
            # of wall contacts is kept apart in ``wall_contact_counts``
            ovl = radius0 - sim.positions[0, 2]
            touching = ovl > 0.0
            rec.wall_contact_counts.append(int(sim.wall_contacts()[0]))
            if touching:
                f = sim.forces[0]
                fn = f[2]
        else:
            c = sim.contacts()
            touching = c["i"].size > 0
            if touching:
                pos = sim.positions
                n = pos[c["i"][0]] - pos[c["j"][0]]
                n /= np.linalg.norm(n)
                f = c["force"][0] if c["i"][0] == 0 else -c["force"][0]
                ovl = float(c["overlap"][0])
                fn = float(abs(np.dot(f, n)))
        if touching:
            if rec.first_step < 0:
                rec.first_step = step
            if after:
                raise AssertionError("the bodies touched again after separating")
            rec.last_step = step
            rec.steps_in_contact += 1
            rec.overlap.append(float(ovl))
            rec.normal_force.append(float(fn))
            rec.force.append(np.array(f, dtype=float))
        elif rec.first_step >= 0:
            after += 1
            if after >= 3:
                break
    else:
        raise AssertionError(f"the impact did not end within {max_steps} steps")
    rec.v1, rec.w1, rec.pos1 = sim.velocities, sim.angular_velocities, sim.positions
    rec.ke1 = sim.kinetic_energy
    return rec


# --------------------------------------------------------------------------- analytic
def hertz_force(e_star: float, r_eff: float, overlap):
    """Fn = 4/3 E* √R* δ^{3/2} (N)."""
    return 4.0 / 3.0 * e_star * math.sqrt(r_eff) * np.asarray(overlap) ** 1.5


def hertz_anchors(e_star: float, r_eff: float, m_eff: float, v: float):
    """(contact time s, peak overlap m, peak force N) of an elastic Hertz impact at relative speed v."""
    t_c = 2.868 * (m_eff**2 / (r_eff * e_star**2 * v)) ** 0.2
    d_max = (15.0 * m_eff * v**2 / (16.0 * e_star * math.sqrt(r_eff))) ** 0.4
    return t_c, d_max, float(hertz_force(e_star, r_eff, d_max))


def beta_of(e: float) -> float:
    le = math.log(e)
    return le / math.sqrt(le * le + math.pi**2)


def restitution_ode(e_in: float, e_star: float = 1.0e10, r_eff: float = 2.5e-3, m_eff: float = 1.0e-3,
                    v: float = 3.9) -> float:
    """Realised restitution of this damped Hertz law with the no-attraction clamp.

    Integrates m* δ'' = −max(0, k δ^1.5 + c(δ) δ') with k = 4/3 E*√R*,
    c = 2√(5/6)|β|√(Sn m*), Sn = 2E*√(R*δ), from δ = 0, δ' = v to the return to δ = 0
    (scipy's DOP853, rtol 1e-10). The result depends on e_in only (the law is self-similar
    in E*, R*, m*, v); the defaults are merely a well-scaled instance.
    """
    beta = abs(beta_of(e_in))
    k = 4.0 / 3.0 * e_star * math.sqrt(r_eff)
    c0 = 2.0 * math.sqrt(5.0 / 6.0) * beta * math.sqrt(2.0 * e_star * math.sqrt(r_eff) * m_eff)

    def rhs(_t, y):
        d, dd = y
        if d <= 0.0:
            return [dd, 0.0]
        f = max(0.0, k * d**1.5 + c0 * d**0.25 * dd)
        return [dd, -f / m_eff]

    def separated(_t, y):
        return y[0]

    separated.terminal = True
    separated.direction = -1
    t_c, d_max, _ = hertz_anchors(e_star, r_eff, m_eff, v)
    sol = solve_ivp(rhs, (0.0, 50.0 * t_c), [1e-12 * d_max, v], method="DOP853", rtol=1e-10,
                    atol=[1e-12 * d_max, 1e-12 * v], events=separated, max_step=t_c / 200.0)
    if sol.t_events[0].size == 0:
        raise RuntimeError("the ODE did not separate")
    return float(-sol.y_events[0][0][1] / v)


# --------------------------------------------------------------------------- reference
@dataclass
class Body:
    """A sphere (mass kg, radius m) or, with mass = inf, the rigid plane."""
    mass: float
    radius: float

    @property
    def inertia(self) -> float:
        return 0.4 * self.mass * self.radius**2 if math.isfinite(self.mass) else math.inf


def reference_impact(a: Body, b: Body, e_star: float, g_star: float, restitution: float, friction: float,
                     v_n: float, u0: float, steps: int = 4000):
    """Planar impact of sphere ``a`` on body ``b`` under the docs/design.md §3.2 law, solved on its own.

    A two-degree-of-freedom model of the contact, independent of the engine's code: the
    normal overlap δ (reduced mass m*) and the tangential slip u of the contact point, with
    the Hertz spring + dashpot (no attraction) and the Mindlin spring ξ' = u, damping
    −2√(5/6)β√(St m*) u, Coulomb cap μ Fn with the spring reset to the cap. Stepped with
    velocity Verlet at ``steps`` steps per Hertz contact time, ~40× finer than the engine
    at dt_fraction 0.05, so its own discretisation error is negligible here.

    ``v_n`` approach speed (> 0), ``u0`` initial slip of a's contact point relative to b's.
    Returns (P, J, Ja, Jb, restitution): normal impulse on a, tangential impulse on a
    (along +u), and the tangential angular impulses ∫ lever·Ft dt about a's and b's centres
    (levers R − δ/2 for a sphere pair, R − δ for the plane, as the contact geometry gives).
    """
    wall = not math.isfinite(b.mass)
    m_eff = a.mass if wall else a.mass * b.mass / (a.mass + b.mass)
    r_eff = a.radius if wall else a.radius * b.radius / (a.radius + b.radius)
    beta = beta_of(restitution)
    t_c, _, _ = hertz_anchors(e_star, r_eff, m_eff, v_n)
    h = t_c / steps
    gam = -2.0 * math.sqrt(5.0 / 6.0) * beta  # ≥ 0
    sqrt_r = math.sqrt(r_eff)

    def levers(d):
        if wall:
            return a.radius - d, 0.0
        return a.radius - 0.5 * d, b.radius - 0.5 * d

    # state: overlap d, its rate dd; slip u (a relative to b), spring xi
    d, dd, u, xi = 0.0, v_n, u0, 0.0
    P = J = Ja = Jb = 0.0

    def forces(d, dd, u, xi):
        """(Fn, Ft, new xi): Ft on a along +u; xi after this step's increment."""
        if d <= 0.0:
            return 0.0, 0.0, 0.0
        sq = math.sqrt(r_eff * d)
        sn, st = 2.0 * e_star * sq, 8.0 * g_star * sq
        fn = max(0.0, 4.0 / 3.0 * e_star * sqrt_r * d**1.5 + gam * math.sqrt(sn * m_eff) * dd)
        xi = xi + u * h
        ft = -st * xi - gam * math.sqrt(st * m_eff) * u
        cap = friction * fn
        if abs(ft) > cap:
            ft = math.copysign(cap, ft)
            xi = -ft / st
        return fn, ft, xi

    def slip_mobility(d):
        la, lb = levers(d)
        k = 1.0 / a.mass + la * la / a.inertia
        if not wall:
            k += 1.0 / b.mass + lb * lb / b.inertia
        return k

    fn, ft = 0.0, 0.0
    started = False
    for _ in range(100 * steps):
        # half kick with the forces of the last evaluation
        la, lb = levers(d)
        dd -= 0.5 * h * fn / m_eff
        u += 0.5 * h * ft * slip_mobility(d)
        P += 0.5 * h * fn
        J += 0.5 * h * ft
        Ja += 0.5 * h * la * ft
        Jb += 0.5 * h * lb * ft
        d += h * dd
        fn, ft, xi = forces(d, dd, u, xi)
        if d > 0.0:
            started = True
        la, lb = levers(d)
        dd -= 0.5 * h * fn / m_eff
        u += 0.5 * h * ft * slip_mobility(d)
        P += 0.5 * h * fn
        J += 0.5 * h * ft
        Ja += 0.5 * h * la * ft
        Jb += 0.5 * h * lb * ft
        if started and d <= 0.0:
            break
    else:
        raise RuntimeError("reference impact did not end")
    return P, J, Ja, Jb, -dd / v_n
