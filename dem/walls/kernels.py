"""Numba kernels shared by the wall styles: prescribed rigid motion, closest points on
triangles, and one wall contact once found (:func:`wall_contact`: its history, the contact
law, its force), which :func:`dem.engine.particle_forces` applies for every style.

Every wall belongs to a *body* with prescribed motion (docs/design.md §3.4): its reference centre
``c0`` moves with the translation velocity ``v`` (c(t) = c0 + v t) and the body rotates
with constant angular velocity ``ω`` about an axis through c(t). A point X0 of the body's
reference configuration is at c(t) + R(t)(X0 − c0), R(t) = exp([ω]× t). Contacts are
computed in the body's own frame against the static reference geometry.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..contact import (FASTMATH, P_BETA, P_ESTAR, P_GSTAR, P_MUR, P_MUS, ROLLING_EDEM, body_lever, edem_rolling_torque,
                       hertz_mindlin)
from ..state import HISTORY_SIZE

MAX_WALL_CONTACTS = 8  # wall contacts kept per particle and step (all styles together)

# closest-point regions of a triangle
REGION_FACE = 0
REGION_EDGE0 = 1  # v0-v1
REGION_EDGE1 = 2  # v1-v2
REGION_EDGE2 = 3  # v2-v0
REGION_VERT0 = 4
REGION_VERT1 = 5
REGION_VERT2 = 6


@njit(cache=True)
def body_transforms(c0, vel, omega, t):
    """Rotation matrices (nb,3,3) and centres (nb,3) of all bodies at time ``t`` (s)."""
    nb = c0.shape[0]
    rot = np.zeros((nb, 3, 3))
    cen = np.empty((nb, 3))
    for b in range(nb):
        for d in range(3):
            cen[b, d] = c0[b, d] + vel[b, d] * t
        wx, wy, wz = omega[b, 0], omega[b, 1], omega[b, 2]
        wn = math.sqrt(wx * wx + wy * wy + wz * wz)
        if wn == 0.0:
            rot[b, 0, 0] = 1.0
            rot[b, 1, 1] = 1.0
            rot[b, 2, 2] = 1.0
            continue
        kx, ky, kz = wx / wn, wy / wn, wz / wn
        th = wn * t
        c = math.cos(th)
        s = math.sin(th)
        C = 1.0 - c
        rot[b, 0, 0] = c + kx * kx * C
        rot[b, 0, 1] = kx * ky * C - kz * s
        rot[b, 0, 2] = kx * kz * C + ky * s
        rot[b, 1, 0] = ky * kx * C + kz * s
        rot[b, 1, 1] = c + ky * ky * C
        rot[b, 1, 2] = ky * kz * C - kx * s
        rot[b, 2, 0] = kz * kx * C - ky * s
        rot[b, 2, 1] = kz * ky * C + kx * s
        rot[b, 2, 2] = c + kz * kz * C
    return rot, cen


@njit(cache=True)
def to_body(rot, cen, c0, b, x, y, z):
    """World point → body reference frame: X = Rᵀ(x − c) + c0."""
    dx = x - cen[b, 0]
    dy = y - cen[b, 1]
    dz = z - cen[b, 2]
    return (rot[b, 0, 0] * dx + rot[b, 1, 0] * dy + rot[b, 2, 0] * dz + c0[b, 0],
            rot[b, 0, 1] * dx + rot[b, 1, 1] * dy + rot[b, 2, 1] * dz + c0[b, 1],
            rot[b, 0, 2] * dx + rot[b, 1, 2] * dy + rot[b, 2, 2] * dz + c0[b, 2])


@njit(cache=True)
def rotate(rot, b, x, y, z):
    """Body-frame direction → world direction."""
    return (rot[b, 0, 0] * x + rot[b, 0, 1] * y + rot[b, 0, 2] * z,
            rot[b, 1, 0] * x + rot[b, 1, 1] * y + rot[b, 1, 2] * z,
            rot[b, 2, 0] * x + rot[b, 2, 1] * y + rot[b, 2, 2] * z)


@njit(cache=True, fastmath=FASTMATH)
def world_frames(rot, cen, c0, body, point, direction):
    """Each wall's reference ``point`` (m) and unit ``direction`` (a plane's normal, a
    cylinder's axis) in the world frame of its ``body`` at the step's transforms ``rot``,
    ``cen`` (:func:`body_transforms`): an (n, 6) array of point, direction, once per step."""
    n = body.shape[0]
    out = np.empty((n, 6))
    for k in range(n):
        b = body[k]
        px, py, pz = point[k, 0] - c0[b, 0], point[k, 1] - c0[b, 1], point[k, 2] - c0[b, 2]
        rx, ry, rz = rotate(rot, b, px, py, pz)
        out[k, 0], out[k, 1], out[k, 2] = rx + cen[b, 0], ry + cen[b, 1], rz + cen[b, 2]
        out[k, 3], out[k, 4], out[k, 5] = rotate(rot, b, direction[k, 0], direction[k, 1], direction[k, 2])
    return out


@njit(cache=True)
def closest_point_triangle(px, py, pz, tris, t):
    """Closest point on triangle ``tris[t]`` (3,3) to p, and its region (Ericson 2005, §5.1.5)."""
    ax, ay, az = tris[t, 0, 0], tris[t, 0, 1], tris[t, 0, 2]
    abx, aby, abz = tris[t, 1, 0] - ax, tris[t, 1, 1] - ay, tris[t, 1, 2] - az
    acx, acy, acz = tris[t, 2, 0] - ax, tris[t, 2, 1] - ay, tris[t, 2, 2] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, REGION_VERT0
    bpx, bpy, bpz = px - tris[t, 1, 0], py - tris[t, 1, 1], pz - tris[t, 1, 2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return tris[t, 1, 0], tris[t, 1, 1], tris[t, 1, 2], REGION_VERT1
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, REGION_EDGE0
    cpx, cpy, cpz = px - tris[t, 2, 0], py - tris[t, 2, 1], pz - tris[t, 2, 2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return tris[t, 2, 0], tris[t, 2, 1], tris[t, 2, 2], REGION_VERT2
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, REGION_EDGE2
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        bx, by, bz = tris[t, 1, 0], tris[t, 1, 1], tris[t, 1, 2]
        return bx + w * (tris[t, 2, 0] - bx), by + w * (tris[t, 2, 1] - by), bz + w * (tris[t, 2, 2] - bz), REGION_EDGE1
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, REGION_FACE


@njit(cache=True, fastmath=FASTMATH, inline="always")
def wall_contact(i, obj, mat, nx, ny, nz, delta, lever, blever, wvx, wvy, wvz, b, body_omega,
                 vel, omega, radius, mass, mtype, table, rolling_model, dt,
                 old_obj, old_normal, old_hist, old_count, new_obj, new_normal, new_hist, acc):
    """One wall contact of particle i: carry its history, compute the force, add it.

    ``lever`` (m): from the sphere's centre to the contact point; ``blever`` (m): from its body's
    centre of mass (the clump's for a member) to the contact point, for the ``edem`` rolling law;
    ``b`` the wall's body, whose spin ``body_omega[b]`` the relative rolling laws subtract.

    ``acc = (nnew, used, fx, fy, fz, tx, ty, tz, omax)``: slots used so far (rows k*N + i), the
    bit mask of old slots taken over, force (N), torque (N m), largest overlap/radius; returns
    the updated tuple.
    """
    nnew, used = acc[0], acc[1]
    if nnew >= MAX_WALL_CONTACTS:
        return acc
    n = old_count.shape[0]  # slot k of particle i is row k*n + i (slot-major: see WallSlots)
    # carry the history of the old contact with this wall object whose normal is closest
    best = -1
    best_dot = 0.5
    for k in range(old_count[i]):
        r = k * n + i
        if old_obj[r] == obj and not (used >> k) & 1:
            dot = old_normal[r, 0] * nx + old_normal[r, 1] * ny + old_normal[r, 2] * nz
            if dot > best_dot:
                best_dot = dot
                best = k
    h = nnew * n + i
    if best >= 0:
        used |= 1 << best
        for k in range(HISTORY_SIZE):
            new_hist[h, k] = old_hist[best * n + i, k]
    else:
        for k in range(HISTORY_SIZE):
            new_hist[h, k] = 0.0
    new_obj[h] = obj
    new_normal[h, 0] = nx
    new_normal[h, 1] = ny
    new_normal[h, 2] = nz
    ox, oy, oz = omega[i, 0], omega[i, 1], omega[i, 2]
    # particle surface velocity at the contact point, v + ω × (−lever·n), minus wall velocity
    vx = vel[i, 0] - lever * (oy * nz - oz * ny) - wvx
    vy = vel[i, 1] - lever * (oz * nx - ox * nz) - wvy
    vz = vel[i, 2] - lever * (ox * ny - oy * nx) - wvz
    ti = mtype[i]
    fx, fy, fz, ftx, fty, ftz, mx, my, mz, fn = hertz_mindlin(
        delta, nx, ny, nz, vx, vy, vz, ox - body_omega[b, 0], oy - body_omega[b, 1], oz - body_omega[b, 2],
        radius[i], mass[i], table[ti, mat, P_ESTAR], table[ti, mat, P_GSTAR], table[ti, mat, P_BETA],
        table[ti, mat, P_MUS], table[ti, mat, P_MUR], rolling_model, dt, new_hist, h)
    if rolling_model == ROLLING_EDEM:
        # the body's own spin, not relative to the wall's (EDEM); lever to its centre of mass
        mx, my, mz = edem_rolling_torque(table[ti, mat, P_MUR], fn, blever, ox, oy, oz)
    tx = -lever * (ny * ftz - nz * fty) + mx
    ty = -lever * (nz * ftx - nx * ftz) + my
    tz = -lever * (nx * fty - ny * ftx) + mz
    return (nnew + 1, used, acc[2] + fx, acc[3] + fy, acc[4] + fz, acc[5] + tx, acc[6] + ty, acc[7] + tz,
            max(acc[8], delta / radius[i]))


@njit(cache=True, fastmath=FASTMATH)
def wall_body_lever(edem, i, x, y, z, nx, ny, nz, lever, clump, cpos):
    """``blever`` of :func:`wall_contact`: for the ``edem`` rolling law, the distance (m) from
    particle i's body's centre of mass to the contact point (x, y, z) − lever·n; else ``lever``
    (unused then, and not worth the clump lookup on the hot path)."""
    if not edem:
        return lever
    return body_lever(i, x - lever * nx, y - lever * ny, z - lever * nz, clump, cpos, lever)


@njit(cache=True)
def wall_velocity(body_vel, body_omega, cen, b, x, y, z):
    """Velocity (m/s) of body b's material point at world position (x, y, z): v + ω × (p − c)."""
    ox, oy, oz = body_omega[b, 0], body_omega[b, 1], body_omega[b, 2]
    rx, ry, rz = x - cen[b, 0], y - cen[b, 1], z - cen[b, 2]
    return (body_vel[b, 0] + oy * rz - oz * ry,
            body_vel[b, 1] + oz * rx - ox * rz,
            body_vel[b, 2] + ox * ry - oy * rx)
