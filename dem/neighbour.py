"""Linked-cell neighbour search producing a half Verlet list in CSR form.

``build_pairs`` returns, for every particle *i*, the particles *j > i* closer than
``r_i + r_j + skin``: ``row_ptr`` (N+1) and ``cols`` (P). The transposed incidence
(pairs in which a particle is the *j* side) is ``trow_ptr``/``tpairs``. Pairs whose two
particles are both frozen are dropped, and so are pairs of members of one clump (``clump``
id ≥ 0 equal; −1 marks a free sphere). Contact history is carried from the previous list
by :func:`transfer_history`.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True)
def _cell_grid(pos, cell_size, max_cells):
    n = pos.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        lo[d] = np.inf
        hi[d] = -np.inf
    for i in range(n):
        for d in range(3):
            v = pos[i, d]
            if v < lo[d]:
                lo[d] = v
            if v > hi[d]:
                hi[d] = v
    h = cell_size
    dims = np.empty(3, np.int64)
    while True:
        total = 1
        for d in range(3):
            dims[d] = max(1, int((hi[d] - lo[d]) / h) + 1)
            total *= dims[d]
        if total <= max_cells:
            break
        h *= 1.25
    return lo, h, dims


@njit(cache=True)
def _bin(pos, lo, h, dims):
    n = pos.shape[0]
    ncell = dims[0] * dims[1] * dims[2]
    cell_of = np.empty(n, np.int64)
    counts = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        cx = min(dims[0] - 1, int((pos[i, 0] - lo[0]) / h))
        cy = min(dims[1] - 1, int((pos[i, 1] - lo[1]) / h))
        cz = min(dims[2] - 1, int((pos[i, 2] - lo[2]) / h))
        c = (cx * dims[1] + cy) * dims[2] + cz
        cell_of[i] = c
        counts[c + 1] += 1
    for c in range(ncell):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    members = np.empty(n, np.int64)
    for i in range(n):
        c = cell_of[i]
        members[fill[c]] = i
        fill[c] += 1
    return cell_of, counts, members


@njit(cache=True)
def _cell_coords(c, dims):
    """(cx, cy, cz) of linear cell index ``c`` = (cx·ny + cy)·nz + cz."""
    return c // (dims[1] * dims[2]), (c // dims[2]) % dims[1], c % dims[2]


@njit(cache=True, parallel=True)
def _candidates(dims, cell_of, start, cap):
    """Upper bound of each particle's neighbours: members of its 27 surrounding cells."""
    n = cell_of.shape[0]
    for i in prange(n):
        cx, cy, cz = _cell_coords(cell_of[i], dims)
        k = 0
        for ax in range(max(cx - 1, 0), min(cx + 2, dims[0])):
            for ay in range(max(cy - 1, 0), min(cy + 2, dims[1])):
                base = (ax * dims[1] + ay) * dims[2]
                k += start[base + min(cz + 2, dims[2])] - start[base + max(cz - 1, 0)]
        cap[i + 1] = k


@njit(cache=True, parallel=True)
def _scan(pos, radius, frozen, clump, skin, dims, cell_of, start, members, cap_ptr, buf, counts):
    """Neighbours j > i within r_i + r_j + skin of each particle, into ``buf`` rows (sorted)."""
    n = pos.shape[0]
    for i in prange(n):
        cx, cy, cz = _cell_coords(cell_of[i], dims)
        xi, yi, zi, ri = pos[i, 0], pos[i, 1], pos[i, 2], radius[i]
        fi = frozen[i]
        ci = clump[i]
        k = 0
        base = cap_ptr[i]
        for ax in range(max(cx - 1, 0), min(cx + 2, dims[0])):
            for ay in range(max(cy - 1, 0), min(cy + 2, dims[1])):
                b = (ax * dims[1] + ay) * dims[2]
                # the cells cz-1..cz+1 of one column are contiguous in ``members``
                for m in range(start[b + max(cz - 1, 0)], start[b + min(cz + 2, dims[2])]):
                    j = members[m]
                    if j <= i or (fi and frozen[j]) or (ci >= 0 and clump[j] == ci):
                        continue
                    dx = xi - pos[j, 0]
                    dy = yi - pos[j, 1]
                    dz = zi - pos[j, 2]
                    cut = ri + radius[j] + skin
                    if dx * dx + dy * dy + dz * dz < cut * cut:
                        buf[base + k] = j
                        k += 1
        # sort the row by j so the list does not depend on cell traversal order
        buf[base:base + k].sort()
        counts[i + 1] = k


@njit(cache=True)
def build_pairs(pos, radius, frozen, clump, skin, max_cells):
    """Half neighbour list (CSR) of all pairs within r_i + r_j + skin (m)."""
    n = pos.shape[0]
    cell_size = 2.0 * radius.max() + skin if n > 0 else 1.0
    lo, h, dims = _cell_grid(pos, cell_size, max_cells)
    cell_of, start, members = _bin(pos, lo, h, dims)
    # one distance pass: rows sized by the candidate count, then compacted
    cap_ptr = np.zeros(n + 1, np.int64)
    _candidates(dims, cell_of, start, cap_ptr)
    for i in range(n):
        cap_ptr[i + 1] += cap_ptr[i]
    buf = np.empty(cap_ptr[n], np.int64)
    row_ptr = np.zeros(n + 1, np.int64)
    _scan(pos, radius, frozen, clump, skin, dims, cell_of, start, members, cap_ptr, buf, row_ptr)
    for i in range(n):
        row_ptr[i + 1] += row_ptr[i]
    cols = np.empty(row_ptr[n], np.int64)
    for i in range(n):
        a = cap_ptr[i]
        cols[row_ptr[i]:row_ptr[i + 1]] = buf[a:a + row_ptr[i + 1] - row_ptr[i]]
    # transposed incidence: for each particle, the pair indices where it is the j side
    trow_ptr = np.zeros(n + 1, np.int64)
    for p in range(cols.shape[0]):
        trow_ptr[cols[p] + 1] += 1
    for i in range(n):
        trow_ptr[i + 1] += trow_ptr[i]
    fill = trow_ptr[:-1].copy()
    tpairs = np.empty(cols.shape[0], np.int64)
    for i in range(n):
        for p in range(row_ptr[i], row_ptr[i + 1]):
            j = cols[p]
            tpairs[fill[j]] = p
            fill[j] += 1
    return row_ptr, cols, trow_ptr, tpairs


@njit(cache=True, parallel=True)
def transfer_history(old_row_ptr, old_cols, old_hist, row_ptr, cols, hist):
    """Copy each surviving pair's history from the old list into the new one (zeros otherwise)."""
    n = row_ptr.shape[0] - 1
    n_old = old_row_ptr.shape[0] - 1
    for i in prange(n):
        for p in range(row_ptr[i], row_ptr[i + 1]):
            j = cols[p]
            for k in range(hist.shape[1]):
                hist[p, k] = 0.0
            if i < n_old:
                # rows are sorted: binary search
                a = old_row_ptr[i]
                b = old_row_ptr[i + 1]
                while a < b:
                    mid = (a + b) // 2
                    if old_cols[mid] < j:
                        a = mid + 1
                    else:
                        b = mid
                if a < old_row_ptr[i + 1] and old_cols[a] == j:
                    for k in range(hist.shape[1]):
                        hist[p, k] = old_hist[a, k]
