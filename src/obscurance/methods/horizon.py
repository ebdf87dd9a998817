r"""Horizon-based obscurance of a heightfield.

For a surface point :math:`P` with unit normal :math:`n`, the obscurance of
Zhukov et al. (as used by A. V. Smal, *Illumination model for landscapes*) is

.. math::

    W(P) = \frac{1}{\pi} \int_{\omega \cdot n > 0}
           \rho(L(P, \omega))\, (\omega \cdot n)\, d\omega,
    \qquad \rho(L) = 1 - e^{-k L},

where :math:`L` is the 3-D distance from :math:`P` to the first intersection
of the ray :math:`\omega` with the terrain (:math:`L = \infty`,
:math:`\rho = 1`, when the ray is unobstructed within the search radius).
A plane gives :math:`W = 1`; :math:`W` increases with :math:`k`; the limit
:math:`k \to 0` is the sky-view factor in the projected-solid-angle
(cosine-weighted) sense.

Discretisation
--------------
* **Azimuths.** ``directions`` azimuths :math:`\varphi_a = 2\pi a/N`,
  the first one north (towards decreasing row index), clockwise (azimuth
  :math:`\pi/2` is east, towards increasing column index).
  Ground unit vector :math:`h = (\sin\varphi, \cos\varphi)`
  (east, north).
* **Normal.** :math:`n \propto (-z_x, -z_y, 1)` from the gradient of
  ``dem * z_to_m`` in ground units (metres per metre): central
  differences, one-sided where a neighbour is nodata or outside the array,
  zero where both are missing.  Column spacing is ``dx_m[row of P]``, row
  spacing ``dy_m``.  In azimuth
  :math:`\varphi` the tangent plane has elevation tangent
  :math:`s = \nabla z \cdot h`; rays below it are excluded.
* **Elevation integral.** With :math:`t = \tan\alpha` (elevation
  :math:`\alpha`), :math:`\omega \cdot n\, d\omega \propto
  (t - s)/(1 + t^2)^2\, dt\, d\varphi`.  Per azimuth the unobstructed
  weight :math:`T(s) = \int_s^\infty (t-s)(1+t^2)^{-2} dt =
  1/2 - s\pi/4 + s\arctan(s)/2` and the obscured deficit
  :math:`D = \int (1 - \rho) (t-s)(1+t^2)^{-2} dt` are accumulated, and
  :math:`W = 1 - \sum_a D_a / \sum_a T_a` (the common factor
  :math:`1/|(-z_x,-z_y,1)|` cancels).  A plane therefore gives exactly 1.
* **Marching.** Along each azimuth the ray is sampled DDA-style: step
  :math:`k` lies exactly on the ray, one whole pixel along the dominant axis
  (ground step :math:`\ell = \min(dx/|\sin\varphi|, dy/|\cos\varphi|)`,
  ``dx = dx_m[row of P]``) and the terrain height there is the *linear*
  interpolation of the two pixels straddling the ray along the other axis
  (bilinear sampling restricted to the ray; exact for planes).  Samples
  with ground distance :math:`d_k = k\ell \le` ``radius_m`` are used.
* **Horizon records.** The running maximum elevation tangent :math:`B`
  starts at :math:`s`.  When sample :math:`k` (tangent :math:`t_k =
  h_k/d_k`, :math:`h_k` its height above :math:`P`) raises it from
  :math:`B` to :math:`t_k`, the rays with :math:`t \in (B, t_k]` first hit
  the terrain between samples :math:`k-1` and :math:`k`.  That band
  contributes :math:`e^{-kL}` times its exact (closed-form) weight, with
  :math:`L` for the ray at the band's middle angle :math:`\alpha_m`:
  :math:`L = x/\cos\alpha_m`, :math:`x` the horizontal distance where that
  ray crosses the straight terrain segment between samples :math:`k-1` and
  :math:`k` (sample :math:`-1` is :math:`P` itself, so a wall through
  :math:`P` gives :math:`L = 0`; :math:`x = d_k` if sample :math:`k-1` is
  nodata).  Bands wider than 0.1 rad are split into equal-angle pieces, each
  with its own :math:`L`.  Rays above the final maximum have
  :math:`\rho = 1`.  ``decay_per_m = 0`` is the limit :math:`k \to 0`
  (:math:`\rho = 0` for every obstructed ray).
* **Nodata and edges.** Nodata pixels (``valid == False`` or non-finite
  ``dem``) are "no terrain": a sample interpolated from one never raises the
  horizon, but marching continues past it.  Marching stops at the array
  edge (rays leaving the data are unobstructed).  :math:`W` is NaN at nodata
  pixels.
* **Precision.** Sample tangents and per-band deficits are single precision
  (relative error ~1e-7), sums and the closed forms in double precision.

Implementation: for each row and azimuth, all pixels of the row advance
together one sample at a time (vectorised loops: interpolation, running
maximum, one bit per sample that raised the horizon); the raised samples of
each pixel are then turned into bands, buffered, and evaluated in a
vectorised loop.  Rows are spread over threads (numba ``prange``).  Each
pixel depends only on pixels within ``radius_m`` (plus one for the gradient
and the interpolation) and on ``dx_m`` of its own row, and is computed the
same way whatever its neighbours, the thread count or the buffer state, so
windows with the halo from :func:`horizon_halo_px` reproduce the whole-array
result bit for bit.
"""

