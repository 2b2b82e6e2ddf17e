"""The time-stepping kernels: pair forces, wall forces, velocity-Verlet integration.

Plain numba functions over structure-of-arrays data (see :mod:`dem.state`). One step:

1. half kick + drift of every free particle (velocity Verlet, as LIGGGHTS ``nve/sphere``);
2. rebuild the half Verlet list when a particle has moved more than half the skin;
3. pair forces: fixed blocks of rows swept in parallel, each pair's two sides summed into the
   per-particle sums of its block (a pair that crosses into a later block leaves its j side
   in a small buffer); deterministic and independent of the thread count, no atomics;
4. per particle: pair sums + the crossing pairs' j sides, wall contacts, gravity; second half kick;
5. only when there are clumps: :func:`dem.rigid.clump_update` reduces the member forces into
   their clumps, integrates the clumps and places the members (which steps 1 and 4 moved as
   if free; that work is overwritten, keeping the sphere kernels free of clump branches).

Every per-particle loop runs over the *active* (free) particles only, ``for k in prange(A):
i = active[k]`` (:class:`dem.state.ActiveSet`), and the pair loop over the rows of the list
that have pairs, so held (frozen) particles cost nothing per step beyond being neighbours.

``advance`` runs many steps in one compiled call, so a Python call costs little more
than its steps.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .bonds import bond_force, map_bonds
from .state import HISTORY_SIZE, PairList
from .contact import (FASTMATH, P_BETA, P_ESTAR, P_GSTAR, P_MUR, P_MUS, ROLLING_EDEM, body_lever,
                      edem_rolling_torque, hertz_mindlin)
from .neighbour import block_free_start, block_layout, build_pairs, transfer_history
from .rigid import clump_update
from .walls.cylinder import gap as cylinder_gap
from .walls.kernels import (MAX_WALL_CONTACTS, body_transforms, rotate, to_body, wall_body_lever, wall_contact,
                            wall_velocity, world_frames)
from .walls.mesh import MAX_MESH_CANDIDATES
from .walls.mesh import candidates as mesh_candidates
from .walls.mesh import next_contact as mesh_next_contact
from .walls.plane import gap as plane_gap

__all__ = ["MAX_WALL_CONTACTS", "MAX_MESH_CANDIDATES", "STATUS_OK", "STATUS_NAN", "STATUS_UNSTABLE", "kick_drift",
           "pair_forces", "particle_forces", "advance"]

STATUS_OK = 0
STATUS_NAN = 1
STATUS_UNSTABLE = 2


@njit(cache=True)
def _start_step(i, dt, pos, vel, omega, force, torque, inv_mass, inv_inertia, pos0):
    """First half of a velocity-Verlet step for particle i: v += ½dt F/m, ω += ½dt T/I from the
    stored force and torque, then x += dt v. Returns the displacement² since the list build
    (inf when it is NaN)."""
    hm = 0.5 * dt * inv_mass[i]
    hi = 0.5 * dt * inv_inertia[i]
    s = 0.0
    for d in range(3):
        vel[i, d] += hm * force[i, d]
        omega[i, d] += hi * torque[i, d]
        pos[i, d] += dt * vel[i, d]
        u = pos[i, d] - pos0[i, d]
        s += u * u
    return s if s == s else np.inf


@njit(cache=True, parallel=True)
def kick_drift(p, active, dt, disp2):
    """:func:`_start_step` for every free particle (``active``, see :class:`dem.state.ActiveSet`);
    writes each one's displacement² since the list build into ``disp2`` and returns the largest
    (frozen particles' entries are left as they are)."""
    # numba loses writes made through namedtuple fields inside prange: use locals
    pos, vel, omega, force, torque = p.pos, p.vel, p.omega, p.force, p.torque
    inv_mass, inv_inertia, pos0 = p.inv_mass, p.inv_inertia, p.pos_at_build
    dmax = 0.0
    for k in prange(active.shape[0]):
        i = active[k]
        d = _start_step(i, dt, pos, vel, omega, force, torque, inv_mass, inv_inertia, pos0)
        disp2[i] = d
        dmax = max(dmax, d)  # a prange max reduction: exact, so independent of the thread count
    return dmax


@njit(cache=True)
def _clear_row(a, r):
    """a[r, :] = 0."""
    for k in range(a.shape[1]):
        a[r, k] = 0.0


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def pair_forces(p, pl, active, bonds, cpos, table, rolling_model, dt, fsum, record):
    """Hertz–Mindlin forces, or parallel-bond forces for intactly bonded pairs, of every listed pair.

    Sweeps the blocks of the list (:func:`dem.neighbour.block_layout`) in parallel, each in row
    order (``pl.rows``: the free particles and the frozen ones with a pair). ``fsum`` (N, 7)
    receives every particle's force (N) and torque (N m) from its pairs, and in column 6 the
    largest relative overlap of its own row (every pair is some particle's i side, so the
    largest of these covers all pairs): a block first zeroes the rows of its free particles
    (``active``, of the :class:`dem.state.ActiveSet` the list was built for; held particles'
    rows collect sums that nothing reads, so a step stays O(free particles)), then adds each
    pair's i side to ``fsum[i]`` and its j side to ``fsum[j]`` — no other block writes there,
    since j > i — unless the pair crosses into a later block; then the j side goes to
    the buffer ``pl.pj`` (force on i, so −that on j, and torque on j), gathered by
    :func:`particle_forces`. The numbers depend on the blocks, which depend on the free
    particles only, not on the thread count. With ``record`` each touching pair's force on i is
    also stored in ``pl.fpair`` (for :meth:`dem.Simulation.contacts`). An intact bond acts in
    parallel with the contact law while its spheres overlap (:mod:`dem.bonds`); a bond that fails
    in this step leaves its pair to the contact law from this step on. ``cpos`` (C, 3): the clumps'
    centres of mass (m), the lever arms of the ``edem`` rolling law (:mod:`dem.contact`).
    """
    # Arrays are taken out of the namedtuples before the parallel loop: numba loses writes
    # made through namedtuple fields inside prange, and views/field reads in the loop body
    # would cost atomic reference counts shared by all threads.
    pos, vel, omega, radius, inv_mass, mtype, clump = p.pos, p.vel, p.omega, p.radius, p.inv_mass, p.mtype, p.clump
    edem = rolling_model == ROLLING_EDEM
    rows, row_ptr, cols, block, bhi = pl.rows, pl.row_ptr, pl.cols, pl.block, pl.bhi
    hist, touch, pj, pair_bond, slot, fpair = pl.hist, pl.touch, pl.pj, pl.bond, pl.slot, pl.fpair
    bparams, bstate, broken = bonds.params, bonds.state, bonds.broken
    has_bonds = broken.shape[0] > 0
    n = fsum.shape[0]
    na = active.shape[0]
    nb = block.shape[0] - 1
    for blk in prange(nb):
        hi = bhi[blk] if blk < nb - 1 else n
        for ka in range(block_free_start(na, nb, blk), block_free_start(na, nb, blk + 1)):
            for c in range(7):
                fsum[active[ka], c] = 0.0
        for r in range(block[blk], block[blk + 1]):
            i = rows[r]
            xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
            ri = radius[i]
            sfx = 0.0
            sfy = 0.0
            sfz = 0.0
            stx = 0.0
            sty = 0.0
            stz = 0.0
            somax = 0.0
            for q in range(row_ptr[r], row_ptr[r + 1]):
                j = cols[q]
                dx = xi - pos[j, 0]
                dy = yi - pos[j, 1]
                dz = zi - pos[j, 2]
                rs = ri + radius[j]
                d2 = dx * dx + dy * dy + dz * dz
                b = pair_bond[q] if has_bonds else -1
                bonded = b >= 0 and broken[b] == 0
                if d2 >= rs * rs and not bonded:
                    if touch[q]:
                        touch[q] = 0
                        _clear_row(hist, q)
                        if j >= hi:
                            _clear_row(pj, slot[q])
                    continue
                touch[q] = 1
                d = math.sqrt(d2)
                nx, ny, nz = dx / d, dy / d, dz / d
                delta = rs - d
                ai = ri - 0.5 * delta
                aj = radius[j] - 0.5 * delta
                # velocity of i relative to j at the contact point
                cx = ai * omega[i, 0] + aj * omega[j, 0]
                cy = ai * omega[i, 1] + aj * omega[j, 1]
                cz = ai * omega[i, 2] + aj * omega[j, 2]
                vx = vel[i, 0] - vel[j, 0] - (cy * nz - cz * ny)
                vy = vel[i, 1] - vel[j, 1] - (cz * nx - cx * nz)
                vz = vel[i, 2] - vel[j, 2] - (cx * ny - cy * nx)
                m_eff = 1.0 / (inv_mass[i] + inv_mass[j])
                wx = omega[i, 0] - omega[j, 0]
                wy = omega[i, 1] - omega[j, 1]
                wz = omega[i, 2] - omega[j, 2]
                fx = fy = fz = ftx = fty = ftz = mx = my = mz = 0.0
                if bonded:
                    ok, fx, fy, fz, ftx, fty, ftz, mx, my, mz = bond_force(
                        b, nx, ny, nz, vx, vy, vz, wx, wy, wz, m_eff, dt, bparams, bstate, broken)
                    if not ok and delta <= 0.0:  # broke, and the two do not touch
                        touch[q] = 0
                        _clear_row(hist, q)
                        if j >= hi:
                            _clear_row(pj, slot[q])
                        continue
                    bonded = ok
                    if bonded and delta <= 0.0:
                        _clear_row(hist, q)  # bonded and apart: no contact, no contact history
                mjx, mjy, mjz = -mx, -my, -mz
                if not bonded or delta > 0.0:
                    # the contact law; for an intact bond in parallel with it (Potyondy & Cundall)
                    ti = mtype[i]
                    tj = mtype[j]
                    cfx, cfy, cfz, cftx, cfty, cftz, cmx, cmy, cmz, fn = hertz_mindlin(
                        delta, nx, ny, nz, vx, vy, vz, wx, wy, wz,
                        ri * radius[j] / rs, m_eff, table[ti, tj, P_ESTAR], table[ti, tj, P_GSTAR],
                        table[ti, tj, P_BETA], table[ti, tj, P_MUS], table[ti, tj, P_MUR], rolling_model, dt, hist, q)
                    cmjx, cmjy, cmjz = -cmx, -cmy, -cmz
                    if edem:
                        # per body, about its own centre of mass, from its own spin (dem.contact)
                        px, py, pz = xi - ai * nx, yi - ai * ny, zi - ai * nz
                        mu_r = table[ti, tj, P_MUR]
                        cmx, cmy, cmz = edem_rolling_torque(mu_r, fn, body_lever(i, px, py, pz, clump, cpos, ai),
                                                            omega[i, 0], omega[i, 1], omega[i, 2])
                        cmjx, cmjy, cmjz = edem_rolling_torque(mu_r, fn, body_lever(j, px, py, pz, clump, cpos, aj),
                                                               omega[j, 0], omega[j, 1], omega[j, 2])
                    fx += cfx
                    fy += cfy
                    fz += cfz
                    ftx += cftx
                    fty += cfty
                    ftz += cftz
                    mx += cmx
                    my += cmy
                    mz += cmz
                    mjx += cmjx
                    mjy += cmjy
                    mjz += cmjz
                if record:
                    fpair[q, 0] = fx
                    fpair[q, 1] = fy
                    fpair[q, 2] = fz
                # torque of the tangential force about each centre: −a (n × Ft)
                qx = ny * ftz - nz * fty
                qy = nz * ftx - nx * ftz
                qz = nx * fty - ny * ftx
                sfx += fx
                sfy += fy
                sfz += fz
                stx += -ai * qx + mx
                sty += -ai * qy + my
                stz += -ai * qz + mz
                if j < hi:
                    fsum[j, 0] -= fx
                    fsum[j, 1] -= fy
                    fsum[j, 2] -= fz
                    fsum[j, 3] += -aj * qx + mjx
                    fsum[j, 4] += -aj * qy + mjy
                    fsum[j, 5] += -aj * qz + mjz
                else:
                    sq = slot[q]
                    pj[sq, 0] = fx
                    pj[sq, 1] = fy
                    pj[sq, 2] = fz
                    pj[sq, 3] = -aj * qx + mjx
                    pj[sq, 4] = -aj * qy + mjy
                    pj[sq, 5] = -aj * qz + mjz
                somax = max(somax, delta / min(ri, radius[j]))
            fsum[i, 0] += sfx
            fsum[i, 1] += sfy
            fsum[i, 2] += sfz
            fsum[i, 3] += stx
            fsum[i, 4] += sty
            fsum[i, 5] += stz
            fsum[i, 6] = somax
    return 0


@njit(cache=True)
def _not_nan(v):
    """``v``, or 0 if it is NaN."""
    return 0.0 if v != v else v


@njit(cache=True)
def _is_nan(v):
    """1 if ``v`` is NaN else 0."""
    return 1 if v != v else 0


@njit(cache=True)
def _store_count(count, i, value):
    """count[i] = value. Written through a call: numba (0.68) drops this store when it is
    made directly in the body of the prange loop of :func:`particle_forces`."""
    count[i] = value


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def particle_forces(p, pl, active, w, wold, wnew, cpos, table, gravity, rolling_model, dt, t, kick, drift, ovl, disp2,
                    fsum, limits, scratch):
    """For each free particle (``active``): its pair sums ``fsum[i]`` (see :func:`pair_forces`)
    plus the j sides of its crossing pairs, wall contacts and gravity; second half kick when
    ``kick``. Frozen particles are not visited (their wall-contact count
    and danger are zeroed when they are frozen, see :meth:`dem.Simulation.freeze`).

    ``ovl[i]`` receives the particle's *danger*: the largest of its overlap/radius over
    ``limits[0]`` (overlap limit), the square of its speed over ``limits[1]`` (m/s;
    ``limits[8]`` = 1/limits[1]²), and 2 when it is outside the box ``limits[2:5]``–``limits[5:8]``
    (m); above 1 the run is unstable.

    With ``drift`` also start the next step (half kick + drift, as :func:`kick_drift`) in the
    same pass over memory, writing each particle's squared displacement since the list build
    into ``disp2``.

    Returns ``(dmax, omax, nbad)``: the largest ``disp2`` written (0 without ``drift``), the
    largest danger that is not NaN and the number of NaN dangers (max and count reductions of
    the parallel loop: exact, independent of the thread count)."""
    pos, vel, omega, force, torque, pos0 = p.pos, p.vel, p.omega, p.force, p.torque, p.pos_at_build
    radius, mass, inv_mass, inv_inertia, mtype, clump = p.radius, p.mass, p.inv_mass, p.inv_inertia, p.mtype, p.clump
    edem = rolling_model == ROLLING_EDEM
    trow_ptr, pj = pl.trow_ptr, pl.pj
    old_obj, old_normal, old_hist, old_count = wold.obj, wold.normal, wold.hist, wold.count
    new_obj, new_normal, new_hist, new_count = wnew.obj, wnew.normal, wnew.hist, wnew.count
    # the wall styles' arrays (dem.walls: plane, cylinder, mesh), one by one: what enters the
    # parallel loop must be plain arrays (tuples of arrays made this kernel 1.1-2.8x slower)
    body_c0, body_vel, body_omega = w.body_c0, w.body_vel, w.body_omega
    plane_body, plane_point, plane_normal, plane_mat = w.plane
    cyl_body, cyl_point, cyl_axis, cyl_radius, cyl_inside, cyl_bounds, cyl_mat = w.cylinder
    mesh_body, mesh_mat, tris, tri_normal, grid_lo, grid_h, grid_dims, grid_off, cell_ptr, cell_tris = w.mesh
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    rot, cen = body_transforms(body_c0, body_vel, body_omega, t)
    n_planes = plane_body.shape[0]
    n_cyl = cyl_body.shape[0]
    n_mesh = mesh_body.shape[0]
    # planes and cylinders in the world frame at time t (a few numbers, once per step)
    wplane = world_frames(rot, cen, body_c0, plane_body, plane_point, plane_normal)
    wcyl = world_frames(rot, cen, body_c0, cyl_body, cyl_point, cyl_axis)
    red_d = 0.0
    red_o = 0.0
    red_bad = 0
    for k_act in prange(active.shape[0]):
        i = active[k_act]
        m = mass[i]
        fx = m * gx + fsum[i, 0]
        fy = m * gy + fsum[i, 1]
        fz = m * gz + fsum[i, 2]
        tx = fsum[i, 3]
        ty = fsum[i, 4]
        tz = fsum[i, 5]
        omax = fsum[i, 6]
        for r in range(trow_ptr[k_act], trow_ptr[k_act + 1]):  # rows of pj in sequence (zero when apart)
            fx -= pj[r, 0]
            fy -= pj[r, 1]
            fz -= pj[r, 2]
            tx += pj[r, 3]
            ty += pj[r, 4]
            tz += pj[r, 5]
        acc = (0, 0, fx, fy, fz, tx, ty, tz, omax)
        x, y, z = pos[i, 0], pos[i, 1], pos[i, 2]
        rad = radius[i]
        # each style's section: its own kernel finds the contact geometry (distance, normal),
        # one function (wall_contact) carries the history and applies the contact law.
        # planes (one-sided: the normal points into the domain; dem.walls.plane)
        for k in range(n_planes):
            dist, nx, ny, nz = plane_gap(wplane, k, x, y, z)
            if dist < rad and dist > -rad:
                b = plane_body[k]
                wvx, wvy, wvz = wall_velocity(body_vel, body_omega, cen, b, x - dist * nx, y - dist * ny,
                                               z - dist * nz)
                lev = max(dist, 0.0)
                acc = wall_contact(
                    i, k, plane_mat[k], nx, ny, nz, rad - dist, lev,
                    wall_body_lever(edem, i, x, y, z, nx, ny, nz, lev, clump, cpos), wvx, wvy, wvz,
                    b, body_omega, vel, omega, radius, mass, mtype, table, rolling_model, dt, old_obj, old_normal,
                    old_hist, old_count, new_obj, new_normal, new_hist, acc)
        # cylinders (inside or outside), optionally bounded along the axis (dem.walls.cylinder)
        for k in range(n_cyl):
            dist, nx, ny, nz = cylinder_gap(wcyl, cyl_radius, cyl_inside, cyl_bounds, k, x, y, z)
            if dist < rad and dist > -rad:
                b = cyl_body[k]
                wvx, wvy, wvz = wall_velocity(body_vel, body_omega, cen, b, x - dist * nx, y - dist * ny,
                                               z - dist * nz)
                lev = max(dist, 0.0)
                acc = wall_contact(
                    i, n_planes + k, cyl_mat[k], nx, ny, nz, rad - dist, lev,
                    wall_body_lever(edem, i, x, y, z, nx, ny, nz, lev, clump, cpos), wvx, wvy, wvz,
                    b, body_omega, vel, omega, radius, mass, mtype, table, rolling_model, dt, old_obj, old_normal,
                    old_hist, old_count, new_obj, new_normal, new_hist, acc)
        # triangle meshes (dem.walls.mesh): the candidates from the cell of the centre in each
        # mesh's body frame, then kept or dropped nearest first
        base = i * MAX_MESH_CANDIDATES
        for mm in range(n_mesh):
            b = mesh_body[mm]
            bx, by, bz = to_body(rot, cen, body_c0, b, x, y, z)
            nc = mesh_candidates(grid_lo, grid_h, grid_dims, grid_off, cell_ptr, cell_tris, tris, tri_normal, mm,
                                 bx, by, bz, rad, scratch, base)
            for _ in range(nc):
                rc = mesh_next_contact(scratch, base, nc, rad)
                if rc < 0:
                    continue
                dist = math.sqrt(scratch[rc, 0])
                nx, ny, nz = rotate(rot, b, scratch[rc, 4], scratch[rc, 5], scratch[rc, 6])
                wvx, wvy, wvz = wall_velocity(body_vel, body_omega, cen, b, x - dist * nx, y - dist * ny,
                                               z - dist * nz)
                acc = wall_contact(
                    i, n_planes + n_cyl + mm, mesh_mat[mm], nx, ny, nz, rad - dist, dist,
                    wall_body_lever(edem, i, x, y, z, nx, ny, nz, dist, clump, cpos), wvx, wvy, wvz,
                    b, body_omega, vel, omega, radius, mass, mtype, table, rolling_model, dt, old_obj, old_normal,
                    old_hist, old_count, new_obj, new_normal, new_hist, acc)
        nnew, used, fx, fy, fz, tx, ty, tz, omax = acc
        _store_count(new_count, i, nnew)
        force[i, 0] = fx
        force[i, 1] = fy
        force[i, 2] = fz
        torque[i, 0] = tx
        torque[i, 1] = ty
        torque[i, 2] = tz
        danger = omax / limits[0]
        if (x < limits[2] or y < limits[3] or z < limits[4] or x > limits[5] or y > limits[6]
                or z > limits[7] or x != x or y != y or z != z):
            danger = 2.0 if x == x and y == y and z == z else np.nan
        if kick:
            hm = 0.5 * dt * inv_mass[i]
            hi = 0.5 * dt * inv_inertia[i]
            vel[i, 0] += hm * fx
            vel[i, 1] += hm * fy
            vel[i, 2] += hm * fz
            omega[i, 0] += hi * tx
            omega[i, 1] += hi * ty
            omega[i, 2] += hi * tz
        v2 = vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1] + vel[i, 2] * vel[i, 2]
        sp = v2 * limits[8]  # (speed / max speed)², above 1 exactly when the speed is
        dng = danger if not sp > danger else sp
        ovl[i] = dng
        d2 = 0.0
        if drift:
            d2 = _start_step(i, dt, pos, vel, omega, force, torque, inv_mass, inv_inertia, pos0)
            disp2[i] = d2
        # max/count reductions of the prange loop. The danger is read back from memory: numba
        # 0.68's reduction analysis recurses for ever on a value computed from ``acc`` (defined
        # cyclically through the wall loops)
        red_d = max(red_d, d2)
        red_o = max(red_o, _not_nan(ovl[i]))
        red_bad += _is_nan(ovl[i])
    return red_d, red_o, red_bad


