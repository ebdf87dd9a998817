"""Compiled (numba) row kernel of the horizon integral; see :mod:`.horizon` for what it
computes and :mod:`._horizon_sampler` for the samples it takes.

Serial and free of the GIL (``nogil=True``): :func:`.horizon.horizon_obscurance` runs rows on
threads, and the pipeline's worker threads run windows. Every pixel is computed from its own
data in a fixed order, so the result depends neither on the threads nor on the window.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import numba as nb

from ._horizon_bands import SUB, TAN_SUB, flush, split_band, tangent_weights
from ._horizon_sampler import gradient, row_tables, sample_steps, sample_tangents

__all__ = ["horizon_rows", "row_tables", "sample_steps"]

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

_U0 = np.uint64(0)
_U1 = np.uint64(1)
_REC_CAP = 8192  # horizon records buffered before their bands are evaluated
_TAN_SUB32 = np.float32(TAN_SUB)
_PACK = np.uint64(0x0102040810204080)  # (x * _PACK) >> 56: bytes 0/1 of x -> bits


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _row_terrain(z, zscale, r, c0, ncol, dxr, dy, zp, zp32, gx, gy, dsum, tsum):
    """Heights (``inf`` at nodata: no sample rises above it) and gradients (metres per
    metre, 0 at nodata) of row ``r``'s pixels, and their sums set to 0."""
    ninf = -np.inf
    for i in range(ncol):
        c = c0 + i
        dsum[i] = 0.0
        tsum[i] = 0.0
        if z[r, c] > ninf:
            zp[i] = z[r, c]
            gxc, gyc = gradient(z, r, c, dxr, dy)
            gx[i] = gxc * zscale
            gy[i] = gyc * zscale
        else:
            zp[i] = np.inf  # no sample ever rises above an invalid P
            gx[i] = 0.0
            gy[i] = 0.0
        zp32[i] = np.float32(zp[i])


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _start_azimuth(ncol, sa, ca, gx, gy, zp, plane, plane32, bmax, dacc, tprv):
    """Per pixel, before azimuth ``(sa, ca)``'s first sample: the tangent plane's elevation
    tangent (``plane``, ``plane32``), which the horizon starts at (``bmax``; ``inf`` at
    nodata: nothing is recorded), no deficit, and P itself as the previous sample (tangent
    0)."""
    for i in range(ncol):
        plane[i] = gx[i] * sa + gy[i] * ca
        plane32[i] = np.float32(plane[i])
        bmax[i] = plane32[i] if zp[i] < np.inf else np.float32(np.inf)
        dacc[i] = 0.0
        tprv[i] = np.float32(0.0)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _row_obscurance(ncol, zp, dsum, tsum, out_row):
    """``W = 1 - D / T`` of a row's pixels from their deficits and unobstructed weights
    summed over the azimuths (NaN where P is nodata, ``zp`` infinite)."""
    for i in range(ncol):
        if zp[i] < np.inf:
            wv = 1.0 - dsum[i] / tsum[i]
            out_row[i] = wv if wv > 0.0 else 0.0  # (dsum >= 0; <= tsum up to rounding)
        else:
            out_row[i] = np.nan


