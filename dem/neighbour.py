"""Linked-cell neighbour search producing a half Verlet list in CSR form.

``build_pairs`` returns the particles *j > i* closer than ``r_i + r_j + skin`` for every
row *i* (:class:`dem.state.PairList`): ``rows`` (R), ``row_ptr`` (R+1), ``cols`` (P);
:func:`block_layout` cuts the rows into the blocks that the pair kernel sweeps in parallel
and lays out the buffer of the few pairs that cross from one block into the next
(``trow_ptr``/``slot``). Pairs whose two particles are both frozen are dropped, and so are
pairs of members of one clump (``clump`` id ≥ 0 equal; −1 marks a free sphere). Contact
history is carried from the previous list by :func:`transfer_history`.

The cost of a build scales with the *free* (active) particles: they are binned afresh, while
the frozen ones, which do not move, are binned once per change of the frozen set
(:func:`active_set`) and only looked up around each free particle. The free particles'
grid is hashed (:func:`_hash_bin`): its cost does not grow with how far apart they fly.
Without frozen particles the list is the plain half list of all N rows, identical to a full
search.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .state import ActiveSet

_HASH_BITS = 21  # cell coordinates are packed in 21 bits each (so fewer than 2²¹ cells per axis)
ROW_ROOM = 32  # neighbour places per row in the first search pass (more are found in a second)

@njit(cache=True)
def _cell_grid(pos, idx, cell_size, max_cells):
    """Bounding box corner, cell size and dims of a grid over the particles ``idx``: cells of
    ``cell_size`` (m), grown until there are at most ``max_cells`` and fewer than 2²¹ along each
    axis (so the cell count cannot overflow and a cell packs into one key, :func:`_cell_key`)."""
    n = idx.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        lo[d] = np.inf
        hi[d] = -np.inf
    for k in range(n):
        i = idx[k]
        for d in range(3):
            v = pos[i, d]
            if v < lo[d]:
                lo[d] = v
            if v > hi[d]:
                hi[d] = v
    if n == 0:
        for d in range(3):
            lo[d] = 0.0
            hi[d] = 0.0
    h = cell_size
    dims = np.empty(3, np.int64)
    while True:
        total = 1
        widest = 0
        for d in range(3):
            dims[d] = max(1, int((hi[d] - lo[d]) / h) + 1)
            total *= dims[d]
            widest = max(widest, dims[d])
        if total <= max_cells and widest < (1 << _HASH_BITS):
            break
        h *= 1.25
    return lo, h, dims


@njit(cache=True)
def _cell_of(pos, i, lo, h, dims):
    """Cell coordinates (cx, cy, cz) of particle i in a grid (corner ``lo``, cell size ``h``)."""
    return (min(dims[0] - 1, int((pos[i, 0] - lo[0]) / h)),
            min(dims[1] - 1, int((pos[i, 1] - lo[1]) / h)),
            min(dims[2] - 1, int((pos[i, 2] - lo[2]) / h)))


@njit(cache=True)
def _bin(pos, idx, lo, h, dims):
    """Cell of each particle ``idx[k]`` (``cell_of[k]``) and the cells' members (particle ids,
    CSR ``counts`` over the cells; ascending ids within a cell when ``idx`` ascends)."""
    n = idx.shape[0]
    ncell = dims[0] * dims[1] * dims[2]
    cell_of = np.empty(n, np.int64)
    counts = np.zeros(ncell + 1, np.int64)
    for k in range(n):
        cx, cy, cz = _cell_of(pos, idx[k], lo, h, dims)
        c = (cx * dims[1] + cy) * dims[2] + cz
        cell_of[k] = c
        counts[c + 1] += 1
    for c in range(ncell):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    members = np.empty(n, np.int64)
    for k in range(n):
        c = cell_of[k]
        members[fill[c]] = idx[k]
        fill[c] += 1
    return cell_of, counts, members


@njit(cache=True)
def _cell_key(cx, cy, cz):
    """One int64 for the cell (cx, cy, cz), each in [0, 2²¹)."""
    return (cx << 42) | (cy << 21) | cz


@njit(cache=True)
def _bucket(cx, cy, cz, mask):
    """Hash bucket of cell (cx, cy, cz) (Teschner et al. 2003)."""
    return ((cx * 73856093) ^ (cy * 19349663) ^ (cz * 83492791)) & mask


@njit(cache=True)
def _hash_bin(pos, idx, cell_size):
    """The free particles ``idx`` binned in a *hashed* cell grid of cell size ``cell_size`` (m):
    memory and time O(len(idx)) however far apart they are (a dense grid over their bounding
    box costs its volume: one particle flung far from the others made a rebuild cost
    milliseconds). Returns ``(lo, h, dims, cell_of, mask, start, members, member_key)``: the
    grid's corner, cell size and extent in cells; each particle's packed cell key
    (:func:`_cell_key`); buckets ``0..mask`` with CSR ``start`` over ``members`` (ascending ids
    within a bucket when ``idx`` ascends) and each member's cell key, so a search that visits
    a bucket skips the members of other cells that share it."""
    n = idx.shape[0]
    lo, h, dims = _cell_grid(pos, idx, cell_size, 1 << 62)  # any number of cells: they are hashed
    nb = 1
    while nb < 2 * n:
        nb *= 2
    mask = nb - 1
    cell_of = np.empty(n, np.int64)
    bucket = np.empty(n, np.int64)
    start = np.zeros(nb + 1, np.int64)
    for k in range(n):
        cx, cy, cz = _cell_of(pos, idx[k], lo, h, dims)
        cell_of[k] = _cell_key(cx, cy, cz)
        b = _bucket(cx, cy, cz, mask)
        bucket[k] = b
        start[b + 1] += 1
    for b in range(nb):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    members = np.empty(n, np.int64)
    member_key = np.empty(n, np.int64)
    for k in range(n):
        b = bucket[k]
        members[fill[b]] = idx[k]
        member_key[fill[b]] = cell_of[k]
        fill[b] += 1
    return lo, h, dims, cell_of, mask, start, members, member_key


@njit(cache=True)
def _grid_coord(v, lo, h, dim):
    """Cell coordinate of ``v`` along one axis of a grid, clamped to [−2, dim + 1] (a point
    well outside the grid sees no cell; NaN sees none either)."""
    f = (v - lo) / h
    if not f > -2.0:
        return -2
    if f > dim + 1.0:
        return dim + 1
    return int(math.floor(f))


@njit(cache=True)
def _unpack(key):
    """(cx, cy, cz) of a packed cell key."""
    m = (1 << _HASH_BITS) - 1
    return key >> 42, (key >> 21) & m, key & m


@njit(cache=True)
def _find(a, lo, hi, v):
    """First index in ``lo..hi`` of the sorted ``a`` whose value is ≥ ``v`` (``hi`` if none)."""
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < v:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def _sort_segment(a, lo, hi):
    """Sort ``a[lo:hi]`` in place: insertion sort for a short segment (a neighbour row), else
    numpy's sort. Not a view's ``sort()`` in a parallel loop: each view costs an atomic
    reference count shared by the threads."""
    if hi - lo > 48:
        a[lo:hi].sort()
        return
    for p in range(lo + 1, hi):
        v = a[p]
        q = p - 1
        while q >= lo and a[q] > v:
            a[q + 1] = a[q]
            q -= 1
        a[q + 1] = v


@njit(cache=True, inline="always")
def _add_if_near(xi, yi, zi, ri, j, pos, radius, skin, buf, base, room, c):
    """Count j as the c-th neighbour of the sphere at (xi, yi, zi) of radius ri when it lies
    within ri + r_j + skin (m), storing it in ``buf[base + c]`` while there is room; returns
    the new count. Inlined: a call would pass the arrays by value once per candidate."""
    dx = xi - pos[j, 0]
    dy = yi - pos[j, 1]
    dz = zi - pos[j, 2]
    cut = ri + radius[j] + skin
    if dx * dx + dy * dy + dz * dz < cut * cut:
        if c < room:
            buf[base + c] = j
        c += 1
    return c


@njit(cache=True, parallel=True)
def _scan(pos, radius, clump, skin, active, dims, cell_of, mask, start, members, member_key, fz_lo, fz_h, fz_dims,
          fz_start, fz_members, cap_ptr, buf, counts, nlow):
    """For each free particle i: its free neighbours j > i and all its frozen neighbours, within
    r_i + r_j + skin, sorted by j into its ``buf`` row ``cap_ptr[k]:cap_ptr[k + 1]``
    (``counts[k + 1]`` of them, the first ``nlow[k]`` the frozen ones with j < i, whose pair
    belongs to row j). A row with more neighbours than its room is counted but not stored
    (``counts[k + 1]`` exceeds the room): the caller scans it again with room enough."""
    n = active.shape[0]
    for k in prange(n):
        i = active[k]
        cx, cy, cz = _unpack(cell_of[k])
        xi, yi, zi, ri = pos[i, 0], pos[i, 1], pos[i, 2], radius[i]
        ci = clump[i]
        c = 0
        base = cap_ptr[k]
        room = cap_ptr[k + 1] - base
        for ax in range(max(cx - 1, 0), min(cx + 2, dims[0])):
            for ay in range(max(cy - 1, 0), min(cy + 2, dims[1])):
                for az in range(max(cz - 1, 0), min(cz + 2, dims[2])):
                    key = _cell_key(ax, ay, az)
                    b = _bucket(ax, ay, az, mask)
                    # a bucket's members ascend: start at the first one above i
                    for m in range(_find(members, start[b], start[b + 1], i + 1), start[b + 1]):
                        j = members[m]
                        # a bucket holds every cell that hashes to it: members of this cell only
                        if member_key[m] != key or (ci >= 0 and clump[j] == ci):
                            continue
                        c = _add_if_near(xi, yi, zi, ri, j, pos, radius, skin, buf, base, room, c)
        fx = _grid_coord(xi, fz_lo[0], fz_h, fz_dims[0])
        fy = _grid_coord(yi, fz_lo[1], fz_h, fz_dims[1])
        fz = _grid_coord(zi, fz_lo[2], fz_h, fz_dims[2])
        low = 0
        for ax in range(max(fx - 1, 0), min(fx + 2, fz_dims[0])):
            for ay in range(max(fy - 1, 0), min(fy + 2, fz_dims[1])):
                b = (ax * fz_dims[1] + ay) * fz_dims[2]
                za = max(fz - 1, 0)
                zb = min(fz + 2, fz_dims[2])
                if zb <= za:
                    continue
                for m in range(fz_start[b + za], fz_start[b + zb]):
                    j = fz_members[m]
                    c_was = c
                    c = _add_if_near(xi, yi, zi, ri, j, pos, radius, skin, buf, base, room, c)
                    if c > c_was and j < i:
                        low += 1
        # sort the row by j so the list does not depend on cell traversal order
        if c <= room:
            _sort_segment(buf, base, base + c)
        counts[k + 1] = c
        nlow[k] = low


@njit(cache=True)
def _merge_unique(a, b):
    """Sorted union of the sorted arrays ``a`` and ``b``."""
    out = np.empty(a.shape[0] + b.shape[0], np.int64)
    p = 0
    q = 0
    n = 0
    while p < a.shape[0] or q < b.shape[0]:
        if q >= b.shape[0] or (p < a.shape[0] and a[p] < b[q]):
            v = a[p]
            p += 1
        elif p >= a.shape[0] or b[q] < a[p]:
            v = b[q]
            q += 1
        else:
            v = a[p]
            p += 1
            q += 1
        out[n] = v
        n += 1
    return out[:n].copy()


@njit(cache=True)
def active_set(pos, radius, frozen, bond_ptr, bond_j, broken, skin, max_cells):
    """The :class:`dem.state.ActiveSet` of the current frozen flags: the free particles, the
    frozen ones that own a bond to a free one, and the frozen particles binned in a cell grid
    of cell size 2 max(r) + skin (m)."""
    n = pos.shape[0]
    na = 0
    for i in range(n):
        if not frozen[i]:
            na += 1
    active = np.empty(na, np.int64)
    fz = np.empty(n - na, np.int64)
    act_index = np.full(n, -1, np.int64)
    a = 0
    f = 0
    for i in range(n):
        if frozen[i]:
            fz[f] = i
            f += 1
        else:
            act_index[i] = a
            active[a] = i
            a += 1
    na_anchor = 0
    anchor = np.empty(n - na, np.int64)
    for t in range(fz.shape[0]):
        i = fz[t]
        for b in range(bond_ptr[i], bond_ptr[i + 1]):
            if broken[b] == 0 and not frozen[bond_j[b]]:
                anchor[na_anchor] = i
                na_anchor += 1
                break
    cell_size = 2.0 * radius.max() + skin if n > 0 else 1.0
    lo, h, dims = _cell_grid(pos, fz, cell_size, max_cells)
    _, start, members = _bin(pos, fz, lo, h, dims)
    return ActiveSet(active, act_index, anchor[:na_anchor].copy(), cell_size, lo, h, dims, start, members)


@njit(cache=True)
def build_pairs(pos, radius, clump, skin, max_cells, act):
    """Half neighbour list of all pairs within r_i + r_j + skin (m) with a free particle:
    ``(rows, row_ptr, cols)`` (see :class:`dem.state.PairList`; :func:`block_layout` adds the
    blocks the step sweeps)."""
    n = pos.shape[0]
    active, act_index = act.active, act.act_index
    fz_lo, fz_h, fz_dims, fz_start, fz_members = act.grid_lo, act.grid_h, act.grid_dims, act.cell_start, act.cell_members
    na = active.shape[0]
    lo, h, dims, cell_of, mask, start, members, member_key = _hash_bin(pos, active, act.cell_size)
    # one distance pass with ROW_ROOM places per row (a few rows with more are scanned again),
    # then the rows compacted. A room sized by each row's candidates (the members of its 27
    # cells, ~300 in a dense bed) made a buffer of tens of MB whose fresh pages cost more
    # than the search.
    room_ptr = np.arange(na + 1) * ROW_ROOM
    wide = np.empty(na * ROW_ROOM, np.int64)
    cnt = np.zeros(na + 1, np.int64)
    nlow = np.zeros(na, np.int64)
    _scan(pos, radius, clump, skin, active, dims, cell_of, mask, start, members, member_key, fz_lo, fz_h, fz_dims,
          fz_start, fz_members, room_ptr, wide, cnt, nlow)
    over = np.flatnonzero(cnt[1:] > ROW_ROOM)
    no = over.shape[0]
    over_ptr = np.zeros(no + 1, np.int64)
    for t in range(no):
        over_ptr[t + 1] = over_ptr[t] + cnt[over[t] + 1]
    over_buf = np.empty(over_ptr[no], np.int64)
    if no > 0:
        over_cnt = np.zeros(no + 1, np.int64)
        over_low = np.zeros(no, np.int64)
        _scan(pos, radius, clump, skin, active[over], dims, cell_of[over], mask, start, members, member_key, fz_lo,
              fz_h, fz_dims, fz_start, fz_members, over_ptr, over_buf, over_cnt, over_low)
        for t in range(no):
            nlow[over[t]] = over_low[t]
    cap_ptr = np.zeros(na + 1, np.int64)
    for k in range(na):
        cap_ptr[k + 1] = cap_ptr[k] + cnt[k + 1]
    buf = np.empty(cap_ptr[na], np.int64)
    t = 0
    for k in range(na):
        a = cap_ptr[k]
        if cnt[k + 1] > ROW_ROOM:
            b = over_ptr[t]
            for e in range(cnt[k + 1]):
                buf[a + e] = over_buf[b + e]
            t += 1
        else:
            b = room_ptr[k]
            for e in range(cnt[k + 1]):
                buf[a + e] = wide[b + e]
    # pairs (frozen j < free i) belong to the frozen particle's row: gather them sorted by (j, i)
    nl = 0
    for k in range(na):
        nl += nlow[k]
    keys = np.empty(nl, np.int64)
    e = 0
    for k in range(na):
        i = active[k]
        a = cap_ptr[k]
        for t in range(nlow[k]):
            keys[e] = buf[a + t] * n + i
            e += 1
    keys.sort()
    fz_rows = np.empty(nl, np.int64)
    nf = 0
    for e in range(nl):
        j = keys[e] // n
        if nf == 0 or fz_rows[nf - 1] != j:
            fz_rows[nf] = j
            nf += 1
    rows = _merge_unique(active, _merge_unique(act.anchor, fz_rows[:nf]))
    nr = rows.shape[0]
    row_ptr = np.zeros(nr + 1, np.int64)
    e = 0  # walks ``keys``: frozen rows come in ascending order, as their keys
    for r in range(nr):
        i = rows[r]
        k = act_index[i]
        if k >= 0:
            c = cnt[k + 1] - nlow[k]
        else:
            c = 0
            while e + c < nl and keys[e + c] // n == i:
                c += 1
            e += c
        row_ptr[r + 1] = row_ptr[r] + c
    cols = np.empty(row_ptr[nr], np.int64)
    e = 0
    for r in range(nr):
        i = rows[r]
        k = act_index[i]
        q = row_ptr[r]
        c = row_ptr[r + 1] - q
        if k >= 0:
            a = cap_ptr[k] + nlow[k]
            for t in range(c):
                cols[q + t] = buf[a + t]
        else:
            for t in range(c):
                cols[q + t] = keys[e + t] - i * n
            e += c
    return rows, row_ptr, cols


BLOCK_PARTICLES = 2048  # free particles per block of the pair sweep, at least (see n_blocks)
MAX_BLOCKS = 64
MIN_PARALLEL_FREE = 2000  # free particles from which a step runs on several threads (Simulation)


@njit(cache=True)
def n_blocks(n_free):
    """Number of blocks the pair kernel sweeps in parallel for ``n_free`` free particles: the
    largest power of two with at least BLOCK_PARTICLES free particles per block, at most
    MAX_BLOCKS, and at least 2 from MIN_PARALLEL_FREE on (so every system that runs on several
    threads has blocks for two). It depends on the free particles only, never on the thread
    count, so the forces do not either. (16 blocks of ~1,100 on the 18,252-sphere settle bed
    measured 2–3 % slower than 8 of ~2,300: more pairs cross.)"""
    nb = 1
    while 2 * nb <= MAX_BLOCKS and 2 * nb * BLOCK_PARTICLES <= n_free:
        nb *= 2
    if nb == 1 and n_free >= MIN_PARALLEL_FREE:
        nb = 2
    return nb


@njit(cache=True)
def block_free_start(n_free, nb, b):
    """Index into ``ActiveSet.active`` of the first free particle of block b of ``nb``
    (b = nb gives ``n_free``): the blocks hold equal numbers of free particles."""
    return (n_free * b) // nb


@njit(cache=True)
def block_layout(rows, row_ptr, cols, active, act_index, n):
    """Cut the rows of a half list into :func:`n_blocks` blocks of consecutive particle ids
    with equal numbers of free particles, and lay out the buffer of the *crossing* pairs.

    Block b owns the particle ids ``[bhi[b−1], bhi[b])`` (``bhi[−1]`` = 0, ``bhi[B−1]`` = n)
    and the rows ``block[b]:block[b + 1]`` of those ids. The pair kernel sweeps the blocks in
    parallel and sums the j side of a pair straight into j's force when j is in the same block
    (no other block writes there: j > i); a pair whose j lies beyond the block crosses
    (a few per cent of the pairs) and writes its j side to a buffer row ``slot[q]``, gathered
    by the particle kernel: the rows of the k-th free particle are ``trow_ptr[k]:trow_ptr[k +
    1]`` (in pair order), then those of the crossing pairs with a frozen j (never gathered).
    ``slot[q]`` is −1 for a pair within its block. The boundaries are ids of free particles,
    so they do not move when held particles come or go. Returns ``(block, bhi, trow_ptr,
    slot)``."""
    na = active.shape[0]
    nr = rows.shape[0]
    nb = n_blocks(na)
    bhi = np.empty(nb, np.int64)
    block = np.empty(nb + 1, np.int64)
    block[0] = 0
    r = 0
    for b in range(nb - 1):
        bhi[b] = active[block_free_start(na, nb, b + 1)]
        while r < nr and rows[r] < bhi[b]:
            r += 1
        block[b + 1] = r
    bhi[nb - 1] = n
    block[nb] = nr
    # mark the crossing pairs (slot 0 for now) and count them by j; then, in pair order, give
    # each its buffer row: grouped by free j, then those whose j is frozen
    slot = np.full(cols.shape[0], -1, np.int64)
    trow_ptr = np.zeros(na + 1, np.int64)
    for b in range(nb):
        for q in range(row_ptr[block[b]], row_ptr[block[b + 1]]):
            j = cols[q]
            if j >= bhi[b]:
                slot[q] = 0
                k = act_index[j]
                if k >= 0:
                    trow_ptr[k + 1] += 1
    for k in range(na):
        trow_ptr[k + 1] += trow_ptr[k]
    fill = trow_ptr[:-1].copy()
    rest = trow_ptr[na]
    for q in range(cols.shape[0]):
        if slot[q] >= 0:
            k = act_index[cols[q]]
            if k >= 0:
                slot[q] = fill[k]
                fill[k] += 1
            else:
                slot[q] = rest
                rest += 1
    return block, bhi, trow_ptr, slot


@njit(cache=True, parallel=True)
def transfer_history(old_rows, old_row_ptr, old_cols, old_hist, rows, row_ptr, cols, hist):
    """Copy each surviving pair's history from the old list into the new one (zeros otherwise)."""
    nr = rows.shape[0]
    n_old = old_rows.shape[0]
    for r in prange(nr):
        i = rows[r]
        ro = _find(old_rows, 0, n_old, i)
        has_old = ro < n_old and old_rows[ro] == i
        for p in range(row_ptr[r], row_ptr[r + 1]):
            j = cols[p]
            for k in range(hist.shape[1]):
                hist[p, k] = 0.0
            if has_old:
                # rows are sorted: binary search
                a = _find(old_cols, old_row_ptr[ro], old_row_ptr[ro + 1], j)
                if a < old_row_ptr[ro + 1] and old_cols[a] == j:
                    for k in range(hist.shape[1]):
                        hist[p, k] = old_hist[a, k]
