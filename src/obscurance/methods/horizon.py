"""Horizon-based obscurance of a heightfield.

For a surface point :math:`P` with unit normal :math:`n`, the obscurance of
Zhukov et al. (as used by A. V. Smal, *Illumination model for landscapes*) is

.. math::

    W(P) = \\frac{1}{\\pi} \\int_{\\omega \\cdot n > 0}
           \\rho(L(P, \\omega))\\, (\\omega \\cdot n)\\, d\\omega,
    \\qquad \\rho(L) = 1 - e^{-k L},

where :math:`L` is the 3-D distance from :math:`P` to the first intersection
of the ray :math:`\\omega` with the terrain (:math:`L = \\infty`,
:math:`\\rho = 1`, when the ray is unobstructed within the search radius).
A plane gives :math:`W = 1`; :math:`W` increases with :math:`k`; the limit
:math:`k \\to 0` is the sky-view factor in the projected-solid-angle
(cosine-weighted) sense.

Discretisation
--------------
* **Azimuths.** ``directions`` azimuths :math:`\\varphi_a = 2\\pi a/N`,
  the first one north (towards decreasing row index), clockwise (the second
  one is east of north, towards increasing column index when ``N = 4``).
  Ground unit vector :math:`h = (\\sin\\varphi, \\cos\\varphi)`
  (east, north).
* **Normal.** :math:`n \\propto (-z_x, -z_y, 1)` from the gradient of
  ``dem * z_to_m`` in ground units: central differences, one-sided where a
  neighbour is nodata or outside the array, zero where both are missing.
  Column spacing is ``dx_m[row of P]``, row spacing ``dy_m``.  In azimuth
  :math:`\\varphi` the tangent plane has elevation tangent
  :math:`s = \\nabla z \\cdot h`; rays below it are excluded.
* **Elevation integral.** With :math:`t = \\tan\\alpha` (elevation
  :math:`\\alpha`), :math:`\\omega \\cdot n\\, d\\omega \\propto
  (t - s)/(1 + t^2)^2\\, dt\\, d\\varphi`.  Per azimuth the unobstructed
  weight :math:`T(s) = \\int_s^\\infty (t-s)(1+t^2)^{-2} dt =
  1/2 - s\\pi/4 + s\\arctan(s)/2` and the obscured deficit
  :math:`D = \\int (1 - \\rho) (t-s)(1+t^2)^{-2} dt` are accumulated, and
  :math:`W = 1 - \\sum_a D_a / \\sum_a T_a` (the common factor
  :math:`1/|(-z_x,-z_y,1)|` cancels).  A plane therefore gives exactly 1.
* **Marching.** Along each azimuth the ray is sampled DDA-style: step
  :math:`k` lies exactly on the ray, one whole pixel along the dominant axis
  (ground step :math:`\\ell = \\min(dx/|\\sin\\varphi|, dy/|\\cos\\varphi|)`)
  and the terrain height there is the *linear* interpolation of the two
  pixels straddling the ray along the other axis (bilinear sampling
  restricted to the ray; exact for planes).  Samples with ground distance
  :math:`d_k = k\\ell \\le` ``radius_m`` are used.
* **Horizon records.** The running maximum elevation tangent :math:`B`
  starts at :math:`s`.  When sample :math:`k` (relative height
  :math:`h_k`, tangent :math:`t_k = h_k/d_k`) raises it from :math:`B` to
  :math:`t_k`, the rays with :math:`t \\in (B, t_k]` first hit the terrain
  between samples :math:`k-1` and :math:`k`.  The deficit of that band is
  :math:`e^{-kL}` times its exact (closed-form) weight, with :math:`L` taken
  at the band's mid tangent :math:`t_m = (B + t_k)/2`:
  :math:`L = x\\sqrt{1 + t_m^2}`, :math:`x` the horizontal distance where the
  ray :math:`t_m` crosses the straight terrain segment between samples
  :math:`k-1` and :math:`k` (sample 0 is :math:`P` itself; :math:`x = d_k`
  if sample :math:`k-1` is nodata).  Above the final maximum, :math:`\\rho=1`.
* **Nodata and edges.** Nodata pixels (``valid == False`` or non-finite) are
  "no terrain": a sample touching one never raises the horizon, but marching
  continues past it.  Marching stops at the array edge (rays leaving the data
  are unobstructed).  :math:`W` is NaN at nodata pixels.

Each pixel depends only on pixels within ``radius_m`` (plus one for the
gradient) and on ``dx_m`` of its own row, so windows with the halo from
:func:`horizon_halo_px` reproduce the whole-array result bit for bit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["horizon_halo_px", "horizon_obscurance"]

_SNAP = 1e-9  # minor-axis offsets this close to an integer are snapped to it


def horizon_halo_px(radius_m: float, dx_m_min: float, dy_m: float) -> tuple[int, int]:
    """Pixels (x, y) of context a window needs on each side so that tiled == untiled.

    Parameters
    ----------
    radius_m : float
        Search radius in metres, as passed to :func:`horizon_obscurance`.
    dx_m_min : float
        Smallest ground width of a pixel (column spacing) among the rows of
        the window, in metres.
    dy_m : float
        Ground height of a pixel (row spacing) in metres.

    Returns
    -------
    tuple of int
        ``(halo_x, halo_y)``: columns and rows of context needed on each side.
        A ray never samples further than ``ceil(radius / spacing)`` pixels from
        its origin plus one pixel for the linear interpolation; the gradient
        needs one pixel, which the same margin covers.
    """
    if not (radius_m >= 0 and dx_m_min > 0 and dy_m > 0):
        raise ValueError("radius_m must be >= 0 and cell sizes > 0")
    hx = int(math.ceil(radius_m / dx_m_min)) + 1
    hy = int(math.ceil(radius_m / dy_m)) + 1
    return hx, hy


_NARROW = 0.05  # bands narrower than this (radians) use 2-point Gauss for the weight
_SUB = 0.05  # wider bands are split into sub-bands of at most this many radians
_G2 = 0.5 / math.sqrt(3.0)


@nb.njit(cache=True, inline="always")
def _hit_decay(tm, d_prev, h_prev, d, h, decay):
    """``exp(-decay * L)`` for the ray of elevation tangent ``tm``.

    ``L`` is the 3-D distance to where the ray crosses the straight terrain
    segment between samples ``(d_prev, h_prev)`` and ``(d, h)`` (horizontal
    distance, height relative to P), or to the sample at ``d`` if the previous
    sample is not terrain.
    """
    x = d
    if h_prev > -np.inf:
        f0 = tm * d_prev - h_prev
        if f0 < 0.0:
            f0 = 0.0
        f1 = h - tm * d
        den = f0 + f1
        if f1 >= 0.0 and den > 0.0:
            x = d_prev + (d - d_prev) * (f0 / den)
    return math.exp(-decay * x * math.sqrt(1.0 + tm * tm))


@nb.njit(cache=True, inline="always")
def _band_deficit(t0, t1, s, d_prev, h_prev, d, h, decay):
    """Deficit ``(1 - rho) * weight`` of the ray band ``t in (t0, t1]``.

    The weight is ``int (t - s) / (1 + t^2)^2 dt`` over the band (projected
    solid angle per unit azimuth): 2-point Gauss-Legendre for narrow bands
    (error ~1e-12 relative), closed form otherwise; wide bands are split into
    sub-bands of equal angle, each with its own hit distance.
    """
    dt = t1 - t0
    den = 1.0 + t0 * t1  # tan(a1 - a0) = dt / den
    if den > 0.0 and dt < _NARROW * den:
        tm = 0.5 * (t0 + t1)
        ta = tm - _G2 * dt
        tb = tm + _G2 * dt
        pa = 1.0 + ta * ta
        pb = 1.0 + tb * tb
        dg = 0.5 * dt * ((ta - s) / (pa * pa) + (tb - s) / (pb * pb))
        if not dg > 0.0:
            return 0.0
        if decay == 0.0:
            return dg
        return dg * _hit_decay(tm, d_prev, h_prev, d, h, decay)
    a0 = math.atan(t0)
    dal = math.atan2(dt, den)  # a1 - a0, in (0, pi)
    nsub = int(math.ceil(dal / _SUB))
    step = dal / nsub
    acc = 0.0
    tl = t0
    ql = 1.0 / (1.0 + tl * tl)
    for i in range(nsub):
        tr = t1 if i == nsub - 1 else math.tan(a0 + (i + 1) * step)
        qr = 1.0 / (1.0 + tr * tr)
        dg = 0.5 * (ql - qr) - 0.5 * s * (tr * qr - tl * ql + step)
        if dg > 0.0:
            if decay != 0.0:
                dg *= _hit_decay(0.5 * (tl + tr), d_prev, h_prev, d, h, decay)
            acc += dg
        tl = tr
        ql = qr
    return acc


@nb.njit(cache=True)
def _row_tables(dxr, dy, radius, sin_a, cos_a):
    """Per-direction sample tables for a row with column spacing ``dxr``."""
    nd = sin_a.shape[0]
    kmax = int(math.floor(radius / min(dxr, dy))) + 1
    nk = np.zeros(nd, np.int64)
    i0 = np.zeros((nd, kmax), np.int64)
    j0 = np.zeros((nd, kmax), np.int64)
    i1 = np.zeros((nd, kmax), np.int64)
    j1 = np.zeros((nd, kmax), np.int64)
    wt = np.zeros((nd, kmax), np.float64)
    dist = np.zeros((nd, kmax), np.float64)
    ext = np.zeros((nd, 4), np.int64)  # max extent: up, down, left, right
    for a in range(nd):
        sa = sin_a[a]
        ca = cos_a[a]
        if abs(sa) * dy >= abs(ca) * dxr:  # dominant axis: columns
            step = dxr / abs(sa)
        else:
            step = dy / abs(ca)
        n = int(math.floor(radius / step))
        if n > kmax:
            n = kmax
        nk[a] = n
        for k in range(1, n + 1):
            dk = k * step
            fc = dk * sa / dxr  # column offset (east +)
            fr = -dk * ca / dy  # row offset (north = -)
            rc = math.floor(fc + 0.5)
            rr = math.floor(fr + 0.5)
            if abs(fc - rc) < _SNAP:
                fc = rc
            if abs(fr - rr) < _SNAP:
                fr = rr
            c0 = math.floor(fc)
            r0 = math.floor(fr)
            wc = fc - c0
            wr = fr - r0
            ii0 = int(r0)
            jj0 = int(c0)
            # exactly one of wc, wr is (normally) nonzero; the dominant one is 0
            if wc > 0.0:
                ii1 = ii0
                jj1 = jj0 + 1
                w = wc
            elif wr > 0.0:
                ii1 = ii0 + 1
                jj1 = jj0
                w = wr
            else:
                ii1 = ii0
                jj1 = jj0
                w = 0.0
            i0[a, k - 1] = ii0
            j0[a, k - 1] = jj0
            i1[a, k - 1] = ii1
            j1[a, k - 1] = jj1
            wt[a, k - 1] = w
            dist[a, k - 1] = dk
            ext[a, 0] = max(ext[a, 0], -min(ii0, ii1))
            ext[a, 1] = max(ext[a, 1], max(ii0, ii1))
            ext[a, 2] = max(ext[a, 2], -min(jj0, jj1))
            ext[a, 3] = max(ext[a, 3], max(jj0, jj1))
    return nk, i0, j0, i1, j1, wt, dist, ext


@nb.njit(cache=True, parallel=True, fastmath=False)
def _horizon_kernel(z, dx_m, dy, radius, sin_a, cos_a, decay, out):
    rows, cols = z.shape
    nd = sin_a.shape[0]
    ninf = -np.inf
    paired = nd % 2 == 0  # directions a and a + nd/2 have exactly opposite (sin, cos)
    for r in nb.prange(rows):
        dxr = dx_m[r]
        nk, i0, j0, i1, j1, wt, dist, ext = _row_tables(dxr, dy, radius, sin_a, cos_a)
        gx = np.zeros(cols)
        gy = np.zeros(cols)
        zp = np.empty(cols)
        sv = np.empty(cols)
        bmax = np.empty(cols)
        bold = np.empty(cols)
        bufc = np.empty(cols, np.int64)
        hcur = np.empty(cols)
        hprv = np.empty(cols)
        dsum = np.zeros(cols)
        tsum = np.zeros(cols)
        # gradient (ground units), one-sided at edges / nodata neighbours
        for c in range(cols):
            zc = z[r, c]
            if not zc > ninf:
                zp[c] = np.inf  # no sample ever rises above an invalid P
                continue
            zp[c] = zc
            zl = z[r, c - 1] if c > 0 else ninf
            zr = z[r, c + 1] if c + 1 < cols else ninf
            zu = z[r - 1, c] if r > 0 else ninf
            zd = z[r + 1, c] if r + 1 < rows else ninf
            if zl > ninf and zr > ninf:
                gx[c] = (zr - zl) / (2.0 * dxr)
            elif zr > ninf:
                gx[c] = (zr - zc) / dxr
            elif zl > ninf:
                gx[c] = (zc - zl) / dxr
            if zu > ninf and zd > ninf:
                gy[c] = (zu - zd) / (2.0 * dy)
            elif zu > ninf:
                gy[c] = (zu - zc) / dy
            elif zd > ninf:
                gy[c] = (zc - zd) / dy
        for a in range(nd):
            sa = sin_a[a]
            ca = cos_a[a]
            for c in range(cols):
                s = gx[c] * sa + gy[c] * ca
                sv[c] = s
                bmax[c] = s
                if paired:
                    if a < nd // 2:
                        tsum[c] += 1.0 + s * math.atan(s)  # T(s) + T(-s)
                else:
                    tsum[c] += 0.5 - s * (0.25 * math.pi) + 0.5 * s * math.atan(s)
            d_prev = 0.0
            for k in range(nk[a]):
                ia = r + i0[a, k]
                ib = r + i1[a, k]
                if min(ia, ib) < 0 or max(ia, ib) >= rows:
                    break  # the ray leaves the array; later samples are further out
                ja = j0[a, k]
                jb = j1[a, k]
                # pixels whose ray is still inside the array (a shrinking range)
                clo = max(0, -min(ja, jb))
                chi = min(cols, cols - max(ja, jb))
                if chi <= clo:
                    break
                w = wt[a, k]
                d = dist[a, k]
                invd = 1.0 / d
                za_row = z[ia, clo + ja:chi + ja]
                zb_row = z[ib, clo + jb:chi + jb]
                zp_s = zp[clo:chi]
                hc_s = hcur[clo:chi]
                # vectorised: height on the ray (linear interpolation) relative to P
                for i in range(chi - clo):
                    za = za_row[i]
                    hc_s[i] = (za + w * (zb_row[i] - za)) - zp_s[i]
                # branch-free running max; horizon records compacted into a list
                n = 0
                for c in range(clo, chi):
                    t = hcur[c] * invd
                    b = bmax[c]
                    rec = t > b
                    bufc[n] = c
                    bold[n] = b
                    n += 1 if rec else 0
                    bmax[c] = t if rec else b
                for i in range(n):
                    c = bufc[i]
                    hp = hprv[c] if k > 0 else 0.0
                    dsum[c] += _band_deficit(bold[i], bmax[c], sv[c], d_prev, hp, d, hcur[c], decay)
                hcur, hprv = hprv, hcur
                d_prev = d
        for c in range(cols):
            if z[r, c] > ninf:
                out[r, c] = 1.0 - dsum[c] / tsum[c]
            else:
                out[r, c] = np.nan


def horizon_obscurance(dem: np.ndarray, valid: np.ndarray, dx_m: np.ndarray, dy_m: float,
                       z_to_m: float, radius_m: float, directions: int, decay_per_m: float) -> np.ndarray:
    """Return W as float32 array of dem.shape, NaN where not valid.

    Parameters
    ----------
    dem : numpy.ndarray
        2-D elevation array (any real dtype), in units of ``1 / z_to_m`` metres.
    valid : numpy.ndarray
        2-D bool array, same shape; ``False`` marks nodata (non-finite ``dem``
        values are treated as nodata too).
    dx_m : numpy.ndarray
        1-D array of length ``dem.shape[0]``: ground width of a pixel
        (column spacing) for each row, in metres.
    dy_m : float
        Ground height of a pixel (row spacing), in metres.
    z_to_m : float
        Factor converting ``dem`` values to metres.
    radius_m : float
        Search radius in metres (ground distance).
    directions : int
        Number of azimuths, evenly spaced, first one north, clockwise.
    decay_per_m : float
        Decay ``k >= 0`` of :math:`\\rho(L) = 1 - e^{-kL}`, in 1/m.

    Returns
    -------
    numpy.ndarray
        float32 array of ``dem.shape`` with obscurance in [0, 1]; NaN where
        not valid.

    Notes
    -----
    See the module docstring for the discretisation.  The inputs are not
    modified; the result is deterministic and independent of the number of
    threads.
    """
    dem = np.asarray(dem)
    valid = np.asarray(valid, dtype=bool)
    if dem.ndim != 2 or valid.shape != dem.shape:
        raise ValueError("dem must be 2-D and valid must have the same shape")
    rows, cols = dem.shape
    dx = np.ascontiguousarray(np.asarray(dx_m, dtype=np.float64).reshape(-1))
    if dx.shape[0] != rows:
        raise ValueError("dx_m must have one entry per row")
    if not (np.all(dx > 0) and dy_m > 0):
        raise ValueError("cell sizes must be > 0")
    if not (radius_m >= 0 and math.isfinite(radius_m)):
        raise ValueError("radius_m must be finite and >= 0")
    if int(directions) < 1:
        raise ValueError("directions must be >= 1")
    if not (decay_per_m >= 0 and math.isfinite(decay_per_m)):
        raise ValueError("decay_per_m must be finite and >= 0")
    if not (z_to_m > 0 and math.isfinite(z_to_m)):
        raise ValueError("z_to_m must be finite and > 0")

    z = np.asarray(dem, dtype=np.float64) * float(z_to_m)  # new array
    z[~(valid & np.isfinite(z))] = -np.inf

    nd = int(directions)
    az = 2.0 * np.pi * np.arange(nd) / nd
    sin_a = np.sin(az)
    cos_a = np.cos(az)
    # exact values on the axes, exact antipodal symmetry
    sin_a[np.abs(sin_a) < 1e-12] = 0.0
    cos_a[np.abs(cos_a) < 1e-12] = 0.0
    sin_a[np.abs(sin_a) > 1.0 - 1e-12] = np.sign(sin_a[np.abs(sin_a) > 1.0 - 1e-12])
    cos_a[np.abs(cos_a) > 1.0 - 1e-12] = np.sign(cos_a[np.abs(cos_a) > 1.0 - 1e-12])
    if nd % 2 == 0:
        sin_a[nd // 2:] = -sin_a[: nd // 2]
        cos_a[nd // 2:] = -cos_a[: nd // 2]
    out = np.empty((rows, cols), np.float64)
    if rows and cols:
        _horizon_kernel(z, dx, float(dy_m), float(radius_m), sin_a, cos_a, float(decay_per_m), out)
    return out.astype(np.float32)