@njit(cache=True)
def rebuild(p, pl, bonds, act, skin, max_cells):
    """A new pair list for the current positions and the active set ``act``
    (:class:`dem.state.ActiveSet`, which must match ``p.frozen``), carrying contact history and
    mapping bonds; returns it and the number of bonds lost to separation (see :func:`map_bonds`).
    Costs O(free particles + their pairs), not O(N)."""
    rows, row_ptr, cols = build_pairs(p.pos, p.radius, p.clump, skin, max_cells, act)
    block, bhi, trow_ptr, slot = block_layout(rows, row_ptr, cols, act.active, act.act_index, p.pos.shape[0])
    npairs = cols.shape[0]
    ncross = np.count_nonzero(slot >= 0)
    hist = np.empty((npairs, HISTORY_SIZE))
    transfer_history(pl.rows, pl.row_ptr, pl.cols, pl.hist, rows, row_ptr, cols, hist)
    touch = np.zeros(npairs, np.uint8)
    for q in range(npairs):
        for k in range(HISTORY_SIZE):
            if hist[q, k] != 0.0:
                touch[q] = 1
    pair_bond = np.empty(npairs, np.int64)
    lost = map_bonds(rows, row_ptr, cols, p.frozen, bonds.ptr, bonds.j, bonds.broken, pair_bond)
    pos, pos0, active = p.pos, p.pos_at_build, act.active
    for k in range(active.shape[0]):  # frozen particles do not move
        i = active[k]
        for d in range(3):
            pos0[i, d] = pos[i, d]
    return PairList(rows, row_ptr, cols, block, bhi, trow_ptr, slot, hist, touch, np.zeros((ncross, 6)), pair_bond,
                    np.zeros((npairs, 3))), lost


