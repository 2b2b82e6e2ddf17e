"""Numba kernels for walls: prescribed rigid motion and closest points on wall primitives.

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
