"""The numba kernels of bakery's MikkTSpace (see :mod:`bakery.ops.tangents` for the rules).

Written from the reference algorithm (Morten S. Mikkelsen's ``mikktspace.c``, the one every
mainstream tool uses), step for step and in float32 where it computes in float32, so that
each corner's tangent and sign are the reference's to the bit. The float order of every sum,
product and normalisation follows the reference's (``a.x*b.x + a.y*b.y + a.z*b.z`` is
``((a.x*b.x) + (a.y*b.y)) + (a.z*b.z)``); literals are float32, numba's fastmath is off, so
no operation is reassociated or contracted.

Input: welded vertices (``pos``, ``nrm`` float32 ``(W, 3)``, ``tex`` float32 ``(W, 2)``) and
the triangle list of welded indices with, per triangle, its polygon, tangent-space slot
offset and corner numbers within the polygon (the reference's ``vert_num``).
Output: one tangent space per polygon corner slot.

Cached on disk (``cache=True``), like :mod:`bakery.ops._kernels`; ``error_model="numpy"``
so a float division by zero gives IEEE infinities or NaN, as in C, not an exception.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

F0 = np.float32(0.0)
F1 = np.float32(1.0)
FHALF = np.float32(0.5)
FLT_MIN = np.float32(1.17549435e-38)

MARK_DEGENERATE = 1
QUAD_ONE_DEGEN_TRI = 2
GROUP_WITH_ANY = 4
ORIENT_PRESERVING = 8


@njit(cache=True, error_model="numpy")
def _not_zero(x):
    return abs(x) > FLT_MIN


@njit(cache=True, error_model="numpy")
def _dot(ax, ay, az, bx, by, bz):
    return ax * bx + ay * by + az * bz


@njit(cache=True, error_model="numpy")
def _normalize(x, y, z):
    """The reference's ``Normalize``: scale by ``1 / sqrtf(|v|^2)`` (only if not zero)."""
    if _not_zero(x) or _not_zero(y) or _not_zero(z):
        s = F1 / np.sqrt(x * x + y * y + z * z)
        return s * x, s * y, s * z
    return x, y, z


@njit(cache=True, error_model="numpy")
def _get_edge(tri, f, i0, i1):
    """``GetEdge``: the edge number of (i0, i1) in triangle f and its two ends in winding order."""
    a, b, c = tri[f, 0], tri[f, 1], tri[f, 2]
    if a == i0 or a == i1:
        if b == i0 or b == i1:
            return 0, a, b
        return 2, c, a
    return 1, b, c


@njit(cache=True, error_model="numpy")
def pair_edges(tri, edges):
    """``BuildNeighborsFast``'s pairing over the edges as :func:`sort_edges` leaves them
    (rows: low, high, triangle): each edge pairs with the first of the following rows with
    the same two indices, wound the other way, whose triangle edge is still unpaired."""
    n = tri.shape[0]
    neighbours = np.empty((n, 3), np.int64)
    neighbours[:] = -1
    m = edges.shape[0]
    for i in range(m):
        lo, hi, f = edges[i, 0], edges[i, 1], edges[i, 2]
        k, a0, a1 = _get_edge(tri, f, lo, hi)
        if neighbours[f, k] != -1:
            continue
        j = i + 1
        while j < m and edges[j, 0] == lo and edges[j, 1] == hi:
            g = edges[j, 2]
            k2, b1, b0 = _get_edge(tri, g, lo, hi)
            if a0 == b0 and a1 == b1 and neighbours[g, k2] == -1:
                neighbours[f, k] = g
                neighbours[g, k2] = f
                break
            j += 1
    return neighbours


@njit(cache=True, error_model="numpy")
def _corner_of(tri, f, vert):
    if tri[f, 0] == vert:
        return 0
    if tri[f, 1] == vert:
        return 1
    return 2