from __future__ import annotations

import math
import threading

import numba as nb
import numpy as np

try:  # LLVM cttz; tiny pure fallback if numba ever moves it
    from numba.cpython.unsafe.numbers import trailing_zeros as _ctz
except ImportError:  # pragma: no cover
    @nb.njit(cache=True, error_model="numpy", inline="always")
    def _ctz(x):
        n = 0
        while (x & np.uint64(1)) == np.uint64(0):
            x >>= np.uint64(1)
            n += 1
        return n

__all__ = ["horizon_halo_px", "horizon_obscurance"]


_U0 = np.uint64(0)
_U1 = np.uint64(1)
_SNAP = 1e-9  # sample offsets this close to a whole pixel are snapped to it
_SUB = 0.1  # ray bands wider than this (radians) are split into equal-angle pieces
_TAN_SUB = math.tan(_SUB)
_NTASK = 32  # parallel tasks; task j does rows j, j + _NTASK, ... (balances the load)
_REC_CAP = 8192  # horizon records buffered before their bands are evaluated
_POW2NEG32 = np.ldexp(np.float32(1.0), -np.arange(130)).astype(np.float32)  # 2**-n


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
    if not (radius_m >= 0 and math.isfinite(radius_m) and dx_m_min > 0 and dy_m > 0):
        raise ValueError("radius_m must be finite and >= 0, cell sizes > 0")
    hx = int(math.ceil(radius_m / dx_m_min)) + 1
    hy = int(math.ceil(radius_m / dy_m)) + 1
    return hx, hy


_F0 = np.float32(0.0)
_F1 = np.float32(1.0)
_FH = np.float32(0.5)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _exp_neg32(x):
    """``exp(x)`` for float32 ``x <= 0`` from basic arithmetic (vectorisable).

    Relative error < 1e-6; arguments below -87 give ``exp(-87)``.
    """
    x = x if x > np.float32(-87.0) else np.float32(-87.0)
    n = np.floor(x * np.float32(1.44269504) + _FH)
    r = (x - n * np.float32(0.693359375)) - n * np.float32(-2.12194440e-4)  # |r| <= ln2/2
    p = _F1 + r * (_F1 + r * (_FH + r * (np.float32(1.0 / 6.0) + r * (np.float32(1.0 / 24.0) + r * (
        np.float32(1.0 / 120.0) + r * np.float32(1.0 / 720.0))))))
    return p * _POW2NEG32[int(-n)]


