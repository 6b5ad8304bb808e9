"""numba kernels of the image-based lighting filters (bakery.ops.ibl), cached on disk.

Each kernel is serial and releases the GIL: :mod:`bakery.ops.ibl` runs it on the cores
through :func:`bakery.ops.parallel.run_blocks`, one block of directions (a row band of a
face, or a slice of the checked directions) at a time, each block writing its own rows of
the output. A direction's result depends on nothing but its own arithmetic, so the bytes
are the same at any thread count.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _lookup(flat, offset, n, dx, dy, dz, out, weight):
    """Add ``weight`` x the seamless bilinear value along (dx, dy, dz) of one padded mip
    (``(6, n + 2, n + 2, C)`` flattened at ``offset``) to ``out``."""
    ax, ay, az = abs(dx), abs(dy), abs(dz)
    if ax >= ay and ax >= az:
        if dx >= 0:
            face, sc, tc, major = 0, -dz, -dy, ax
        else:
            face, sc, tc, major = 1, dz, -dy, ax
    elif ay >= az:
        if dy >= 0:
            face, sc, tc, major = 2, dx, dz, ay
        else:
            face, sc, tc, major = 3, dx, -dz, ay
    else:
        if dz >= 0:
            face, sc, tc, major = 4, dx, -dy, az
        else:
            face, sc, tc, major = 5, -dx, -dy, az
    if major <= 0:
        face, sc, tc, major = 4, 0.0, 0.0, 1.0
    sc = min(max(sc / major, -1.0), 1.0)
    tc = min(max(tc / major, -1.0), 1.0)
    x = (sc + 1.0) * 0.5 * n + 0.5
    y = (tc + 1.0) * 0.5 * n + 0.5
    x0 = min(max(int(math.floor(x)), 0), n)
    y0 = min(max(int(math.floor(y)), 0), n)
    fx = min(max(x - x0, 0.0), 1.0)
    fy = min(max(y - y0, 0.0), 1.0)
    stride = n + 2
    base = offset + (face * stride + y0) * stride + x0
    c = out.shape[0]
    for k in range(c):
        a = flat[base, k] + fx * (flat[base + 1, k] - flat[base, k])
        b = flat[base + stride, k] + fx * (flat[base + stride + 1, k] - flat[base + stride, k])
        out[k] += weight * (a + fy * (b - a))


@njit(cache=True, nogil=True)
def ggx_prefilter(dirs, hammersley, alpha, flat0, flat, offsets, sizes, omega0, out):
    """Filtered importance sampling of the GGX lobe (n = v = r) at each direction.

    For each of the ``M`` Hammersley points a half vector is drawn from GGX(alpha), the
    light direction reflected about it, and the source read at the mip whose texels match
    the sample's solid angle (``0.5 log2(omega_s / omega_p) + 1``, trilinear); the result is
    ``sum L (n.l) / sum (n.l)``. ``flat0`` holds the padded mip 0, ``flat`` the padded mips
    1 .. at ``offsets[1:]`` (``offsets[0]`` unused): the big level is not copied.
    """
    m = hammersley.shape[0]
    n_mips = sizes.shape[0]
    c = out.shape[1]
    a2 = alpha * alpha
    for t in range(dirs.shape[0]):
        nx, ny, nz = dirs[t, 0], dirs[t, 1], dirs[t, 2]
        inv = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz)
        nx, ny, nz = nx * inv, ny * inv, nz * inv
        # an orthonormal frame around n (Frisvad / Duff et al.)
        s = 1.0 if nz >= 0 else -1.0
        a = -1.0 / (s + nz)
        b = nx * ny * a
        tx, ty, tz = 1.0 + s * nx * nx * a, s * b, -s * nx
        bx, by, bz = b, s + ny * ny * a, -ny
        acc = np.zeros(c)
        wsum = 0.0
        for i in range(m):
            u1, u2 = hammersley[i, 0], hammersley[i, 1]
            cos_t = math.sqrt((1.0 - u1) / (1.0 + (a2 - 1.0) * u1))
            sin_t = math.sqrt(max(0.0, 1.0 - cos_t * cos_t))
            phi = 2.0 * math.pi * u2
            hx = tx * sin_t * math.cos(phi) + bx * sin_t * math.sin(phi) + nx * cos_t
            hy = ty * sin_t * math.cos(phi) + by * sin_t * math.sin(phi) + ny * cos_t
            hz = tz * sin_t * math.cos(phi) + bz * sin_t * math.sin(phi) + nz * cos_t
            nh = cos_t
            lx, ly, lz = 2.0 * nh * hx - nx, 2.0 * nh * hy - ny, 2.0 * nh * hz - nz
            nl = lx * nx + ly * ny + lz * nz
            if nl <= 0.0:
                continue
            d = nh * nh * (a2 - 1.0) + 1.0
            pdf = a2 / (math.pi * d * d) / 4.0
            omega_s = 1.0 / (m * pdf + 1e-30)
            lod = 0.5 * math.log2(max(omega_s / omega0, 1e-30)) + 1.0
            lod = min(max(lod, 0.0), n_mips - 1.0)
            lo = int(lod)
            hi = min(lo + 1, n_mips - 1)
            f = lod - lo
            if lo == 0:
                _lookup(flat0, 0, sizes[0], lx, ly, lz, acc, nl * (1.0 - f))
            else:
                _lookup(flat, offsets[lo], sizes[lo], lx, ly, lz, acc, nl * (1.0 - f))
            if f > 0.0:
                if hi == 0:
                    _lookup(flat0, 0, sizes[0], lx, ly, lz, acc, nl * f)
                else:
                    _lookup(flat, offsets[hi], sizes[hi], lx, ly, lz, acc, nl * f)
            wsum += nl
        for k in range(c):
            out[t, k] = acc[k] / wsum if wsum > 0 else 0.0


@njit(cache=True, nogil=True)
def lobe_sum(dirs, texel_dirs, radiance_omega, alpha, kind, out, norm):
    """Exactly, for each direction n: ``sum_j L_j omega_j K_n(l_j)`` and ``sum_j omega_j
    K_n(l_j)`` over the given source texels (unit ``texel_dirs``), float64.

    ``kind`` 0: GGX, K = D(h) max(n.l, 0), h = normalize(n + l); 1: clamped cosine,
    K = max(n.l, 0). ``radiance_omega`` holds L_j omega_j per channel and omega_j last.
    """
    a2 = alpha * alpha
    c = out.shape[1]
    for t in range(dirs.shape[0]):
        nx, ny, nz = dirs[t, 0], dirs[t, 1], dirs[t, 2]
        inv = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz)
        nx, ny, nz = nx * inv, ny * inv, nz * inv
        acc = np.zeros(c)
        wsum = 0.0
        for j in range(texel_dirs.shape[0]):
            lx, ly, lz = texel_dirs[j, 0], texel_dirs[j, 1], texel_dirs[j, 2]
            nl = nx * lx + ny * ly + nz * lz
            if nl <= 0.0:
                continue
            if kind == 0:
                hx, hy, hz = nx + lx, ny + ly, nz + lz
                hn = math.sqrt(hx * hx + hy * hy + hz * hz)
                nh = (hx * nx + hy * ny + hz * nz) / hn
                d = nh * nh * (a2 - 1.0) + 1.0
                k = a2 / (math.pi * d * d) * nl
            else:
                k = nl
            for ch in range(c):
                acc[ch] += radiance_omega[j, ch] * k
            wsum += radiance_omega[j, c] * k
        for ch in range(c):
            out[t, ch] = acc[ch]
        norm[t] = wsum


@njit(cache=True, nogil=True)
def ggx_reference(faces, omega, dirs, alpha, acc, norm):
    """The brute-force GGX sums at unit ``dirs`` ``(3, D)`` (x, y, z rows), each of its own
    ``alpha`` ``(D,)``, over every texel j of the cube ``faces`` ``(6, n, n, C)`` float32
    (its texel directions computed here, by the table of docs/conventions.md section 6;
    ``omega`` ``(n, n)`` the solid angle of a face's texels):
    ``acc[ch, t] += sum_j L_j,ch omega_j K_t(l_j)``, ``norm[t] += sum_j omega_j K_t(l_j)``,
    float64, with ``K = max(n.l, 0) / (nh^2 (a^2 - 1) + 1)^2`` (D(h) n.l up to the constant
    a^2 / pi, which the ratio acc / norm cancels) and ``nh^2 = (1 + n.l) / 2`` (h halfway
    between unit n and l). Texels outer, directions inner: the source is read once a call,
    and each direction sums the texels in the same order whatever the block."""
    n = faces.shape[1]
    c = faces.shape[3]
    m = dirs.shape[1]
    a2m1 = np.empty(m)
    for t in range(m):
        a2m1[t] = alpha[t] * alpha[t] - 1.0
    k = np.empty(m)
    for f in range(6):
        for y in range(n):
            tc = 2.0 * (y + 0.5) / n - 1.0
            for x in range(n):
                sc = 2.0 * (x + 0.5) / n - 1.0
                if f == 0:
                    lx, ly, lz = 1.0, -tc, -sc
                elif f == 1:
                    lx, ly, lz = -1.0, -tc, sc
                elif f == 2:
                    lx, ly, lz = sc, 1.0, tc
                elif f == 3:
                    lx, ly, lz = sc, -1.0, -tc
                elif f == 4:
                    lx, ly, lz = sc, -tc, 1.0
                else:
                    lx, ly, lz = -sc, -tc, -1.0
                inv = 1.0 / math.sqrt(lx * lx + ly * ly + lz * lz)
                lx, ly, lz = lx * inv, ly * inv, lz * inv
                w = omega[y, x]
                for t in range(m):
                    nl = max(dirs[0, t] * lx + dirs[1, t] * ly + dirs[2, t] * lz, 0.0)
                    d = 0.5 * (1.0 + nl) * a2m1[t] + 1.0
                    k[t] = w * nl / (d * d)
                for ch in range(c):
                    value = faces[f, y, x, ch]
                    for t in range(m):
                        acc[ch, t] += value * k[t]
                for t in range(m):
                    norm[t] += k[t]