@njit(cache=True, inline="always", error_model="numpy")
def _push_neighbours(stack, top, neighbours, f, i):
    """Push the two neighbours of triangle f around its corner i, the right one first, so
    that the left one is visited first, as ``AssignRecur`` recurses left then right."""
    right = neighbours[f, i - 1 if i > 0 else 2]
    left = neighbours[f, i]
    if right >= 0:
        stack[top] = right
        top += 1
    if left >= 0:
        stack[top] = left
        top += 1
    return top


@njit(cache=True, error_model="numpy")
def build_groups(tri, flags, neighbours):
    """``Build4RuleGroups`` with ``AssignRecur`` as an explicit stack (same visiting order).

    Returns the per-corner group ``(T, 3)`` (-1: none), each group's vertex, orientation,
    and its triangles as ranges of one buffer.
    """
    n = tri.shape[0]
    assigned = np.empty((n, 3), np.int64)
    assigned[:] = -1
    g_vert = np.empty(3 * n, np.int64)
    g_orient = np.empty(3 * n, np.bool_)
    g_start = np.empty(3 * n + 1, np.int64)
    members = np.empty(3 * n, np.int64)
    stack = np.empty(3 * n + 2, np.int64)
    n_groups = 0
    offset = 0
    for f in range(n):
        for i in range(3):
            if (flags[f] & GROUP_WITH_ANY) != 0 or assigned[f, i] != -1:
                continue
            g = n_groups
            n_groups += 1
            vert = tri[f, i]
            orient = (flags[f] & ORIENT_PRESERVING) != 0
            g_vert[g] = vert
            g_orient[g] = orient
            g_start[g] = offset
            assigned[f, i] = g
            members[offset] = f
            count = 1
            top = _push_neighbours(stack, 0, neighbours, f, i)
            while top > 0:
                top -= 1
                t = stack[top]
                c = _corner_of(tri, t, vert)
                if assigned[t, c] != -1:
                    continue
                # the first group to reach a group-with-anything triangle sets its side
                if ((flags[t] & GROUP_WITH_ANY) != 0 and assigned[t, 0] == -1
                        and assigned[t, 1] == -1 and assigned[t, 2] == -1):
                    flags[t] &= ~ORIENT_PRESERVING
                    if orient:
                        flags[t] |= ORIENT_PRESERVING
                if ((flags[t] & ORIENT_PRESERVING) != 0) != orient:
                    continue
                members[offset + count] = t
                count += 1
                assigned[t, c] = g
                top = _push_neighbours(stack, top, neighbours, t, c)
            offset += count
    g_start[n_groups] = offset
    return assigned, g_vert[:n_groups], g_orient[:n_groups], g_start[:n_groups + 1], members


@njit(cache=True, error_model="numpy")
def _project3(nx, ny, nz, vx, vy, vz):
    """``normalize(v - (n.v) n)`` as the reference spells it, on scalars."""
    d = _dot(nx, ny, nz, vx, vy, vz)
    return _normalize(vx - d * nx, vy - d * ny, vz - d * nz)