@nb.njit(cache=True, error_model="numpy", inline="always")
def _atan(x):
    """``atan(x)`` from basic arithmetic (vectorisable), error < 1e-11."""
    ax = abs(x)
    big = ax > 1.0
    y = 1.0 / ax if big else ax
    mid = y > 0.41421356237309503
    y = (y - 1.0) / (y + 1.0) if mid else y  # |y| <= tan(pi/8)
    y2 = y * y
    p = y * (1.0 - y2 * (1.0 / 3.0 - y2 * (1.0 / 5.0 - y2 * (1.0 / 7.0 - y2 * (1.0 / 9.0 - y2 * (
        1.0 / 11.0 - y2 * (1.0 / 13.0 - y2 * (1.0 / 15.0 - y2 * (1.0 / 17.0 - y2 * (
            1.0 / 19.0 - y2 * (1.0 / 21.0 - y2 * (1.0 / 23.0))))))))))))
    p = p + 0.7853981633974483 if mid else p
    p = 1.5707963267948966 - p if big else p
    return p if x >= 0.0 else -p


@nb.njit(cache=True, error_model="numpy")
def _band_deficits(n, r0, rdt, rs, rp, rd, rdp, decay, out):
    """Deficits of ``n`` narrow ray bands (a vectorised float32 loop).

    Band ``i`` holds the rays with elevation tangent in ``(t0, t0 + dt]``
    (at most ``_SUB`` radians wide) in an azimuth whose tangent plane has
    tangent ``s``; they first hit the terrain between the previous sample
    (distance ``dp``, tangent ``tp``) and the current one (``d``, ``t1``).

    * weight ``int_{t0}^{t1} (t - s) / (1 + t^2)^2 dt = G(t1) - G(t0)``,
      ``G(t) = -1 / (2 (1 + t^2)) - s (t / (1 + t^2) + atan t) / 2``, in
      closed form written without cancellation (the arctangent difference
      ``atan(u)``, ``u = dt / (1 + t0 t1)``, by its series);
    * times ``exp(-decay * L)`` for the ray at the band's middle angle,
      tangent ``tm``: ``L = x sqrt(1 + tm^2)`` with ``x`` the horizontal
      distance where that ray crosses the straight terrain segment between
      the two samples (``x = d`` if the previous sample is not terrain).

    Single precision: each band's deficit to ~1e-6 relative.
    """
    dec = np.float32(decay)
    for i in range(n):
        t0 = r0[i]
        dt = rdt[i]
        s = rs[i]
        tp = rp[i]
        d = rd[i]
        dp = rdp[i]
        t1 = t0 + dt
        den = _F1 + t0 * t1
        p0 = _F1 + t0 * t0
        p1 = _F1 + t1 * t1
        inv = _F1 / (den * p0 * p1)
        q01 = den * inv  # 1 / ((1 + t0^2)(1 + t1^2))
        u = dt * p0 * p1 * inv  # tan(a1 - a0) <= tan(_SUB)
        u2 = u * u
        at = u * (_F1 - u2 * (np.float32(1.0 / 3.0) - u2 * (np.float32(0.2) - u2 * np.float32(1.0 / 7.0))))
        dg = _FH * dt * q01 * (t0 + t1) - _FH * s * (dt * (_F1 - t0 * t1) * q01 + at)
        dg = dg if dg > _F0 else _F0
        # middle angle: tm = tan(a0 + h) = A / B with tan(h) = tau (half-angle series)
        tau = _FH * u * (_F1 - u2 * (np.float32(0.25) - u2 * np.float32(0.125)))
        aa = t0 + tau
        bb = _F1 - t0 * tau
        # crossing with the terrain segment: x = dp + (d - dp) * f0 / (f0 + f1)
        f0 = (aa - tp * bb) * dp  # (tm - tp) * dp * B
        f0 = f0 if f0 > _F0 else _F0
        f1 = (t1 * bb - aa) * d  # (t1 - tm) * d * B
        f1 = f1 if f1 > np.float32(1e-30) else np.float32(1e-30)
        inv2 = _F1 / (bb * (f0 + f1))
        x = dp + (d - dp) * (f0 * bb * inv2)
        x = x if tp > np.float32(-np.inf) else d
        sec = math.sqrt(aa * aa + bb * bb) * ((f0 + f1) * inv2)  # sqrt(1 + tm^2)
        out[i] = dg * _exp_neg32(-dec * x * sec)


