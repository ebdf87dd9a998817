"""An independent reference of the sky light S, written from its definition (not from the
kernels): for each pixel, many azimuths, a ray marched in half-pixel steps through the
bilinear terrain for the horizon, then a midpoint quadrature over elevations of
``L(phi, e) max(0, n . d) cos e`` above the horizon, divided by the same for a flat plain.

The normal is the one the definition names: central differences of the heights (in metres).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import map_coordinates


def radiance(model, phi, e, sun):
    """The sky radiance (up to a factor) in azimuth ``phi``, elevation ``e`` (radians)."""
    if model == "uniform":
        return np.ones(np.broadcast(phi, e).shape)
    if model == "overcast":
        return np.broadcast_to(1.0 + 2.0 * np.sin(e), np.broadcast(phi, e).shape)
    saz, salt = math.radians(sun[0]), math.radians(sun[1])
    # the angle between (phi, e) and the sun, from the unit vectors
    dx, dy, dz = np.cos(e) * np.sin(phi), np.cos(e) * np.cos(phi), np.sin(e)
    sx, sy, sz = math.cos(salt) * math.sin(saz), math.cos(salt) * math.cos(saz), math.sin(salt)
    cg = np.clip(dx * sx + dy * sy + dz * sz, -1.0, 1.0)
    gamma = np.arccos(cg)
    zenith_cos = np.sin(e)
    return (0.91 + 10.0 * np.exp(-3.0 * gamma) + 0.45 * cg ** 2) * (
        1.0 - np.exp(-0.32 / zenith_cos))


def horizon_tangents(z_m, dx_m, dy_m, pixels, radius_m, n_az, step_px=0.5):
    """tan of the horizon elevation, (len(pixels), n_az); azimuths (i + 0.5) 2 pi / n_az."""
    rows, cols = z_m.shape
    phi = (np.arange(n_az) + 0.5) * 2.0 * math.pi / n_az
    pr = np.array([p[0] for p in pixels], float)
    pc = np.array([p[1] for p in pixels], float)
    z0 = z_m[pr.astype(int), pc.astype(int)]
    step_m = step_px * min(dx_m, dy_m)
    n = int(radius_m / step_m)
    best = np.full((len(pixels), n_az), -np.inf)
    for k in range(1, n + 1):
        d = k * step_m
        rr = pr[:, None] - d * np.cos(phi)[None, :] / dy_m
        cc = pc[:, None] + d * np.sin(phi)[None, :] / dx_m
        inside = (rr >= 0) & (rr <= rows - 1) & (cc >= 0) & (cc <= cols - 1)
        h = map_coordinates(z_m, [rr.ravel(), cc.ravel()], order=1, mode="nearest")
        t = (h.reshape(rr.shape) - z0[:, None]) / d
        best = np.where(inside & (t > best), t, best)
    return phi, best


def reference_sky(z_m, dx_m, dy_m, pixels, radius_m, model, sun=(315.0, 45.0), n_az=256,
                  n_el=256):
    """S at ``pixels`` (list of (row, col)) of the heights ``z_m`` (metres, no nodata)."""
    phi, tan_h = horizon_tangents(z_m, dx_m, dy_m, pixels, radius_m, n_az)
    r = np.array([p[0] for p in pixels])
    c = np.array([p[1] for p in pixels])
    gx = (z_m[r, c + 1] - z_m[r, c - 1]) / (2.0 * dx_m)
    gy = (z_m[r - 1, c] - z_m[r + 1, c]) / (2.0 * dy_m)
    norm = np.sqrt(1.0 + gx * gx + gy * gy)
    e = (np.arange(n_el) + 0.5) * (math.pi / 2.0) / n_el
    de, dphi = (math.pi / 2.0) / n_el, 2.0 * math.pi / n_az
    lum = radiance(model, phi[:, None], e[None, :], sun)  # (az, el)
    flat = np.sum(lum * np.sin(e)[None, :] * np.cos(e)[None, :]) * de * dphi
    out = np.empty(len(pixels))
    for i in range(len(pixels)):
        ndotd = (np.sin(e)[None, :] - np.cos(e)[None, :]
                 * (gx[i] * np.sin(phi)[:, None] + gy[i] * np.cos(phi)[:, None])) / norm[i]
        seen = np.tan(e)[None, :] > tan_h[i][:, None]
        out[i] = np.sum(np.where(seen, lum * np.maximum(ndotd, 0.0), 0.0)
                        * np.cos(e)[None, :]) * de * dphi / flat
    return out