@njit(cache=True, inline="always", error_model="numpy")
def _eval_tspace(sub, count, pos, nrm, tri, flags, v_os, v_ot, mag_s, mag_t, vert, out):
    """``EvalTspace``: the angle-weighted mean of a subgroup's face derivatives at ``vert``.

    ``out`` gets (vOs.xyz, fMagS, vOt.xyz, fMagT)."""
    rsx, rsy, rsz = F0, F0, F0
    rtx, rty, rtz = F0, F0, F0
    res_ms, res_mt, angle_sum = F0, F0, F0
    for s in range(count):
        f = sub[s]
        if (flags[f] & GROUP_WITH_ANY) != 0:
            continue
        i = _corner_of(tri, f, vert)
        index = tri[f, i]
        nx, ny, nz = nrm[index, 0], nrm[index, 1], nrm[index, 2]
        osx, osy, osz = _project3(nx, ny, nz, v_os[f, 0], v_os[f, 1], v_os[f, 2])
        otx, oty, otz = _project3(nx, ny, nz, v_ot[f, 0], v_ot[f, 1], v_ot[f, 2])
        i2 = tri[f, i + 1 if i < 2 else 0]
        i1 = tri[f, i]
        i0 = tri[f, i - 1 if i > 0 else 2]
        ax, ay, az = _project3(nx, ny, nz, pos[i0, 0] - pos[i1, 0], pos[i0, 1] - pos[i1, 1],
                               pos[i0, 2] - pos[i1, 2])
        bx, by, bz = _project3(nx, ny, nz, pos[i2, 0] - pos[i1, 0], pos[i2, 1] - pos[i1, 1],
                               pos[i2, 2] - pos[i1, 2])
        cos = _dot(ax, ay, az, bx, by, bz)
        cos = F1 if cos > F1 else (-F1 if cos < -F1 else cos)
        angle = np.float32(math.acos(np.float64(cos)))
        rsx, rsy, rsz = rsx + angle * osx, rsy + angle * osy, rsz + angle * osz
        rtx, rty, rtz = rtx + angle * otx, rty + angle * oty, rtz + angle * otz
        res_ms += angle * mag_s[f]
        res_mt += angle * mag_t[f]
        angle_sum += angle
    rsx, rsy, rsz = _normalize(rsx, rsy, rsz)
    rtx, rty, rtz = _normalize(rtx, rty, rtz)
    if angle_sum > F0:
        res_ms /= angle_sum
        res_mt /= angle_sum
    out[0], out[1], out[2], out[3] = rsx, rsy, rsz, res_ms
    out[4], out[5], out[6], out[7] = rtx, rty, rtz, res_mt


@njit(cache=True, error_model="numpy")
def generate_tspaces(n_slots, pos, nrm, tri, flags, org, offs, vert_num, v_os, v_ot,
                     mag_s, mag_t, assigned, g_vert, g_orient, g_start, members):
    """``GenerateTSpaces`` (threshold 180 degrees, ``fThresCos = -1``): per group, subgroups
    of triangles, one tangent space each, written to the corner slots (quads' shared corners
    averaged with ``AvgTSpace``). Returns spaces ``(S, 8)``, counters and orientations.

    Each member's projected derivatives are computed once per group (the reference
    recomputes them per pair, with the same operations, so the values are the same)."""
    thres_cos = -F1
    ts = np.empty((n_slots, 8), np.float32)
    ts[:] = 0
    for s in range(n_slots):
        ts[s, 0] = F1
        ts[s, 3] = F1
        ts[s, 5] = F1
        ts[s, 7] = F1
    counter = np.empty(n_slots, np.int64)
    counter[:] = 0
    orient_out = np.empty(n_slots, np.bool_)
    orient_out[:] = False
    n_groups = g_vert.shape[0]
    m_max = 1
    for g in range(n_groups):
        m_max = max(m_max, g_start[g + 1] - g_start[g])
    proj = np.empty((m_max, 6), np.float32)
    # the subgroups' sorted member lists, one after another (grown when needed: a group has
    # one subgroup unless two derivatives are exactly opposite)
    sub_buf = np.empty(4 * m_max, np.int64)
    sub_start = np.empty(m_max + 1, np.int64)
    sub_start[:] = 0
    sub_sizes = np.empty(m_max, np.int64)
    sub_sizes[:] = 0
    sub_spaces = np.empty((m_max, 8), np.float32)
    tmp = np.empty(m_max, np.int64)
    cur = np.empty(8, np.float32)
    for g in range(n_groups):
        lo, hi = g_start[g], g_start[g + 1]
        m = hi - lo
        vert = g_vert[g]
        nx, ny, nz = nrm[vert, 0], nrm[vert, 1], nrm[vert, 2]
        for jj in range(m):
            t = members[lo + jj]
            proj[jj, 0], proj[jj, 1], proj[jj, 2] = _project3(nx, ny, nz, v_os[t, 0],
                                                              v_os[t, 1], v_os[t, 2])
            proj[jj, 3], proj[jj, 4], proj[jj, 5] = _project3(nx, ny, nz, v_ot[t, 0],
                                                              v_ot[t, 1], v_ot[t, 2])
        n_sub = 0
        for ii in range(m):
            f = members[lo + ii]
            if assigned[f, 0] == g:
                index = 0
            elif assigned[f, 1] == g:
                index = 1
            else:
                index = 2
            count = 0
            for jj in range(m):
                t = members[lo + jj]
                any_ = ((flags[f] | flags[t]) & GROUP_WITH_ANY) != 0
                same = org[f] == org[t]
                cos_s = _dot(proj[ii, 0], proj[ii, 1], proj[ii, 2],
                             proj[jj, 0], proj[jj, 1], proj[jj, 2])
                cos_t = _dot(proj[ii, 3], proj[ii, 4], proj[ii, 5],
                             proj[jj, 3], proj[jj, 4], proj[jj, 5])
                if any_ or same or (cos_s > thres_cos and cos_t > thres_cos):
                    # insertion into the sorted list (the reference sorts after)
                    k = count
                    while k > 0 and tmp[k - 1] > t:
                        tmp[k] = tmp[k - 1]
                        k -= 1
                    tmp[k] = t
                    count += 1
            found = -1
            for s in range(n_sub):
                if sub_sizes[s] == count:
                    same_list = True
                    base = sub_start[s]
                    for k in range(count):
                        if sub_buf[base + k] != tmp[k]:
                            same_list = False
                            break
                    if same_list:
                        found = s
                        break
            if found < 0:
                found = n_sub
                sub_sizes[n_sub] = count
                base = sub_start[n_sub]
                if base + count > sub_buf.shape[0]:
                    grown = np.empty(2 * sub_buf.shape[0] + count, np.int64)
                    for k in range(base):
                        grown[k] = sub_buf[k]
                    sub_buf = grown
                for k in range(count):
                    sub_buf[base + k] = tmp[k]
                sub_start[n_sub + 1] = base + count
                _eval_tspace(tmp, count, pos, nrm, tri, flags, v_os, v_ot, mag_s, mag_t, vert,
                             cur)
                for k in range(8):
                    sub_spaces[n_sub, k] = cur[k]
                n_sub += 1
            slot = offs[f] + vert_num[f, index]
            if counter[slot] == 1:
                _average(ts[slot], sub_spaces[found])
                counter[slot] = 2
            else:
                for k in range(8):
                    ts[slot, k] = sub_spaces[found, k]
                counter[slot] = 1
            orient_out[slot] = g_orient[g]
    return ts, counter, orient_out


