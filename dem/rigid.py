"""Rigid-body kernels of the multi-sphere clumps (see :mod:`dem.clumps`, :class:`dem.state.ClumpArrays`).

A clump's member spheres are ordinary particles for contacts, walls and the neighbour list
(same-clump pairs are never listed). The particle kernels of :mod:`dem.engine` do integrate
them as if free (cheaper than a branch in the hot loops), but :func:`clump_update`, called
right after them and only when clumps exist, overwrites the members' positions, velocities
and displacements with the rigid motion of their clump. Per step:

1. reduce: F = M g + Σ (F_i − m_i g), T = Σ (T_i + r_i × (F_i − m_i g)) over the members
   (a member's force from the particle kernel includes gravity on its ``mass``, which is the
   clump's mass for the contact law; gravity is taken out there and acts once on the clump).
   The members' stored forces become their contact forces only. Members of one clump are
   summed in their stored order: deterministic, independent of the thread count;
2. second half kick: v += ½dt F/M, L += ½dt T (L: world angular momentum);
3. first half kick and drift of the next step: v += ½dt F/M, L += ½dt T, x += dt v and the
   free rotation of the body over dt by the NO_SQUISH splitting (Miller et al., J. Chem.
   Phys. 116 (2002) 8649; LAMMPS/LIGGGHTS ``fix rigid/nve``): the free-rotor Hamiltonian
   Σ L_k²/2I_k is split into its three principal-axis terms, each integrated exactly (a
   rotation of the body about that axis), composed symmetrically x(½) y(½) z(1) y(½) x(½).
   The scheme is symplectic and time reversible: torque-free, |L| and the world L are kept to
   round-off and the energy error stays bounded (O(dt²), no drift);
4. members: x_i = X + R r_i, v_i = V + ω × R r_i, ω_i = ω with ω = R I⁻¹ Rᵀ L.

As for the spheres, the velocities between steps are the half-step ones (LIGGGHTS practice).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .contact import FASTMATH


@njit(cache=True, fastmath=FASTMATH)
def _rotate(qw, qx, qy, qz, x, y, z):
    """R(q) v for a unit quaternion q = (w, x, y, z): v + 2w (u × v) + 2 u × (u × v)."""
    tx = 2.0 * (qy * z - qz * y)
    ty = 2.0 * (qz * x - qx * z)
    tz = 2.0 * (qx * y - qy * x)
    return (x + qw * tx + (qy * tz - qz * ty),
            y + qw * ty + (qz * tx - qx * tz),
            z + qw * tz + (qx * ty - qy * tx))


@njit(cache=True, fastmath=FASTMATH)
def _axis_rotation(axis, h, inertia_k, qw, qx, qy, qz, bx, by, bz):
    """Exact flow over time ``h`` of the free-rotor term L_k²/2I_k (k = ``axis``): the body turns by
    φ = h L_k / I_k about its principal axis k, q ← q ⊗ (cos φ/2, sin φ/2 e_k), and the body-frame
    angular momentum b turns by −φ about e_k (so R b, the world momentum, is unchanged)."""
    if axis == 0:
        phi = h * bx / inertia_k
    elif axis == 1:
        phi = h * by / inertia_k
    else:
        phi = h * bz / inertia_k
    c = math.cos(0.5 * phi)
    s = math.sin(0.5 * phi)
    cp = math.cos(phi)
    sp = math.sin(phi)
    if axis == 0:
        return (qw * c - qx * s, qx * c + qw * s, qy * c + qz * s, qz * c - qy * s,
                bx, by * cp + bz * sp, bz * cp - by * sp)
    if axis == 1:
        return (qw * c - qy * s, qx * c - qz * s, qy * c + qw * s, qz * c + qx * s,
                bx * cp - bz * sp, by, bz * cp + bx * sp)
    return (qw * c - qz * s, qx * c + qy * s, qy * c - qx * s, qz * c + qw * s,
            bx * cp + by * sp, by * cp - bx * sp, bz)


@njit(cache=True, fastmath=FASTMATH)
def free_rotation(dt, i1, i2, i3, qw, qx, qy, qz, lx, ly, lz):
    """NO_SQUISH free rotation over ``dt`` of a body with principal moments (i1, i2, i3) (kg m²),
    orientation q (body → world) and world angular momentum L: returns the new unit q."""
    # body-frame angular momentum b = Rᵀ L
    bx, by, bz = _rotate(qw, -qx, -qy, -qz, lx, ly, lz)
    h = 0.5 * dt
    qw, qx, qy, qz, bx, by, bz = _axis_rotation(0, h, i1, qw, qx, qy, qz, bx, by, bz)
    qw, qx, qy, qz, bx, by, bz = _axis_rotation(1, h, i2, qw, qx, qy, qz, bx, by, bz)
    qw, qx, qy, qz, bx, by, bz = _axis_rotation(2, dt, i3, qw, qx, qy, qz, bx, by, bz)
    qw, qx, qy, qz, bx, by, bz = _axis_rotation(1, h, i2, qw, qx, qy, qz, bx, by, bz)
    qw, qx, qy, qz, bx, by, bz = _axis_rotation(0, h, i1, qw, qx, qy, qz, bx, by, bz)
    nq = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return qw * nq, qx * nq, qy * nq, qz * nq


@njit(cache=True, fastmath=FASTMATH)
def _clump_one(k, reduce, kick, drift, dt, gx, gy, gz,
               cpos, cquat, cvel, cangm, comega, cforce, ctorque, cmass, cinertia, ptr, members, offset,
               pos, vel, omega, force, torque, mass, pos0, disp2):
    """Steps 1–4 of the module docstring for clump k (each when its flag is set)."""
    m_c = cmass[k]
    if reduce:
        fx = 0.0
        fy = 0.0
        fz = 0.0
        tx = 0.0
        ty = 0.0
        tz = 0.0
        qw, qx, qy, qz = cquat[k, 0], cquat[k, 1], cquat[k, 2], cquat[k, 3]
        for q in range(ptr[k], ptr[k + 1]):
            i = members[q]
            mi = mass[i]
            ex = force[i, 0] - mi * gx
            ey = force[i, 1] - mi * gy
            ez = force[i, 2] - mi * gz
            force[i, 0] = ex
            force[i, 1] = ey
            force[i, 2] = ez
            # lever arm from the orientation: the particle kernel may already have drifted pos[i]
            rx, ry, rz = _rotate(qw, qx, qy, qz, offset[q, 0], offset[q, 1], offset[q, 2])
            fx += ex
            fy += ey
            fz += ez
            tx += torque[i, 0] + ry * ez - rz * ey
            ty += torque[i, 1] + rz * ex - rx * ez
            tz += torque[i, 2] + rx * ey - ry * ex
        cforce[k, 0] = fx + m_c * gx
        cforce[k, 1] = fy + m_c * gy
        cforce[k, 2] = fz + m_c * gz
        ctorque[k, 0] = tx
        ctorque[k, 1] = ty
        ctorque[k, 2] = tz
    if not (kick or drift):
        return
    hm = 0.5 * dt / m_c
    nkick = (1 if kick else 0) + (1 if drift else 0)
    for d in range(3):
        cvel[k, d] += nkick * hm * cforce[k, d]
        cangm[k, d] += nkick * 0.5 * dt * ctorque[k, d]
    qw, qx, qy, qz = cquat[k, 0], cquat[k, 1], cquat[k, 2], cquat[k, 3]
    lx, ly, lz = cangm[k, 0], cangm[k, 1], cangm[k, 2]
    i1, i2, i3 = cinertia[k, 0], cinertia[k, 1], cinertia[k, 2]
    if drift:
        for d in range(3):
            cpos[k, d] += dt * cvel[k, d]
        qw, qx, qy, qz = free_rotation(dt, i1, i2, i3, qw, qx, qy, qz, lx, ly, lz)
        cquat[k, 0] = qw
        cquat[k, 1] = qx
        cquat[k, 2] = qy
        cquat[k, 3] = qz
    # ω = R I⁻¹ Rᵀ L
    bx, by, bz = _rotate(qw, -qx, -qy, -qz, lx, ly, lz)
    wx, wy, wz = _rotate(qw, qx, qy, qz, bx / i1, by / i2, bz / i3)
    comega[k, 0] = wx
    comega[k, 1] = wy
    comega[k, 2] = wz
    X, Y, Z = cpos[k, 0], cpos[k, 1], cpos[k, 2]
    vx, vy, vz = cvel[k, 0], cvel[k, 1], cvel[k, 2]
    for q in range(ptr[k], ptr[k + 1]):
        i = members[q]
        rx, ry, rz = _rotate(qw, qx, qy, qz, offset[q, 0], offset[q, 1], offset[q, 2])
        pos[i, 0] = X + rx
        pos[i, 1] = Y + ry
        pos[i, 2] = Z + rz
        vel[i, 0] = vx + wy * rz - wz * ry
        vel[i, 1] = vy + wz * rx - wx * rz
        vel[i, 2] = vz + wx * ry - wy * rx
        omega[i, 0] = wx
        omega[i, 1] = wy
        omega[i, 2] = wz
        if drift:
            s = 0.0
            for d in range(3):
                u = pos[i, d] - pos0[i, d]
                s += u * u
            disp2[i] = s if s == s else np.inf


@njit(cache=True, parallel=True)
def clump_update(c, p, gravity, dt, reduce, kick, drift, disp2):
    """Reduce member forces into the clumps, integrate them, place the members (module docstring).

    ``reduce`` after new forces; ``kick`` the second half kick of a step; ``drift`` the first
    half kick and drift of the next one (then ``disp2`` gets the members' squared displacements
    since the list build). Held clumps (:meth:`dem.Simulation.freeze`) are skipped."""
    # numba loses writes made through namedtuple fields inside prange: unpack to locals, and
    # do the per-clump work in a called function (direct stores in a prange body were dropped
    # once already, see engine._store_count)
    cpos, cquat, cvel, cangm, comega = c.pos, c.quat, c.vel, c.angmom, c.omega
    cforce, ctorque, cmass, cinertia = c.force, c.torque, c.mass, c.inertia
    ptr, members, offset = c.ptr, c.members, c.offset
    pos, vel, omega, force, torque, mass, pos0 = p.pos, p.vel, p.omega, p.force, p.torque, p.mass, p.pos_at_build
    frozen = p.frozen
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    for k in prange(cmass.shape[0]):
        if frozen[members[ptr[k]]]:  # a held clump (all its members are): not integrated
            continue
        _clump_one(k, reduce, kick, drift, dt, gx, gy, gz,
                   cpos, cquat, cvel, cangm, comega, cforce, ctorque, cmass, cinertia, ptr, members, offset,
                   pos, vel, omega, force, torque, mass, pos0, disp2)
    return 0