@njit(cache=True)
def _max_at(a, idx):
    """Largest of ``a[idx]`` (≥ 0; the values are never NaN: displacements map NaN to inf).
    Serial: one more parallel region (a barrier) per step costs more than this scan, and far
    more on a shared host; it is only needed after :func:`clump_update`."""
    m = 0.0
    for k in range(idx.shape[0]):
        v = a[idx[k]]
        if v > m:
            m = v
    return m


@njit(cache=True)
def advance(nsteps, p, pl, act, bonds, c, w, wa, wb, table, gravity, rolling_model, dt, t0, skin, max_cells,
            limits, need_forces, ovl, disp2, fsum, scratch):
    """Run up to ``nsteps`` velocity-Verlet steps of size ``dt`` (s) from time ``t0``.

    Returns ``(status, steps_done, t, pl, wa, wb, rebuilds)``: ``status`` is STATUS_OK, STATUS_NAN or
    STATUS_UNSTABLE (a particle beyond one of ``limits``, checked every step; see
    :func:`particle_forces`; ``ovl`` holds each particle's danger); ``pl`` the current pair
    list and ``wa`` the current wall-contact slots (``wb`` the spare buffer); ``c`` the clumps
    (:class:`dem.state.ClumpArrays`, possibly empty); ``act`` the active set
    (:class:`dem.state.ActiveSet`) that ``pl`` was built with: only its free particles are
    integrated and get forces, so a step costs O(free particles). On return all
    particles are at a full step (positions, velocities and forces consistent). ``disp2`` (N),
    ``fsum`` (N, 7) and ``scratch`` (N·MAX_MESH_CANDIDATES, 8, or (1, 8) without meshes) are
    work buffers, kept by the caller so a short call allocates nothing.
    """
    t = t0
    status = STATUS_OK
    clumps = c.mass.shape[0] > 0
    active = act.active
    # the kernels' flags as run-time booleans: numba types a literal True or False by its value,
    # so each literal compiled a specialisation of its own (particle_forces twice, pair_forces
    # twice, clump_update three times: ~70 s of a cold start's ~165 s, benchmarks/compile_time.py)
    yes = nsteps >= 0
    no = not yes
    if need_forces:
        # forces at the current state without advancing it: a zero step leaves the incremental
        # springs (tangential, rolling, bonds) where they are
        pair_forces(p, pl, active, bonds, c.pos, table, rolling_model, 0.0, fsum, yes)
        particle_forces(p, pl, active, w, wa, wb, c.pos, table, gravity, rolling_model, 0.0, t, no, no, ovl, disp2,
                        fsum, limits, scratch)
        wa, wb = wb, wa
        if clumps:
            clump_update(c, p, gravity, dt, yes, no, no, disp2)
    half_skin2 = 0.25 * skin * skin
    done = 0
    rebuilds = 0
    if nsteps > 0:
        dmax = kick_drift(p, active, dt, disp2)
        if clumps:
            clump_update(c, p, gravity, dt, no, no, yes, disp2)
            dmax = _max_at(disp2, active)
    for s in range(nsteps):
        t = t0 + (s + 1) * dt
        if dmax > half_skin2:
            if not math.isfinite(dmax):
                status = STATUS_NAN
                break
            pl, lost = rebuild(p, pl, bonds, act, skin, max_cells)
            rebuilds += 1
        more = s + 1 < nsteps
        pair_forces(p, pl, active, bonds, c.pos, table, rolling_model, dt, fsum, not more)
        dmax, mo, nbad = particle_forces(p, pl, active, w, wa, wb, c.pos, table, gravity, rolling_model, dt, t, yes, more,
                                         ovl, disp2, fsum, limits, scratch)
        wa, wb = wb, wa
        if clumps:
            clump_update(c, p, gravity, dt, yes, yes, more, disp2)
            if more:
                dmax = _max_at(disp2, active)
        done = s + 1
        if nbad > 0:
            status = STATUS_NAN
            break
        if not (mo <= 1.0):
            status = STATUS_UNSTABLE
            break
    return status, done, t, pl, wa, wb, rebuilds