@njit(cache=True, inline="always", error_model="numpy")
def _average(a, b):
    """``AvgTSpace`` into ``a``: kept as it is when both are equal, else the normalised sums."""
    if (a[3] == b[3] and a[7] == b[7] and a[0] == b[0] and a[1] == b[1] and a[2] == b[2]
            and a[4] == b[4] and a[5] == b[5] and a[6] == b[6]):
        return
    a[3] = FHALF * (a[3] + b[3])
    a[7] = FHALF * (a[7] + b[7])
    a[0], a[1], a[2] = _normalize(a[0] + b[0], a[1] + b[1], a[2] + b[2])
    a[4], a[5], a[6] = _normalize(a[4] + b[4], a[5] + b[5], a[6] + b[6])


@njit(cache=True, error_model="numpy")
def degen_epilogue(ts, counter, orient, tri_all, flags_all, offs_all, vert_num_all, org_all,
                   n_good, corner_pos):
    """``DegenEpilogue``: a degenerate triangle's corners copy the space of the first good
    corner with the same welded vertex; a quad with one good triangle copies the space of
    the corner at the same position into its missing corner. ``corner_pos`` ``(P, 4, 3)``."""
    n_all = tri_all.shape[0]
    n_vert = 0
    for t in range(n_all):
        for i in range(3):
            n_vert = max(n_vert, tri_all[t, i] + 1)
    first = np.empty(n_vert, np.int64)
    first[:] = -1
    for j in range(3 * n_good - 1, -1, -1):
        first[tri_all[j // 3, j % 3]] = j
    for t in range(n_good, n_all):
        if (flags_all[t] & QUAD_ONE_DEGEN_TRI) != 0:
            continue
        for i in range(3):
            j = first[tri_all[t, i]]
            if j >= 0:
                src = offs_all[j // 3] + vert_num_all[j // 3, j % 3]
                dst = offs_all[t] + vert_num_all[t, i]
                for k in range(8):
                    ts[dst, k] = ts[src, k]
                counter[dst] = counter[src]
                orient[dst] = orient[src]
    for t in range(n_good):
        if (flags_all[t] & QUAD_ONE_DEGEN_TRI) == 0:
            continue
        bits = (1 << vert_num_all[t, 0]) | (1 << vert_num_all[t, 1]) | (1 << vert_num_all[t, 2])
        missing = 0
        if (bits & 2) == 0:
            missing = 1
        elif (bits & 4) == 0:
            missing = 2
        elif (bits & 8) == 0:
            missing = 3
        p = org_all[t]
        for i in range(3):
            v = vert_num_all[t, i]
            if (corner_pos[p, v, 0] == corner_pos[p, missing, 0]
                    and corner_pos[p, v, 1] == corner_pos[p, missing, 1]
                    and corner_pos[p, v, 2] == corner_pos[p, missing, 2]):
                dst = offs_all[t] + missing
                src = offs_all[t] + v
                for k in range(8):
                    ts[dst, k] = ts[src, k]
                counter[dst] = counter[src]
                orient[dst] = orient[src]
                break


# --- the reference's welding and edge sorting, replicated so index values and orders match

_CELLS = 2048


@njit(cache=True, error_model="numpy")
def _grid_cell(lo, hi, value):
    """``FindGridCell``: float32 cell of ``value`` in [lo, hi]; NaN (an empty range) is 0,
    as the C cast gives INT_MIN on x86 and the clamp makes it 0."""
    x = np.float32(_CELLS) * ((value - lo) / (hi - lo))
    if np.isnan(x):
        return 0
    if x >= np.float32(_CELLS):
        return _CELLS - 1
    i = int(x)
    return max(i, 0)


@njit(cache=True, error_model="numpy")
def weld_corners(corners, pos, nrm, tex):
    """``GenerateSharedVerticesIndexList`` on the flat triangle list of corner codes
    (``4 face + corner``), in place: each corner becomes the code of the first corner with
    the same position, normal and UV in the order the reference's hash grid and
    ``MergeVertsFast`` partitioning visit them."""
    m = corners.shape[0]
    lo = pos[corners[0]].copy()
    hi = lo.copy()
    for i in range(1, m):
        p = pos[corners[i]]
        for c in range(3):
            if lo[c] > p[c]:
                lo[c] = p[c]
            elif hi[c] < p[c]:
                hi[c] = p[c]
    dx, dy, dz = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
    ch = 0
    if dy > dx and dy > dz:
        ch = 1
    elif dz > dx:
        ch = 2
    f_min, f_max = lo[ch], hi[ch]
    count = np.empty(_CELLS, np.int64)
    count[:] = 0
    cells = np.empty(m, np.int64)
    for i in range(m):
        cells[i] = _grid_cell(f_min, f_max, pos[corners[i], ch])
        count[cells[i]] += 1
    offsets = np.empty(_CELLS, np.int64)
    offsets[:] = 0
    for k in range(1, _CELLS):
        offsets[k] = offsets[k - 1] + count[k - 1]
    table = np.empty(m, np.int64)
    fill = np.empty(_CELLS, np.int64)
    fill[:] = 0
    for i in range(m):
        k = cells[i]
        table[offsets[k] + fill[k]] = i
        fill[k] += 1
    tmp_p = np.empty((m, 3), np.float32)
    tmp_i = np.empty(m, np.int64)
    stack = np.empty((2 * m + 64, 2), np.int64)
    for k in range(_CELLS):
        n = count[k]
        if n < 2:
            continue
        for e in range(n):
            i = table[offsets[k] + e]
            for c in range(3):
                tmp_p[e, c] = pos[corners[i], c]
            tmp_i[e] = i
        top = 0
        stack[0, 0], stack[0, 1] = 0, n - 1
        top = 1
        while top > 0:
            top -= 1
            left, right = stack[top, 0], stack[top, 1]
            top = _merge_step(corners, pos, nrm, tex, tmp_p, tmp_i, left, right, stack, top)
    return corners


@njit(cache=True, inline="always", error_model="numpy")
def _merge_step(corners, pos, nrm, tex, tmp_p, tmp_i, left, right, stack, top):
    """One call of ``MergeVertsFast``: weld a leaf, or split the range and push both halves."""
    x0 = x1 = tmp_p[left, 0]
    y0 = y1 = tmp_p[left, 1]
    z0 = z1 = tmp_p[left, 2]
    for j in range(left + 1, right + 1):
        x, y, z = tmp_p[j, 0], tmp_p[j, 1], tmp_p[j, 2]
        if x0 > x:
            x0 = x
        if x1 < x:
            x1 = x
        if y0 > y:
            y0 = y
        if y1 < y:
            y1 = y
        if z0 > z:
            z0 = z
        if z1 < z:
            z1 = z
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    ch = 0
    lo_c, hi_c = x0, x1
    if dy > dx and dy > dz:
        ch = 1
        lo_c, hi_c = y0, y1
    elif dz > dx:
        ch = 2
        lo_c, hi_c = z0, z1
    sep = FHALF * (hi_c + lo_c)
    if not np.isfinite(sep):
        return top
    if sep >= hi_c or sep <= lo_c:
        for j in range(left, right + 1):
            i = tmp_i[j]
            a = corners[i]
            for j2 in range(left, j):
                b = corners[tmp_i[j2]]
                if (pos[a, 0] == pos[b, 0] and pos[a, 1] == pos[b, 1] and pos[a, 2] == pos[b, 2]
                        and nrm[a, 0] == nrm[b, 0] and nrm[a, 1] == nrm[b, 1]
                        and nrm[a, 2] == nrm[b, 2]
                        and tex[a, 0] == tex[b, 0] and tex[a, 1] == tex[b, 1]):
                    corners[i] = b
                    break
        return top
    il, ir = left, right
    while il < ir:
        ready_l = False
        ready_r = False
        while not ready_l and il < ir:
            ready_l = not (tmp_p[il, ch] < sep)
            if not ready_l:
                il += 1
        while not ready_r and il < ir:
            ready_r = tmp_p[ir, ch] < sep
            if not ready_r:
                ir -= 1
        if ready_l and ready_r:
            for c in range(3):
                tmp_p[il, c], tmp_p[ir, c] = tmp_p[ir, c], tmp_p[il, c]
            tmp_i[il], tmp_i[ir] = tmp_i[ir], tmp_i[il]
            il += 1
            ir -= 1
    if il == ir:
        if tmp_p[ir, ch] < sep:
            il += 1
        else:
            ir -= 1
    if left < ir:
        stack[top, 0], stack[top, 1] = left, ir
        top += 1
    if il < right:
        stack[top, 0], stack[top, 1] = il, right
        top += 1
    return top


_SEED = 39871946
_MASK = 0xFFFFFFFF


@njit(cache=True, error_model="numpy")
def _quicksort_edges(edges, left, right, ch, stack):
    """``QuickSortEdges`` on ``edges[:, ch]`` over [left, right], with the reference's
    pseudo-random pivots from its seed (an unstable sort: the order of equal keys is the
    reference's)."""
    stack[0, 0], stack[0, 1], stack[0, 2] = left, right, _SEED
    top = 1
    while top > 0:
        top -= 1
        lo, hi, s = stack[top, 0], stack[top, 1], stack[top, 2]
        n = hi - lo + 1
        if n < 2:
            continue
        if n == 2:
            if edges[lo, ch] > edges[hi, ch]:
                for c in range(3):
                    edges[lo, c], edges[hi, c] = edges[hi, c], edges[lo, c]
            continue
        t = s & 31
        # x86 masks a shift count of 32 to 0, so (s >> 32) is s there
        t = ((s << t) & _MASK) | (s >> ((32 - t) & 31))
        s = (s + t + 3) & _MASK
        il, ir = lo, hi
        mid = edges[(s % n) + il, ch]
        while True:
            while edges[il, ch] < mid:
                il += 1
            while edges[ir, ch] > mid:
                ir -= 1
            if il <= ir:
                for c in range(3):
                    edges[il, c], edges[ir, c] = edges[ir, c], edges[il, c]
                il += 1
                ir -= 1
            if not (il <= ir):
                break
        if lo < ir:
            stack[top, 0], stack[top, 1], stack[top, 2] = lo, ir, s
            top += 1
        if il < hi:
            stack[top, 0], stack[top, 1], stack[top, 2] = il, hi, s
            top += 1


@njit(cache=True, error_model="numpy")
def sort_edges(edges):
    """``BuildNeighborsFast``'s three sorts of (low, high, triangle) rows, in place: by low;
    then by high within each run of equal low; then by triangle within each run of equal
    (low, high). As in the reference, the last run is left out of each sub-sort."""
    m = edges.shape[0]
    stack = np.empty((2 * m + 64, 3), np.int64)
    if m == 0:
        return edges
    # ch a loop variable, never a constant: numba compiles the helper once (for int64),
    # not once per constant argument
    for ch in range(3):
        if ch == 0:
            _quicksort_edges(edges, ch, m - 1, ch, stack)
            continue
        start = 0
        for i in range(1, m):
            if edges[start, 0] != edges[i, 0] or (ch == 2 and edges[start, 1] != edges[i, 1]):
                _quicksort_edges(edges, start, i - 1, ch, stack)
                start = i
    return edges


# --- the steps in numpy: elementwise float32 arithmetic in the reference's order, exact as
# the compiled loops would be, and nothing for numba to compile

def _not_zero_np(x):
    return np.abs(x) > FLT_MIN


def _pairs(org):
    """The first triangles ``t`` of the quads' two halves (``org[t] == org[t + 1]``): a
    polygon gives at most two triangles, side by side, so the pairs never overlap (the
    reference's walk ``t += 2`` after a pair finds exactly these)."""
    return np.flatnonzero(org[:-1] == org[1:])


def degen_prologue(pos, tri, org):
    """Mark degenerate triangles (two equal positions), flag quads with exactly one good
    half, and order the good triangles first, keeping their order (``DegenPrologue``).
    Returns the order and the flags (int64) in it, and the number of good triangles."""
    p = pos[tri]                                              # (T, 3, 3)
    same = ((p[:, 0] == p[:, 1]).all(axis=1) | (p[:, 0] == p[:, 2]).all(axis=1)
            | (p[:, 1] == p[:, 2]).all(axis=1))
    flags = np.where(same, MARK_DEGENERATE, 0).astype(np.int64)
    t = _pairs(org)
    one = t[same[t] != same[t + 1]]
    flags[one] |= QUAD_ONE_DEGEN_TRI
    flags[one + 1] |= QUAD_ONE_DEGEN_TRI
    order = np.argsort(same, kind="stable")
    return order, flags[order], int(len(tri) - np.count_nonzero(same))


def tri_info(pos, tex, tri, flags, org):
    """``InitTriInfo``'s first-order derivatives, flags (in place) and the quads' forced
    orientation, on the good triangles ``tri``. Returns vOs, vOt ``(T, 3)`` and fMagS,
    fMagT ``(T,)``, float32."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    t21x = tex[b, 0] - tex[a, 0]
    t21y = tex[b, 1] - tex[a, 1]
    t31x = tex[c, 0] - tex[a, 0]
    t31y = tex[c, 1] - tex[a, 1]
    d1 = pos[b] - pos[a]
    d2 = pos[c] - pos[a]
    area = t21x * t31y - t21y * t31x
    v_os = t31y[:, None] * d1 - t21y[:, None] * d2
    v_ot = (-t31x)[:, None] * d1 + t21x[:, None] * d2
    flags |= GROUP_WITH_ANY
    flags[area > F0] |= ORIENT_PRESERVING
    live = _not_zero_np(area)
    abs_area = np.where(live, np.abs(area), F1)
    len_os = np.sqrt((v_os[:, 0] * v_os[:, 0] + v_os[:, 1] * v_os[:, 1]) + v_os[:, 2] * v_os[:, 2])
    len_ot = np.sqrt((v_ot[:, 0] * v_ot[:, 0] + v_ot[:, 1] * v_ot[:, 1]) + v_ot[:, 2] * v_ot[:, 2])
    s = np.where((flags & ORIENT_PRESERVING) != 0, F1, -F1)
    for v, length in ((v_os, len_os), (v_ot, len_ot)):
        ok = live & _not_zero_np(length)
        k = s / np.where(ok, length, F1)
        v *= k[:, None]
        v[~ok] = F0
    mag_s = np.where(live, len_os / abs_area, F0)
    mag_t = np.where(live, len_ot / abs_area, F0)
    flags[live & _not_zero_np(mag_s) & _not_zero_np(mag_t)] &= ~GROUP_WITH_ANY
    # force otherwise healthy quads to one orientation
    t = _pairs(org)
    healthy = ((flags[t] | flags[t + 1]) & MARK_DEGENERATE) == 0
    differ = ((flags[t] ^ flags[t + 1]) & ORIENT_PRESERVING) != 0
    t = t[healthy & differ]
    first = ((flags[t + 1] & GROUP_WITH_ANY) != 0) | (np.abs(area[t]) >= np.abs(area[t + 1]))
    t0 = np.where(first, t, t + 1)
    t1 = np.where(first, t + 1, t)
    flags[t1] = (flags[t1] & ~ORIENT_PRESERVING) | (flags[t0] & ORIENT_PRESERVING)
    return v_os, v_ot, mag_s, mag_t


def tangent_spaces(corners, pos, nrm, tex, org, vert_num, corner_pos):
    """Everything MikkTSpace computes: the weld (:func:`weld_corners`, on ``corners``, the
    flat triangle list of corner codes ``4 polygon + corner``, in place),
    ``DegenPrologue``, triangle info, neighbours, groups, spaces and the degenerate
    triangles' copies.

    ``pos``, ``nrm``, ``tex``: per corner code, float32; ``org``, ``vert_num`` ``(T,)``,
    ``(T, 3)``: each triangle's polygon and corner numbers; ``corner_pos`` ``(P, 4, 3)``.
    Returns spaces ``(S, 8)``, counters and orientations per slot, and the good triangles'
    count. Each compiled step is its own leaf kernel: numba compiles a kernel once more
    for every kernel that calls it, so a chain of nested calls compiles seconds longer.
    """
    n_slots = 4 * corner_pos.shape[0]
    tri = weld_corners(corners, pos, nrm, tex).reshape(-1, 3)
    order, flags, n_good = degen_prologue(pos, tri, org)
    tri, org, vert_num = tri[order], org[order], np.ascontiguousarray(vert_num[order])
    good_tri = tri[:n_good].copy()
    good_flags = flags[:n_good].copy()
    good_org = org[:n_good].copy()
    v_os, v_ot, mag_s, mag_t = tri_info(pos, tex, good_tri, good_flags, good_org)
    edges = np.empty((n_good, 3, 3), np.int64)
    after = np.roll(good_tri, -1, axis=1)          # the edge k runs from corner k to k + 1
    edges[..., 0] = np.minimum(good_tri, after)
    edges[..., 1] = np.maximum(good_tri, after)
    edges[..., 2] = np.arange(n_good)[:, None]
    neighbours = pair_edges(good_tri, sort_edges(edges.reshape(-1, 3)))
    assigned, g_vert, g_orient, g_start, members = build_groups(good_tri, good_flags, neighbours)
    offs = 4 * org
    ts, counter, orient = generate_tspaces(n_slots, pos, nrm, good_tri, good_flags, good_org,
                                           offs[:n_good].copy(), vert_num[:n_good].copy(),
                                           v_os, v_ot, mag_s, mag_t, assigned, g_vert, g_orient,
                                           g_start, members)
    flags[:n_good] = good_flags
    degen_epilogue(ts, counter, orient, tri, flags, offs, vert_num, org, n_good, corner_pos)
    return ts, counter, orient, n_good