@nb.njit(cache=True, error_model="numpy")
def _flush(n, nseg, seg_c, seg_end, r0, rdt, rs, rp, rd, rdp, decay, dbuf, dacc):
    """Evaluate ``n`` buffered bands; pixel ``seg_c[j]`` gets the sum of segment ``j``.

    A pixel's bands (for one azimuth) always form one segment, summed in
    order, so the result does not depend on when the buffer is flushed.
    """
    _band_deficits(n, r0, rdt, rs, rp, rd, rdp, decay, dbuf)
    i = 0
    for j in range(nseg):
        acc = 0.0
        e = seg_end[j]
        while i < e:
            acc += dbuf[i]
            i += 1
        dacc[seg_c[j]] = acc


@nb.njit(cache=True, error_model="numpy")
def _split_band(n, t0, t1, s, tp, d, dp, r0, rdt, rs, rp, rd, rdp):
    """Buffer the band ``(t0, t1]`` as pieces of equal angle, at most ``_SUB`` rad."""
    dal = math.atan2(t1 - t0, 1.0 + t0 * t1)  # angle of the band, in (0, pi)
    nsub = int(math.ceil(dal / _SUB))
    tau = math.tan(dal / nsub)
    tl = t0
    for j in range(nsub):
        # tan(a + step) by the addition formula; the last piece ends at t1 exactly
        tr = t1 if j == nsub - 1 else (tl + tau) / (1.0 - tl * tau)
        r0[n] = tl
        rdt[n] = tr - tl
        rs[n] = s
        rp[n] = tp
        rd[n] = d
        rdp[n] = dp
        n += 1
        tl = tr
    return n


@nb.njit(cache=True, error_model="numpy")
def _tangent_weights(n, sv, paired, first_half, tsum):
    """Add the unobstructed weight ``T(s)`` of one azimuth (vectorised).

    ``T(s) = int_s^inf (t - s) / (1 + t^2)^2 dt = 1/2 - s pi/4 + s atan(s)/2``;
    with ``paired`` directions the opposite azimuth (tangent ``-s``) is added
    at the same time, ``T(s) + T(-s) = 1 + s atan(s)``.
    """
    if paired:
        if first_half:
            for c in range(n):
                s = sv[c]
                tsum[c] += 1.0 + s * _atan(s)
    else:
        for c in range(n):
            s = sv[c]
            tsum[c] += 0.5 - s * (0.25 * math.pi) + 0.5 * s * _atan(s)


@nb.njit(cache=True, error_model="numpy")
def _row_tables(dxr, dy, radius, sin_a, cos_a):
    """Per-direction ray samples for a row with column spacing ``dxr``.

    Sample ``k`` (0-based) of direction ``a`` lies at ground distance
    ``dist[a, k] = (k + 1) * step`` on the ray; its height is
    ``z[r + i0, c + j0] * (1 - wt) + z[r + i1, c + j1] * wt``.
    """
    nd = sin_a.shape[0]
    kmax = int(math.floor(radius / min(dxr, dy))) + 1
    nk = np.zeros(nd, np.int64)
    i0 = np.zeros((nd, kmax), np.int64)
    j0 = np.zeros((nd, kmax), np.int64)
    i1 = np.zeros((nd, kmax), np.int64)
    j1 = np.zeros((nd, kmax), np.int64)
    wt = np.zeros((nd, kmax), np.float64)
    dist = np.ones((nd, kmax), np.float64)
    for a in range(nd):
        sa = sin_a[a]
        ca = cos_a[a]
        if abs(sa) * dy >= abs(ca) * dxr:  # dominant axis: columns
            step = dxr / abs(sa)
        else:
            step = dy / abs(ca)
        n = min(int(math.floor(radius / step)), kmax)
        nk[a] = n
        for k in range(n):
            dk = (k + 1) * step
            fc = dk * sa / dxr  # column offset (east +)
            fr = -dk * ca / dy  # row offset (north -)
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
            i0[a, k] = r0
            j0[a, k] = c0
            i1[a, k] = r0
            j1[a, k] = c0
            if wc > 0.0:  # the dominant-axis fraction is 0 (snapped)
                j1[a, k] = c0 + 1
                wt[a, k] = wc
            elif wr > 0.0:
                i1[a, k] = r0 + 1
                wt[a, k] = wr
            dist[a, k] = dk
    return nk, i0, j0, i1, j1, wt, dist