@nb.njit(cache=True, nogil=True, error_model="numpy")
def horizon_rows(z, zscale, dx_m, dy, radius, sin_a, cos_a, decay, near, coarse, far, r0, r_first,
                 r1, c0, c1, out):
    """W of the rows ``[r_first, r1)`` and the columns ``[c0, c1)`` of
    ``z`` (``zscale`` metres per unit, nodata = -inf) into ``out[r - r0, c - c0]``.

    ``near``: exact samples (0 = all of them, the reference march), ``coarse``: see
    :func:`sample_steps`; ``far``: the output of
    :func:`._horizon_sampler.build_far_field` for the far samples.

    All pixels of a row advance together, sample by sample, per azimuth: 1) the elevation
    tangent of each pixel's ray at the sample (:func:`sample_tangents`, vectorised loops);
    2) where it rises above the running maximum (a vectorised loop into bytes); 3) those
    pixels, 64 at a time (found from the bytes packed into a word): the band of rays
    between the old maximum and the new one, buffered and evaluated in batches
    (:func:`flush`), and the new maximum. A band's rays meet the terrain on the segment
    between the points the two samples' tangents are of: at the ray's distances for exact
    samples, at the distance of the pixel a far sample reads (its window's highest). Each pixel's bands come in the order of its
    samples. Pixels whose ray has left the array drop out (the range only shrinks).
    """
    nd = sin_a.shape[0]
    paired = nd % 2 == 0  # directions a and a + nd/2 have exactly opposite (sin, cos)
    ncol = c1 - c0
    if ncol <= 0:
        return
    pieces = int(math.ceil(math.pi / SUB)) + 1  # most pieces of one band
    cap = max(_REC_CAP, 2 * 64 * pieces)  # room for the bands of a 64-pixel word
    # scratch, reused by the rows (results do not depend on it): the elevation tangents of
    # the current sample and of the one before (single precision; before the first sample,
    # P itself: tangent 0)
    tcur = np.empty(ncol, np.float32)
    tprv = np.empty(ncol, np.float32)
    # the ground distances of the pixels the current and the previous far sample read (a far
    # sample's terrain is its window's highest pixel, at that pixel's own distance)
    dcur = np.empty(ncol, np.float32)
    dprv = np.empty(ncol, np.float32)
    nq = (ncol + 63) >> 6  # 64-pixel words
    raised = np.zeros(nq * 64, np.uint8)  # 1 where the current sample raises the horizon
    raised64 = raised.view(np.uint64)  # the same, 8 pixels to a word
    bmax = np.empty(ncol, np.float32)  # running maximum elevation tangent
    gx = np.empty(ncol)
    gy = np.empty(ncol)
    zp = np.empty(ncol)
    zp32 = np.empty(ncol, np.float32)
    dsum = np.empty(ncol)  # deficits, all azimuths
    tsum = np.empty(ncol)  # unobstructed weights, all azimuths
    dacc = np.empty(ncol)  # deficit of the current azimuth
    plane = np.empty(ncol)  # tangent-plane elevation tangent, this azimuth
    plane32 = np.empty(ncol, np.float32)
    # buffered bands (:func:`flush`'s arguments): the pixel of each, the tangent its rays
    # start at and its width, the tangent plane's, the previous sample's tangent, the
    # current and previous samples' distances; the deficits (scratch)
    band_pixel = np.empty(cap, np.int64)
    band_lower = np.empty(cap, np.float32)
    band_width = np.empty(cap, np.float32)
    band_plane = np.empty(cap, np.float32)
    band_prev_tangent = np.empty(cap, np.float32)
    band_dist = np.empty(cap, np.float32)
    band_prev_dist = np.empty(cap, np.float32)
    deficits = np.empty(cap, np.float32)
    for r in range(r_first, r1):
        dxr = dx_m[r]
        tables = row_tables(dxr, dy, radius, sin_a, cos_a, near, coarse)
        nk = tables[0]
        levels = tables[1]
        dist = tables[9]
        distp32 = np.zeros((nd, dist.shape[1] + 1), np.float32)  # [a, k + 1] = dist[a, k]
        distp32[:, 1:] = dist
        _row_terrain(z, zscale, r, c0, ncol, dxr, dy, zp, zp32, gx, gy, dsum, tsum)
        for a in range(nd):
            sa = sin_a[a]
            ca = cos_a[a]
            _start_azimuth(ncol, sa, ca, gx, gy, zp, plane, plane32, bmax, dacc, tprv)
            tangent_weights(ncol, plane, paired, a < nd // 2, tsum)
            raised[:] = 0
            n = 0
            lo = 0
            hi = ncol
            for k in range(nk[a]):
                lo_was = lo
                hi_was = hi
                # 1) the tangent of each pixel's ray at sample k
                lo, hi = sample_tangents(z, zscale, far, tables, r, a, k, sa, ca, c0,
                                         lo, hi, dxr, dy, zp, zp32, tcur, dcur)
                if hi <= lo:
                    break  # the ray has left the array; later samples are further out
                # 2) the pixels whose sample raises the horizon (a nodata sample never does);
                # those that dropped out record nothing more
                for i in range(lo_was, lo):
                    raised[i] = 0
                for i in range(hi, hi_was):
                    raised[i] = 0
                bm_s = bmax[lo:hi]
                t_s = tcur[lo:hi]
                rb_s = raised[lo:hi]
                for i in range(np.uint64(hi - lo)):
                    rb_s[i] = np.uint8(1) if t_s[i] > bm_s[i] else np.uint8(0)
                # 3) their bands, 64 pixels at a time, and their new horizon
                # the distances of this sample's terrain and the previous one's: the ray's
                # for an exact sample, the highest pixel's own for a far one (so that a
                # band's rays meet the segment between the two points the tangents are of)
                d_ray = distp32[a, k + 1]
                dp_ray = distp32[a, k]
                far_now = levels[a, k] > 0
                far_prev = k > 0 and levels[a, k - 1] > 0
                for word in range(lo >> 6, ((hi - 1) >> 6) + 1):
                    m = _U0
                    for b in range(8):  # 8 bytes of 0/1 -> 8 bits
                        m |= ((raised64[word * 8 + b] * _PACK) >> np.uint64(56)) \
                            << np.uint64(8 * b)
                    if m == _U0:
                        continue
                    if n + 64 * pieces > cap:
                        flush(n, band_pixel, band_lower, band_width, band_plane,
                              band_prev_tangent, band_dist, band_prev_dist, decay, deficits,
                              dacc)
                        n = 0
                    while m != _U0:
                        i = word * 64 + int(_ctz(m))
                        m &= m - _U1
                        t = tcur[i]
                        d32 = dcur[i] if far_now else d_ray
                        dp32 = dprv[i] if far_prev else dp_ray
                        bm = bmax[i]
                        tprev = tprv[i]
                        den = np.float32(1.0) + bm * t
                        dt = t - bm
                        if den > np.float32(0.0) and dt < _TAN_SUB32 * den:  # narrow band
                            band_pixel[n] = i
                            band_lower[n] = bm
                            band_width[n] = dt
                            band_plane[n] = plane32[i]
                            band_prev_tangent[n] = tprev
                            band_dist[n] = d32
                            band_prev_dist[n] = dp32
                            n += 1
                        else:
                            n_wide = n
                            n = split_band(n, float(bm), float(t), plane[i], tprev, d32, dp32,
                                           band_lower, band_width, band_plane,
                                           band_prev_tangent, band_dist, band_prev_dist)
                            band_pixel[n_wide:n] = i
                        bmax[i] = t
                tcur, tprv = tprv, tcur
                dcur, dprv = dprv, dcur
            flush(n, band_pixel, band_lower, band_width, band_plane, band_prev_tangent,
                  band_dist, band_prev_dist, decay, deficits, dacc)
            for i in range(ncol):
                dsum[i] += dacc[i]
        _row_obscurance(ncol, zp, dsum, tsum, out[r - r0])
