"""Compiled (numba) kernels of the horizon integral: ray tables, the max-height pyramid and
the row kernel; see :mod:`.horizon` for what they compute.

Serial and free of the GIL (``nogil=True``): :func:`.horizon.horizon_obscurance` runs rows on
threads, and the pipeline's worker threads run windows. Every pixel is computed from its own
data in a fixed order, so the result depends neither on the threads nor on the window.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import numba as nb

from ._horizon_bands import SUB, TAN_SUB, flush, split_band, tangent_weights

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
_SNAP = 1e-9  # sample offsets this close to a whole pixel are snapped to it
_REC_CAP = 8192  # horizon records buffered before their bands are evaluated
MAX_LEVEL = 24
_TAN_SUB32 = np.float32(TAN_SUB)
_PACK = np.uint64(0x0102040810204080)  # (x * _PACK) >> 56: bytes 0/1 of x -> bits


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sample_steps(nsteps, near, coarse):
    """Dominant-axis offsets (in ray steps) of the samples of a ray of ``nsteps`` steps, and
    the pyramid level of each: every step up to ``near`` (level 0: the DEM itself), then in
    octave ``o = 1, 2, ...`` (from ``near 2**(o-1)`` to ``near 2**o`` steps) one sample every
    ``2**l`` steps on level ``l = o + coarse``: ``near / 2**(1 + coarse)`` per octave.
    ``near <= 0``: every step (the exact march)."""
    if near <= 0 or nsteps <= near:
        m = np.arange(1, nsteps + 1)
        return m, np.zeros(nsteps, np.int64)
    count = near
    octave = 1
    while octave + coarse <= MAX_LEVEL:
        start = near << (octave - 1)
        lev = octave + coarse
        if start + (1 << lev) > nsteps:
            break
        count += min(near >> (1 + coarse), (nsteps - start) >> lev)
        octave += 1
    m = np.empty(count, np.int64)
    lv = np.zeros(count, np.int64)
    for k in range(near):
        m[k] = k + 1
    k = near
    octave = 1
    while k < count:
        start = near << (octave - 1)
        lev = octave + coarse
        for i in range(1, (near >> (1 + coarse)) + 1):
            off = start + (i << lev)
            if k >= count or off > nsteps:
                break
            m[k] = off
            lv[k] = lev
            k += 1
        octave += 1
    return m, lv


@nb.njit(cache=True, nogil=True, error_model="numpy")
def row_tables(dxr, dy, radius, sin_a, cos_a, near, coarse):
    """Per-direction ray samples for a row with column spacing ``dxr``.

    Sample ``k`` (0-based) of direction ``a`` lies at ground distance ``dist[a, k]`` on the
    ray, ``lv[a, k]`` its level. Level 0: its height is
    ``z[r + i0, c + j0] * (1 - wt) + z[r + i1, c + j1] * wt``; level ``l > 0``: the bilinear
    interpolation of the level-``l`` pyramid at the offset ``(fr, fc)`` pixels from P.
    """
    nd = sin_a.shape[0]
    kmax = sample_steps(int(math.floor(radius / min(dxr, dy))), near, coarse)[0].shape[0] + 1
    nk = np.zeros(nd, np.int64)
    lv = np.zeros((nd, kmax), np.int64)
    i0 = np.zeros((nd, kmax), np.int64)
    j0 = np.zeros((nd, kmax), np.int64)
    i1 = np.zeros((nd, kmax), np.int64)
    j1 = np.zeros((nd, kmax), np.int64)
    wt = np.zeros((nd, kmax), np.float64)
    fro = np.zeros((nd, kmax), np.float64)
    fco = np.zeros((nd, kmax), np.float64)
    dist = np.ones((nd, kmax), np.float64)
    for a in range(nd):
        sa = sin_a[a]
        ca = cos_a[a]
        if abs(sa) * dy >= abs(ca) * dxr:  # dominant axis: columns
            step = dxr / abs(sa)
        else:
            step = dy / abs(ca)
        steps, levels = sample_steps(int(math.floor(radius / step)), near, coarse)
        n = min(steps.shape[0], kmax)
        nk[a] = n
        for k in range(n):
            dk = steps[k] * step
            fc = dk * sa / dxr  # column offset (east +)
            fr = -dk * ca / dy  # row offset (north -)
            rc = math.floor(fc + 0.5)
            rr = math.floor(fr + 0.5)
            if abs(fc - rc) < _SNAP:
                fc = rc
            if abs(fr - rr) < _SNAP:
                fr = rr
            lv[a, k] = levels[k]
            fro[a, k] = fr
            fco[a, k] = fc
            dist[a, k] = dk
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
    return nk, lv, i0, j0, i1, j1, wt, fro, fco, dist


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _better(e, r, c, br, bc):
    """Whether pixel (r, c) is more extreme than (br, bc) in direction ``e``: 0 leftmost,
    1 rightmost, 2 topmost, 3 bottommost (ties: the smaller other coordinate)."""
    if e == 0:
        return c < bc or (c == bc and r < br)
    if e == 1:
        return c > bc or (c == bc and r < br)
    if e == 2:
        return r < br or (r == br and c < bc)
    return r > br or (r == br and c < bc)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def build_pyramid(z, origin_r, origin_c, levels):
    """Maximum-height pyramid of ``z`` (nodata = -inf) on the global grid, with where the
    maximum is.

    Cell ``(I, J)`` of level ``l`` holds the highest height among the pixels with global row
    in ``[I 2**l, (I + 1) 2**l)`` and column in ``[J 2**l, (J + 1) 2**l)`` that ``z`` holds
    (``origin_r``, ``origin_c``: the global row and column of ``z[0, 0]``), and the row and
    column in ``z`` (int32) of four pixels of that height: the leftmost, rightmost, topmost
    and bottommost (a plateau's edge nearest to a pixel looking at the cell from either
    side).
    Level ``l`` is stored row-major from index ``off[l]``, its cell ``(I, J)`` at local
    ``(I - r0[l], J - c0[l])``, ``nr[l] x nc[l]`` cells. Level 0 is ``z`` itself (not stored).
    Returned: the heights in float32 (what the far samples use; rounding keeps the order, so
    they are the float32 maxima), and ``arg[q, e] = (row, column)`` of extreme ``e`` of cell
    ``q``: a cell's eight coordinates side by side, so that a far sample reads one stream of
    cells instead of four (one per coordinate array), which the prefetcher follows.
    """
    rows, cols = z.shape
    off = np.zeros(levels + 2, np.int64)
    r0 = np.zeros(levels + 1, np.int64)
    c0 = np.zeros(levels + 1, np.int64)
    nr = np.zeros(levels + 1, np.int64)
    nc = np.zeros(levels + 1, np.int64)
    r0[0] = origin_r
    c0[0] = origin_c
    nr[0] = rows
    nc[0] = cols
    for lev in range(1, levels + 1):
        r0[lev] = (origin_r >> lev) if rows else 0
        c0[lev] = (origin_c >> lev) if cols else 0
        nr[lev] = ((origin_r + rows - 1) >> lev) - r0[lev] + 1 if rows else 0
        nc[lev] = ((origin_c + cols - 1) >> lev) - c0[lev] + 1 if cols else 0
        off[lev + 1] = off[lev] + nr[lev] * nc[lev]
    ncell = off[levels + 1]
    pyr = np.full(ncell, -np.inf)
    # rows and columns relative to z[0, 0] (add origin_r, origin_c for the global ones): int32
    # halves the pyramid's memory (a third of a pixel's cells: 72 -> 40 bytes each while
    # building, 44 as the float32 heights are copied at the end, 36 afterwards)
    arg = np.zeros((ncell, 4, 2), np.int32)
    for lev in range(1, levels + 1):
        for i in range(nr[lev]):
            for j in range(nc[lev]):
                q = off[lev] + i * nc[lev] + j
                m = -np.inf
                for di in range(2):
                    ci = 2 * (i + r0[lev]) + di - r0[lev - 1]
                    if ci < 0 or ci >= nr[lev - 1]:
                        continue
                    for dj in range(2):
                        cj = 2 * (j + c0[lev]) + dj - c0[lev - 1]
                        if cj < 0 or cj >= nc[lev - 1]:
                            continue
                        qc = off[lev - 1] + ci * nc[lev - 1] + cj
                        v = z[ci, cj] if lev == 1 else pyr[qc]
                        if v < m:
                            continue
                        for e in range(4):
                            vr = np.int32(ci) if lev == 1 else arg[qc, e, 0]
                            vc = np.int32(cj) if lev == 1 else arg[qc, e, 1]
                            if v > m or _better(e, vr, vc, arg[q, e, 0], arg[q, e, 1]):
                                arg[q, e, 0] = vr
                                arg[q, e, 1] = vc
                        m = v
                pyr[q] = m
    return pyr.astype(np.float32), arg, off, r0, c0, nr, nc


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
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


@nb.njit(cache=True, nogil=True, error_model="numpy")
def horizon_rows(z, zscale, dx_m, dy, radius, sin_a, cos_a, decay, near, coarse, pyramid, origin_r,
                 origin_c, r0, r_first, r1, c0, c1, out):
    """W of the rows ``[r_first, r1)`` and the columns ``[c0, c1)`` of
    ``z`` (``zscale`` metres per unit, nodata = -inf) into ``out[r - r0, c - c0]``.

    ``near``: exact samples (0 = all of them, the reference march), ``coarse``: see
    :func:`sample_steps`; ``pyramid``: the output of :func:`build_pyramid` for the far
    samples.
    """
    rows, cols = z.shape
    nd = sin_a.shape[0]
    ninf = -np.inf
    pyr, arg, poff, pr0, pc0, pnr, pnc = pyramid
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
    nq = (ncol + 63) >> 6  # 64-pixel words
    recb = np.zeros(nq * 64, np.uint8)  # 1 where the current sample raises the horizon
    rec64 = recb.view(np.uint64)  # the same, 8 pixels to a word
    bmax = np.empty(ncol, np.float32)  # running maximum elevation tangent
    gx = np.empty(ncol)
    gy = np.empty(ncol)
    zp = np.empty(ncol)
    zp32 = np.empty(ncol, np.float32)
    cell_h = np.empty(ncol, np.float32)  # a far sample's cell, per pixel: its maximum,
    cell_ee = np.empty(ncol, np.float32)  # the squared row offset and the column of its
    cell_mc = np.empty(ncol, np.float32)  # extreme facing P along the major axis, and the
    cell_ee2 = np.empty(ncol, np.float32)  # same for the minor axis
    cell_mc2 = np.empty(ncol, np.float32)
    colf = np.arange(ncol).astype(np.float32)  # i as float32 (exact below 2**24)
    zs32 = np.float32(zscale)
    dsum = np.empty(ncol)
    tsum = np.empty(ncol)
    dacc = np.empty(ncol)  # deficit of the current direction
    sv = np.empty(ncol)  # tangent-plane elevation tangent, this azimuth
    sv32 = np.empty(ncol, np.float32)
    pix = np.empty(cap, np.int64)  # buffered bands: the pixel of each; t0, t1 - t0, s, ...
    rb0 = np.empty(cap, np.float32)
    rdt = np.empty(cap, np.float32)
    rs = np.empty(cap, np.float32)
    rp = np.empty(cap, np.float32)
    rd = np.empty(cap, np.float32)
    rdp = np.empty(cap, np.float32)
    dbuf = np.empty(cap, np.float32)
    for r in range(r_first, r1):
        dxr = dx_m[r]
        nk, lv, i0, j0, i1, j1, wt, fro, fco, dist = row_tables(dxr, dy, radius, sin_a, cos_a,
                                                                near, coarse)
        distp32 = np.zeros((nd, dist.shape[1] + 1), np.float32)  # [a, k + 1] = dist[a, k]
        distp32[:, 1:] = dist
        dx32 = np.float32(dxr)
        for i in range(ncol):
            c = c0 + i
            dsum[i] = 0.0
            tsum[i] = 0.0
            if z[r, c] > ninf:
                zp[i] = z[r, c]
                gxc, gyc = _gradient(z, r, c, dxr, dy)
                gx[i] = gxc * zscale
                gy[i] = gyc * zscale
            else:
                zp[i] = np.inf  # no sample ever rises above an invalid P
                gx[i] = 0.0
                gy[i] = 0.0
            zp32[i] = np.float32(zp[i])
        for a in range(nd):
            sa = sin_a[a]
            ca = cos_a[a]
            # the far cells' maximum nearest to P: the extreme facing P along the major axis
            # and the one facing P along the minor axis (the nearer of the two counts)
            face_c = 0 if sa > 0 else 1
            face_r = 3 if ca > 0 else 2
            for i in range(ncol):
                sv[i] = gx[i] * sa + gy[i] * ca
                sv32[i] = np.float32(sv[i])
                bmax[i] = sv32[i] if zp[i] < np.inf else np.float32(np.inf)
                dacc[i] = 0.0
                tprv[i] = np.float32(0.0)
            tangent_weights(ncol, sv, paired, a < nd // 2, tsum)
            recb[:] = 0
            n = 0
            # all pixels of the row together, sample by sample: 1) the elevation tangent of
            # each pixel's ray at sample k (vectorised loops); 2) where it rises above the
            # running maximum (a vectorised loop into bytes); 3) those pixels, 64 at a time:
            # the band of rays between the old maximum and the new one, buffered and
            # evaluated in batches, and the new maximum. Each pixel's bands come in the
            # order of its samples. Pixels whose ray has left the array drop out (the range
            # only shrinks).
            lo = 0
            hi = ncol
            for k in range(nk[a]):
                iv = zscale / dist[a, k]
                lev = lv[a, k]
                lo_was = lo
                hi_was = hi
                if lev == 0:
                    ia = r + i0[a, k]
                    ib = r + i1[a, k]
                    if min(ia, ib) < 0 or max(ia, ib) >= rows:
                        break  # the ray leaves the array; later samples are further out
                    ja = j0[a, k]
                    jb = j1[a, k]
                    lo = max(lo, -min(ja, jb) - c0)
                    hi = min(hi, cols - max(ja, jb) - c0)
                    if hi <= lo:
                        break
                    w = wt[a, k]
                    za_row = z[ia, c0 + lo + ja:c0 + hi + ja]
                    zb_row = z[ib, c0 + lo + jb:c0 + hi + jb]
                    zp_s = zp[lo:hi]
                    t_s = tcur[lo:hi]
                    for i in range(np.uint64(hi - lo)):  # (unsigned: no negative-index fix-ups)
                        za = za_row[i]
                        t_s[i] = ((za + w * (zb_row[i] - za)) - zp_s[i]) * iv
                else:
                    # the highest pixel of the level-lev cell the ray passes through here,
                    # at its own distance from P
                    gr = origin_r + r
                    iy = (int(math.floor(gr + fro[a, k] + 0.5)) >> lev) - pr0[lev]
                    if iy < 0 or iy >= pnr[lev]:
                        break
                    ax = origin_c + c0 + fco[a, k] + 0.5
                    ncl = pnc[lev]
                    n0 = int(math.floor(ax))
                    while lo < hi and ((n0 + lo) >> lev) - pc0[lev] < 0:
                        lo += 1
                    while hi > lo and ((n0 + hi - 1) >> lev) - pc0[lev] >= ncl:
                        hi -= 1
                    if hi <= lo:
                        break
                    # cell by cell: the cell's maximum and its extremes facing P, spread over
                    # the pixels that see that cell here (a run of up to 2**lev); then the
                    # tangents of all of them in one vectorised loop
                    base = poff[lev] + iy * ncl - pc0[lev]
                    i = lo
                    while i < hi:
                        cell = (n0 + i) >> lev
                        q = base + cell
                        h32 = pyr[q]  # float32 heights: h32 - zp32 == float32(h - zp)
                        # row offsets in metres; column offsets from pixel j: (mc - j) pixels
                        er = np.float32((np.int64(arg[q, face_c, 0]) + origin_r - gr) * dy)
                        mc = np.float32(np.int64(arg[q, face_c, 1]) - c0)
                        er2 = np.float32((np.int64(arg[q, face_r, 0]) + origin_r - gr) * dy)
                        mc2 = np.float32(np.int64(arg[q, face_r, 1]) - c0)
                        ee = er * er
                        ee2 = er2 * er2
                        end = min(hi, ((cell + 1) << lev) - n0)
                        # unsigned (i >= 0): without negative-index fix-ups the run is
                        # stored 4 or 8 wide (signed: one by one, ~10 % of the kernel)
                        for j in range(np.uint64(i), np.uint64(end)):
                            cell_h[j] = h32
                            cell_ee[j] = ee
                            cell_mc[j] = mc
                            cell_ee2[j] = ee2
                            cell_mc2[j] = mc2
                        i = end
                    # slices indexed from 0, unsigned indices and the column as a float32
                    # array: a loop without index fix-ups or integer conversions (8 wide)
                    h_s = cell_h[lo:hi]
                    ee_s = cell_ee[lo:hi]
                    mc_s = cell_mc[lo:hi]
                    ee2_s = cell_ee2[lo:hi]
                    mc2_s = cell_mc2[lo:hi]
                    zp_r = zp32[lo:hi]
                    jf_r = colf[lo:hi]
                    t_r = tcur[lo:hi]
                    for j in range(np.uint64(hi - lo)):
                        dh = h_s[j] - zp_r[j]  # (-inf above an invalid P: no record)
                        fj = jf_r[j]
                        ec = (mc_s[j] - fj) * dx32
                        ec2 = (mc2_s[j] - fj) * dx32
                        da = ee_s[j] + ec * ec
                        db = ee2_s[j] + ec2 * ec2
                        # the larger tangent: the nearer point above P, the farther below
                        lt = da < db
                        dnear = da if lt else db
                        dfar = db if lt else da
                        d2 = dnear if dh >= np.float32(0.0) else dfar
                        t_r[j] = dh * (zs32 / np.sqrt(d2))
                # pixels that dropped out record nothing more
                for i in range(lo_was, lo):
                    recb[i] = 0
                for i in range(hi, hi_was):
                    recb[i] = 0
                bm_s = bmax[lo:hi]
                t_s = tcur[lo:hi]
                rb_s = recb[lo:hi]
                for i in range(np.uint64(hi - lo)):
                    rb_s[i] = np.uint8(1) if t_s[i] > bm_s[i] else np.uint8(0)  # (not nodata)
                d32 = distp32[a, k + 1]
                dp32 = distp32[a, k]
                for wq in range(lo >> 6, ((hi - 1) >> 6) + 1):
                    m = _U0
                    for b in range(8):  # 8 bytes of 0/1 -> 8 bits
                        m |= ((rec64[wq * 8 + b] * _PACK) >> np.uint64(56)) << np.uint64(8 * b)
                    if m == _U0:
                        continue
                    if n + 64 * pieces > cap:
                        flush(n, pix, rb0, rdt, rs, rp, rd, rdp, decay, dbuf, dacc)
                        n = 0
                    while m != _U0:
                        i = wq * 64 + int(_ctz(m))
                        m &= m - _U1
                        t = tcur[i]
                        bm = bmax[i]
                        tprev = tprv[i]
                        den = np.float32(1.0) + bm * t
                        dt = t - bm
                        if den > np.float32(0.0) and dt < _TAN_SUB32 * den:  # narrow band
                            pix[n] = i
                            rb0[n] = bm
                            rdt[n] = dt
                            rs[n] = sv32[i]
                            rp[n] = tprev
                            rd[n] = d32
                            rdp[n] = dp32
                            n += 1
                        else:
                            n_wide = n
                            n = split_band(n, float(bm), float(t), sv[i], tprev, d32, dp32,
                                           rb0, rdt, rs, rp, rd, rdp)
                            pix[n_wide:n] = i
                        bmax[i] = t
                tcur, tprv = tprv, tcur
            flush(n, pix, rb0, rdt, rs, rp, rd, rdp, decay, dbuf, dacc)
            for i in range(ncol):
                dsum[i] += dacc[i]
        for i in range(ncol):
            if zp[i] < np.inf:
                wv = 1.0 - dsum[i] / tsum[i]
                out[r - r0, i] = wv if wv > 0.0 else 0.0  # (dsum >= 0; <= tsum up to rounding)
            else:
                out[r - r0, i] = np.nan
