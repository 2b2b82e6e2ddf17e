"""The time-stepping kernels: pair forces, wall forces, velocity-Verlet integration.

Plain numba functions over structure-of-arrays data (see :mod:`dem.state`). One step:

1. half kick + drift of every free particle (velocity Verlet, as LIGGGHTS ``nve/sphere``);
2. rebuild the half Verlet list when a particle has moved more than half the skin;
3. pair forces, one pair at a time, into per-pair buffers (deterministic, no atomics);
4. per particle: gather pair forces, wall contacts, gravity; second half kick.

``advance`` runs many steps in one compiled call, so a Python call costs little more
than its steps.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .state import PairList
from .contact import HISTORY_SIZE, P_BETA, P_ESTAR, P_GSTAR, P_MUR, P_MUS, hertz_mindlin
from .neighbour import build_pairs, transfer_history
from .walls.kernels import accept_triangle_contact, body_transforms, closest_point_triangle, rotate, to_body

MAX_WALL_CONTACTS = 8

STATUS_OK = 0
STATUS_NAN = 1
STATUS_OVERLAP = 2


@njit(cache=True, parallel=True)
def kick_drift(p, dt):
    """v += ½dt F/m, ω += ½dt T/I, x += dt v for free particles; returns max displacement² since the list build."""
    # numba loses writes made through namedtuple fields inside prange: use locals
    pos, vel, omega, force, torque = p.pos, p.vel, p.omega, p.force, p.torque
    frozen, inv_mass, inv_inertia, pos0 = p.frozen, p.inv_mass, p.inv_inertia, p.pos_at_build
    n = pos.shape[0]
    disp2 = np.zeros(n)
    for i in prange(n):
        if frozen[i]:
            continue
        im = inv_mass[i]
        ii = inv_inertia[i]
        for d in range(3):
            vel[i, d] += 0.5 * dt * force[i, d] * im
            omega[i, d] += 0.5 * dt * torque[i, d] * ii
            pos[i, d] += dt * vel[i, d]
        s = 0.0
        for d in range(3):
            u = pos[i, d] - pos0[i, d]
            s += u * u
        if s != s:
            s = np.inf
        disp2[i] = s
    return disp2.max() if n > 0 else 0.0


@njit(cache=True, parallel=True)
def pair_forces(p, pl, table, rolling_model, dt):
    """Hertz–Mindlin forces of every listed pair into ``pl.pf`` (on i), ``pl.pti``/``pl.ptj`` (torques)."""
    hist, touch, pf, pti, ptj, povl = pl.hist, pl.touch, pl.pf, pl.pti, pl.ptj, pl.povl
    n = p.pos.shape[0]
    for i in prange(n):
        for q in range(pl.row_ptr[i], pl.row_ptr[i + 1]):
            j = pl.cols[q]
            dx = p.pos[i, 0] - p.pos[j, 0]
            dy = p.pos[i, 1] - p.pos[j, 1]
            dz = p.pos[i, 2] - p.pos[j, 2]
            rs = p.radius[i] + p.radius[j]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 >= rs * rs:
                if touch[q]:
                    touch[q] = 0
                    for k in range(HISTORY_SIZE):
                        hist[q, k] = 0.0
                continue
            touch[q] = 1
            d = math.sqrt(d2)
            nx, ny, nz = dx / d, dy / d, dz / d
            delta = rs - d
            ai = p.radius[i] - 0.5 * delta
            aj = p.radius[j] - 0.5 * delta
            # velocity of i relative to j at the contact point
            cx = ai * p.omega[i, 0] + aj * p.omega[j, 0]
            cy = ai * p.omega[i, 1] + aj * p.omega[j, 1]
            cz = ai * p.omega[i, 2] + aj * p.omega[j, 2]
            vx = p.vel[i, 0] - p.vel[j, 0] - (cy * nz - cz * ny)
            vy = p.vel[i, 1] - p.vel[j, 1] - (cz * nx - cx * nz)
            vz = p.vel[i, 2] - p.vel[j, 2] - (cx * ny - cy * nx)
            r_eff = p.radius[i] * p.radius[j] / rs
            m_eff = 1.0 / (p.inv_mass[i] + p.inv_mass[j])
            ti = p.mtype[i]
            tj = p.mtype[j]
            fx, fy, fz, ftx, fty, ftz, mx, my, mz, fn = hertz_mindlin(
                delta, nx, ny, nz, vx, vy, vz,
                p.omega[i, 0] - p.omega[j, 0], p.omega[i, 1] - p.omega[j, 1], p.omega[i, 2] - p.omega[j, 2],
                r_eff, m_eff, table[ti, tj, P_ESTAR], table[ti, tj, P_GSTAR], table[ti, tj, P_BETA],
                table[ti, tj, P_MUS], table[ti, tj, P_MUR], rolling_model, dt, hist[q])
            pf[q, 0] = fx
            pf[q, 1] = fy
            pf[q, 2] = fz
            # torque of the tangential force about each centre: −a (n × Ft)
            qx = ny * ftz - nz * fty
            qy = nz * ftx - nx * ftz
            qz = nx * fty - ny * ftx
            pti[q, 0] = -ai * qx + mx
            pti[q, 1] = -ai * qy + my
            pti[q, 2] = -ai * qz + mz
            ptj[q, 0] = -aj * qx - mx
            ptj[q, 1] = -aj * qy - my
            ptj[q, 2] = -aj * qz - mz
            povl[q] = delta / min(p.radius[i], p.radius[j])
    return 0


@njit(cache=True)
def _wall_contact(i, obj, mat, nx, ny, nz, delta, lever, wvx, wvy, wvz, wwx, wwy, wwz,
                  p, table, rolling_model, dt, wold, new_obj, new_normal, new_hist, nnew, used, acc):
    """One wall contact of particle i: history matching, force, accumulate into ``acc``."""
    if nnew >= MAX_WALL_CONTACTS:
        return nnew, used
    # carry the history of the old contact with this wall object whose normal is closest
    best = -1
    best_dot = 0.5
    for k in range(wold.count[i]):
        if wold.obj[i, k] == obj and not (used >> k) & 1:
            dot = wold.normal[i, k, 0] * nx + wold.normal[i, k, 1] * ny + wold.normal[i, k, 2] * nz
            if dot > best_dot:
                best_dot = dot
                best = k
    h = new_hist[i, nnew]
    if best >= 0:
        used |= 1 << best
        for k in range(HISTORY_SIZE):
            h[k] = wold.hist[i, best, k]
    else:
        for k in range(HISTORY_SIZE):
            h[k] = 0.0
    new_obj[i, nnew] = obj
    new_normal[i, nnew, 0] = nx
    new_normal[i, nnew, 1] = ny
    new_normal[i, nnew, 2] = nz
    ox, oy, oz = p.omega[i, 0], p.omega[i, 1], p.omega[i, 2]
    # particle surface velocity at the contact point (at −lever·n from the centre) minus wall velocity
    vx = p.vel[i, 0] + lever * (oy * nz - oz * ny) - wvx
    vy = p.vel[i, 1] + lever * (oz * nx - ox * nz) - wvy
    vz = p.vel[i, 2] + lever * (ox * ny - oy * nx) - wvz
    ti = p.mtype[i]
    fx, fy, fz, ftx, fty, ftz, mx, my, mz, fn = hertz_mindlin(
        delta, nx, ny, nz, vx, vy, vz, ox - wwx, oy - wwy, oz - wwz,
        p.radius[i], p.mass[i], table[ti, mat, P_ESTAR], table[ti, mat, P_GSTAR], table[ti, mat, P_BETA],
        table[ti, mat, P_MUS], table[ti, mat, P_MUR], rolling_model, dt, h)
    acc[0] += fx
    acc[1] += fy
    acc[2] += fz
    acc[3] += -lever * (ny * ftz - nz * fty) + mx
    acc[4] += -lever * (nz * ftx - nx * ftz) + my
    acc[5] += -lever * (nx * fty - ny * ftx) + mz
    r = delta / p.radius[i]
    if r > acc[6]:
        acc[6] = r
    return nnew + 1, used


@njit(cache=True)
def _wall_velocity(w, rot, cen, b, x, y, z):
    ox, oy, oz = w.body_omega[b, 0], w.body_omega[b, 1], w.body_omega[b, 2]
    rx, ry, rz = x - cen[b, 0], y - cen[b, 1], z - cen[b, 2]
    return (w.body_vel[b, 0] + oy * rz - oz * ry,
            w.body_vel[b, 1] + oz * rx - ox * rz,
            w.body_vel[b, 2] + ox * ry - oy * rx)


@njit(cache=True, parallel=True)
def particle_forces(p, pl, w, wold, wnew, table, gravity, rolling_model, dt, t, kick, ovl, accbuf):
    """Gather pair forces, add wall contacts and gravity; second half kick when ``kick``."""
    # numba loses writes made through namedtuple fields inside prange: use locals
    vel, omega, force, torque = p.vel, p.omega, p.force, p.torque
    new_obj, new_normal, new_hist, new_count = wnew.obj, wnew.normal, wnew.hist, wnew.count
    n = p.pos.shape[0]
    rot, cen = body_transforms(w.body_c0, w.body_vel, w.body_omega, t)
    n_planes = w.plane_body.shape[0]
    n_cyl = w.cyl_body.shape[0]
    n_mesh = w.mesh_body.shape[0]
    for i in prange(n):
        acc = accbuf[i]
        m = p.mass[i]
        acc[0] = m * gravity[0]
        acc[1] = m * gravity[1]
        acc[2] = m * gravity[2]
        acc[3] = 0.0
        acc[4] = 0.0
        acc[5] = 0.0
        omax = 0.0
        for q in range(pl.row_ptr[i], pl.row_ptr[i + 1]):
            if pl.touch[q]:
                for d in range(3):
                    acc[d] += pl.pf[q, d]
                    acc[3 + d] += pl.pti[q, d]
                if pl.povl[q] > omax:
                    omax = pl.povl[q]
        for r in range(pl.trow_ptr[i], pl.trow_ptr[i + 1]):
            q = pl.tpairs[r]
            if pl.touch[q]:
                for d in range(3):
                    acc[d] -= pl.pf[q, d]
                    acc[3 + d] += pl.ptj[q, d]
                if pl.povl[q] > omax:
                    omax = pl.povl[q]
        acc[6] = omax
        nnew = 0
        used = 0
        x, y, z = p.pos[i, 0], p.pos[i, 1], p.pos[i, 2]
        rad = p.radius[i]
        # planes (one-sided: the normal points into the domain)
        for k in range(n_planes):
            b = w.plane_body[k]
            bx, by, bz = to_body(rot, cen, w.body_c0, b, x, y, z)
            dist = ((bx - w.plane_point[k, 0]) * w.plane_normal[k, 0]
                    + (by - w.plane_point[k, 1]) * w.plane_normal[k, 1]
                    + (bz - w.plane_point[k, 2]) * w.plane_normal[k, 2])
            if dist < rad and dist > -rad:
                nx, ny, nz = rotate(rot, b, w.plane_normal[k, 0], w.plane_normal[k, 1], w.plane_normal[k, 2])
                wvx, wvy, wvz = _wall_velocity(w, rot, cen, b, x - dist * nx, y - dist * ny, z - dist * nz)
                nnew, used = _wall_contact(i, k, w.plane_mat[k], nx, ny, nz, rad - dist, max(dist, 0.0),
                                           wvx, wvy, wvz, w.body_omega[b, 0], w.body_omega[b, 1],
                                           w.body_omega[b, 2], p, table, rolling_model, dt, wold, new_obj, new_normal, new_hist,
                                           nnew, used, acc)
        # cylinders (inside or outside), optionally bounded along the axis
        for k in range(n_cyl):
            b = w.cyl_body[k]
            bx, by, bz = to_body(rot, cen, w.body_c0, b, x, y, z)
            ux, uy, uz = w.cyl_axis[k, 0], w.cyl_axis[k, 1], w.cyl_axis[k, 2]
            rx, ry, rz = bx - w.cyl_point[k, 0], by - w.cyl_point[k, 1], bz - w.cyl_point[k, 2]
            s = rx * ux + ry * uy + rz * uz
            if s < w.cyl_bounds[k, 0] or s > w.cyl_bounds[k, 1]:
                continue
            rx -= s * ux
            ry -= s * uy
            rz -= s * uz
            rho = math.sqrt(rx * rx + ry * ry + rz * rz)
            if rho == 0.0:
                continue
            if w.cyl_inside[k]:
                dist = w.cyl_radius[k] - rho
                sgn = -1.0
            else:
                dist = rho - w.cyl_radius[k]
                sgn = 1.0
            if dist < rad and dist > -rad:
                nx, ny, nz = rotate(rot, b, sgn * rx / rho, sgn * ry / rho, sgn * rz / rho)
                wvx, wvy, wvz = _wall_velocity(w, rot, cen, b, x - dist * nx, y - dist * ny, z - dist * nz)
                nnew, used = _wall_contact(i, n_planes + k, w.cyl_mat[k], nx, ny, nz, rad - dist,
                                           max(dist, 0.0), wvx, wvy, wvz, w.body_omega[b, 0],
                                           w.body_omega[b, 1], w.body_omega[b, 2], p, table,
                                           rolling_model, dt, wold, new_obj, new_normal, new_hist, nnew, used, acc)
        # triangle meshes: static cell grid in each mesh's body frame
        for mm in range(n_mesh):
            b = w.mesh_body[mm]
            bx, by, bz = to_body(rot, cen, w.body_c0, b, x, y, z)
            h = w.grid_h[mm]
            cxi = int(math.floor((bx - w.grid_lo[mm, 0]) / h))
            cyi = int(math.floor((by - w.grid_lo[mm, 1]) / h))
            czi = int(math.floor((bz - w.grid_lo[mm, 2]) / h))
            if (cxi < 0 or cyi < 0 or czi < 0 or cxi >= w.grid_dims[mm, 0]
                    or cyi >= w.grid_dims[mm, 1] or czi >= w.grid_dims[mm, 2]):
                continue
            cell = w.grid_off[mm] + (cxi * w.grid_dims[mm, 1] + cyi) * w.grid_dims[mm, 2] + czi
            for q in range(w.cell_ptr[cell], w.cell_ptr[cell + 1]):
                tt = w.cell_tris[q]
                cpx, cpy, cpz, reg = closest_point_triangle(bx, by, bz, w.tris[tt])
                ddx, ddy, ddz = bx - cpx, by - cpy, bz - cpz
                dd2 = ddx * ddx + ddy * ddy + ddz * ddz
                if dd2 >= rad * rad:
                    continue
                if not accept_triangle_contact(tt, reg, bx, by, bz, rad, w.tris, w.tri_edge, w.tri_vert,
                                               w.edge_tris, w.vt_ptr, w.vt_idx):
                    continue
                dist = math.sqrt(dd2)
                if dist > 1e-12 * rad:
                    lnx, lny, lnz = ddx / dist, ddy / dist, ddz / dist
                else:
                    lnx, lny, lnz = w.tri_normal[tt, 0], w.tri_normal[tt, 1], w.tri_normal[tt, 2]
                nx, ny, nz = rotate(rot, b, lnx, lny, lnz)
                wvx, wvy, wvz = _wall_velocity(w, rot, cen, b, x - dist * nx, y - dist * ny, z - dist * nz)
                nnew, used = _wall_contact(i, n_planes + n_cyl + mm, w.mesh_mat[mm], nx, ny, nz,
                                           rad - dist, dist, wvx, wvy, wvz, w.body_omega[b, 0],
                                           w.body_omega[b, 1], w.body_omega[b, 2], p, table,
                                           rolling_model, dt, wold, new_obj, new_normal, new_hist, nnew, used, acc)
        new_count[i] = nnew
        for d in range(3):
            force[i, d] = acc[d]
            torque[i, d] = acc[3 + d]
        ovl[i] = acc[6]
        if kick and not p.frozen[i]:
            im = p.inv_mass[i]
            ii = p.inv_inertia[i]
            for d in range(3):
                vel[i, d] += 0.5 * dt * acc[d] * im
                omega[i, d] += 0.5 * dt * acc[3 + d] * ii
    return 0


@njit(cache=True)
def _rebuild(p, pl, skin, max_cells):
    row_ptr, cols, trow_ptr, tpairs = build_pairs(p.pos, p.radius, p.frozen, skin, max_cells)
    npairs = cols.shape[0]
    hist = np.empty((npairs, HISTORY_SIZE))
    transfer_history(pl.row_ptr, pl.cols, pl.hist, row_ptr, cols, hist)
    touch = np.zeros(npairs, np.uint8)
    for q in range(npairs):
        for k in range(HISTORY_SIZE):
            if hist[q, k] != 0.0:
                touch[q] = 1
    p.pos_at_build[:, :] = p.pos
    return row_ptr, cols, trow_ptr, tpairs, hist, touch


@njit(cache=True)
def max_overlap(ovl):
    m = 0.0
    for i in range(ovl.shape[0]):
        if ovl[i] > m or ovl[i] != ovl[i]:
            m = ovl[i]
    return m


@njit(cache=True)
def advance(nsteps, p, pl, w, wa, wb, table, gravity, rolling_model, dt, t0, skin, max_cells,
            overlap_limit, check_every, need_forces, ovl, accbuf):
    """Run up to ``nsteps`` velocity-Verlet steps of size ``dt`` (s) from time ``t0``.

    Returns ``(status, steps_done, t, pl, wa, wb)``: ``status`` is STATUS_OK, STATUS_NAN or
    STATUS_OVERLAP (an overlap beyond ``overlap_limit`` × radius); ``pl`` the current pair
    list and ``wa`` the current wall-contact slots (``wb`` the spare buffer).
    """
    t = t0
    status = STATUS_OK
    if need_forces:
        pair_forces(p, pl, table, rolling_model, dt)
        particle_forces(p, pl, w, wa, wb, table, gravity, rolling_model, dt, t, False, ovl, accbuf)
        wa, wb = wb, wa
    half_skin2 = 0.25 * skin * skin
    done = 0
    for s in range(nsteps):
        disp2 = kick_drift(p, dt)
        t = t0 + (s + 1) * dt
        if disp2 > half_skin2:
            if not math.isfinite(disp2):
                status = STATUS_NAN
                break
            row_ptr, cols, trow_ptr, tpairs, hist, touch = _rebuild(p, pl, skin, max_cells)
            npairs = cols.shape[0]
            pl = PairList(row_ptr, cols, trow_ptr, tpairs, hist, touch, np.zeros((npairs, 3)),
                          np.zeros((npairs, 3)), np.zeros((npairs, 3)), np.zeros(npairs))
        pair_forces(p, pl, table, rolling_model, dt)
        particle_forces(p, pl, w, wa, wb, table, gravity, rolling_model, dt, t, True, ovl, accbuf)
        wa, wb = wb, wa
        done = s + 1
        if done % check_every == 0 or done == nsteps:
            mo = max_overlap(ovl)
            if not (mo <= overlap_limit):
                status = STATUS_NAN if mo != mo else STATUS_OVERLAP
                break
    return status, done, t, pl, wa, wb