@nb.njit(cache=True, error_model="numpy", inline="always")
def _gradient(z, r, c, dxr, dy):
    """Gradient ``(dz/deast, dz/dnorth)`` at a valid pixel, z units per metre."""
    rows, cols = z.shape
    ninf = -np.inf
    zc = z[r, c]
    zl = z[r, c - 1] if c > 0 else ninf
    zr = z[r, c + 1] if c + 1 < cols else ninf
    zu = z[r - 1, c] if r > 0 else ninf
    zd = z[r + 1, c] if r + 1 < rows else ninf
    gx = 0.0
    gy = 0.0
    if zl > ninf and zr > ninf:
        gx = (zr - zl) / (2.0 * dxr)
    elif zr > ninf:
        gx = (zr - zc) / dxr
    elif zl > ninf:
        gx = (zc - zl) / dxr
    if zu > ninf and zd > ninf:
        gy = (zu - zd) / (2.0 * dy)
    elif zu > ninf:
        gy = (zu - zc) / dy
    elif zd > ninf:
        gy = (zc - zd) / dy
    return gx, gy


#: Serialises calls of the parallel kernel: it already uses every core, and numba's workqueue
#: threading layer aborts when two threads enter a parallel region at once.
_KERNEL_LOCK = threading.Lock()


@nb.njit(cache=True, parallel=True, fastmath=False, error_model="numpy")
def _horizon_kernel(z, zscale, dx_m, dy, radius, sin_a, cos_a, decay, out):
    """W for every pixel of ``z`` (``zscale`` metres per unit, nodata = -inf) into ``out``.

    Each pixel is computed from its own data only, in a fixed order, so the
    result does not depend on the thread count or on the row's neighbours.
    """
    rows, cols = z.shape
    nd = sin_a.shape[0]
    ninf = -np.inf
    paired = nd % 2 == 0  # directions a and a + nd/2 have exactly opposite (sin, cos)
    ntask = min(rows, _NTASK)
    kcap = int(math.floor(radius / min(dx_m.min(), dy))) + 1
    nwords = (kcap + 63) // 64
    maxpieces = kcap + int(math.ceil(math.pi / _SUB)) + 1  # bands of one pixel, one azimuth
    cap = max(_REC_CAP, 2 * maxpieces)
    for task in nb.prange(ntask):
        # scratch, reused by the rows of this task (results do not depend on it)
        # elevation tangents of the ray samples (single precision); row k + 1
        # is sample k, row 0 stands for P itself (tangent 0 at distance 0)
        tbuf = np.zeros((kcap + 1, cols), np.float32)
        bits = np.empty((nwords, cols), np.uint64)  # bit k: sample k raised the horizon
        bmax = np.empty(cols, np.float32)  # running maximum elevation tangent
        gx = np.empty(cols)
        gy = np.empty(cols)
        zp = np.empty(cols)
        dsum = np.empty(cols)
        tsum = np.empty(cols)
        dacc = np.empty(cols)  # deficit of the current direction
        sv = np.empty(cols)  # tangent-plane elevation tangent, this azimuth
        seg_c = np.empty(cap, np.int64)  # buffered bands: pixel of each segment
        seg_end = np.empty(cap, np.int64)  # and its end; per band t0, t1 - t0, s, ...
        r0 = np.empty(cap, np.float32)
        rdt = np.empty(cap, np.float32)
        rs = np.empty(cap, np.float32)
        rp = np.empty(cap, np.float32)
        rd = np.empty(cap, np.float32)
        rdp = np.empty(cap, np.float32)
        dbuf = np.empty(cap, np.float32)
        for r in range(task, rows, ntask):
            dxr = dx_m[r]
            nk, i0, j0, i1, j1, wt, dist = _row_tables(dxr, dy, radius, sin_a, cos_a)
            distp = np.zeros((nd, dist.shape[1] + 1))  # distp[a, k + 1] = dist[a, k]
            distp[:, 1:] = dist
            for c in range(cols):
                dsum[c] = 0.0
                tsum[c] = 0.0
                if z[r, c] > ninf:
                    zp[c] = z[r, c]
                    gxc, gyc = _gradient(z, r, c, dxr, dy)
                    gx[c] = gxc * zscale
                    gy[c] = gyc * zscale
                else:
                    zp[c] = np.inf  # no sample ever rises above an invalid P
                    gx[c] = 0.0
                    gy[c] = 0.0
            for a in range(nd):
                sa = sin_a[a]
                ca = cos_a[a]
                for c in range(cols):
                    sv[c] = gx[c] * sa + gy[c] * ca
                    bmax[c] = np.float32(sv[c]) if zp[c] < np.inf else np.float32(np.inf)
                    dacc[c] = 0.0
                _tangent_weights(cols, sv, paired, a < nd // 2, tsum)
                bits[:, :] = _U0
                # 1) all pixels of the row together, sample by sample (vectorised
                #    loops): elevation tangent of the ray at sample k, running
                #    maximum, bit k where it rose.  Pixels whose ray has left the
                #    array drop out (the range of columns only shrinks with k).
                for k in range(nk[a]):
                    ia = r + i0[a, k]
                    ib = r + i1[a, k]
                    if min(ia, ib) < 0 or max(ia, ib) >= rows:
                        break  # the ray leaves the array; later samples are further out
                    ja = j0[a, k]
                    jb = j1[a, k]
                    clo = max(0, -min(ja, jb))
                    chi = min(cols, cols - max(ja, jb))
                    if chi <= clo:
                        break
                    w = wt[a, k]
                    iv = zscale / dist[a, k]
                    sh = np.uint64(k & 63)
                    za_row = z[ia, clo + ja:chi + ja]
                    zb_row = z[ib, clo + jb:chi + jb]
                    zp_s = zp[clo:chi]
                    tk_s = tbuf[k + 1, clo:chi]
                    for i in range(chi - clo):
                        za = za_row[i]
                        tk_s[i] = ((za + w * (zb_row[i] - za)) - zp_s[i]) * iv
                    bm_s = bmax[clo:chi]
                    bw_s = bits[k >> 6, clo:chi]
                    for i in range(chi - clo):
                        t = tk_s[i]
                        b = bm_s[i]
                        rec = t > b  # false for nodata (nan / -inf)
                        bm_s[i] = t if rec else b
                        bw_s[i] |= (_U1 if rec else _U0) << sh
                # 2) per pixel: the bands of rays between successive horizon
                #    records; narrow ones are buffered and evaluated in batches
                n = 0
                nseg = 0
                for c in range(cols):
                    if not zp[c] < np.inf:
                        continue
                    if n + maxpieces > cap:
                        _flush(n, nseg, seg_c, seg_end, r0, rdt, rs, rp, rd, rdp, decay, dbuf, dacc)
                        n = 0
                        nseg = 0
                    n_start = n
                    s = sv[c]
                    bm = float(np.float32(s))  # as in pass 1
                    for wi in range(nwords):
                        m = bits[wi, c]
                        while m != _U0:
                            k = wi * 64 + int(_ctz(m))
                            m &= m - _U1
                            t = float(tbuf[k + 1, c])
                            den = 1.0 + bm * t
                            if den > 0.0 and t - bm < _TAN_SUB * den:  # narrow band
                                r0[n] = bm
                                rdt[n] = t - bm
                                rs[n] = s
                                rp[n] = tbuf[k, c]
                                rd[n] = distp[a, k + 1]
                                rdp[n] = distp[a, k]
                                n += 1
                            else:
                                n = _split_band(n, bm, t, s, tbuf[k, c], distp[a, k + 1], distp[a, k],
                                                r0, rdt, rs, rp, rd, rdp)
                            bm = t
                    if n > n_start:
                        seg_c[nseg] = c
                        seg_end[nseg] = n
                        nseg += 1
                _flush(n, nseg, seg_c, seg_end, r0, rdt, rs, rp, rd, rdp, decay, dbuf, dacc)
                for c in range(cols):
                    dsum[c] += dacc[c]
            for c in range(cols):
                if zp[c] < np.inf:
                    wv = 1.0 - dsum[c] / tsum[c]
                    out[r, c] = wv if wv > 0.0 else 0.0  # (dsum >= 0; <= tsum up to rounding)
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
        float32 array of ``dem.shape`` with the obscurance in [0, 1]; NaN
        where not valid.

    Notes
    -----
    See the module docstring for the discretisation.  The inputs are not
    modified; the result is deterministic, independent of the number of
    threads, and depends only on data within ``radius_m`` of each pixel
    (see :func:`horizon_halo_px`).
    """
    dem = np.asarray(dem)
    valid = np.asarray(valid, dtype=bool)
    if dem.ndim != 2 or valid.shape != dem.shape:
        raise ValueError("dem must be 2-D and valid must have the same shape")
    rows, cols = dem.shape
    dx = np.array(dx_m, dtype=np.float64).reshape(-1)  # a writable copy: one compiled signature
    if dx.shape[0] != rows:
        raise ValueError("dx_m must have one entry per row")
    if not (np.all(np.isfinite(dx)) and np.all(dx > 0) and math.isfinite(dy_m) and dy_m > 0):
        raise ValueError("cell sizes must be finite and > 0")
    if not (math.isfinite(radius_m) and radius_m >= 0):
        raise ValueError("radius_m must be finite and >= 0")
    if int(directions) != directions or int(directions) < 1:
        raise ValueError("directions must be a positive integer")
    if not (math.isfinite(decay_per_m) and decay_per_m >= 0):
        raise ValueError("decay_per_m must be finite and >= 0")
    if not (math.isfinite(z_to_m) and z_to_m > 0):
        raise ValueError("z_to_m must be finite and > 0")

    # float64 working copy in DEM units (z_to_m is applied to the tangents)
    z = np.array(dem, dtype=np.float64)  # a new array
    z[~(valid & np.isfinite(z))] = -np.inf

    nd = int(directions)
    az = 2.0 * np.pi * np.arange(nd) / nd
    sin_a = np.sin(az)
    cos_a = np.cos(az)
    for v in (sin_a, cos_a):  # exact values on the axes
        v[np.abs(v) < 1e-12] = 0.0
        one = np.abs(v) > 1.0 - 1e-12
        v[one] = np.sign(v[one])
    if nd % 2 == 0:  # exact antipodal symmetry
        sin_a[nd // 2:] = -sin_a[: nd // 2]
        cos_a[nd // 2:] = -cos_a[: nd // 2]
    out = np.empty((rows, cols), np.float32)
    if rows and cols:
        with _KERNEL_LOCK:  # numba's parallel kernels may not be entered by two threads at once
                _horizon_kernel(z, float(z_to_m), dx, float(dy_m), float(radius_m), sin_a, cos_a,
                            float(decay_per_m), out)
    return out
