"""Analytic height fields with exact normals, shared by tests and benchmarks.

All fields are functions of UV (u right, v up, CONVENTIONS.md section 1),
sampled at texel centres u = (x + 0.5) / W, v = 1 - (y + 0.5) / H.
"""

from __future__ import annotations

import numpy as np


def texel_uv(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    u = (np.arange(w, dtype=np.float64) + 0.5) / w
    v = 1.0 - (np.arange(h, dtype=np.float64) + 0.5) / h
    return np.broadcast_to(u[None, :], (h, w)), np.broadcast_to(v[:, None], (h, w))


def sines(h: int, w: int, *, amp=0.05, fu=3, fv=2):
    """Periodic field amp * sin(2 pi fu u) * cos(2 pi fv v) and its exact UV gradient."""
    u, v = texel_uv(h, w)
    su, cu = np.sin(2 * np.pi * fu * u), np.cos(2 * np.pi * fu * u)
    sv, cv = np.sin(2 * np.pi * fv * v), np.cos(2 * np.pi * fv * v)
    hgt = amp * su * cv
    dhdu = amp * 2 * np.pi * fu * cu * cv
    dhdv = -amp * 2 * np.pi * fv * su * sv
    return hgt, dhdu, dhdv


def gaussian(h: int, w: int, *, amp=0.2, sigma=0.12):
    """A Gaussian bump centred at (0.5, 0.5) and its exact UV gradient."""
    u, v = texel_uv(h, w)
    g = amp * np.exp(-((u - 0.5) ** 2 + (v - 0.5) ** 2) / (2 * sigma**2))
    return g, -g * (u - 0.5) / sigma**2, -g * (v - 0.5) / sigma**2


def normals_from_gradient(dhdu, dhdv, scale=1.0, green="opengl") -> np.ndarray:
    """n = normalize(-s dh/du, -s dh/dv, 1) (float32), green flipped for directx."""
    n = np.stack([-scale * dhdu, -scale * dhdv, np.ones_like(dhdu)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    if green == "directx":
        n[..., 1] *= -1
    return n.astype(np.float32)
