"""The horizon method's sampler (numba): which samples a ray takes, and the terrain it reads
there; see :mod:`.horizon` ("Far field") for what it computes.

A kernel that marches rays the way the horizon integral does (the obscurance row kernel in
:mod:`._horizon_kernels`; a per-direction horizon-angle kernel) calls, per raster:

1. :func:`far_levels` (how many levels a radius needs), :func:`far_field_arrays` and
   :func:`build_far_field` (the sliding-window maxima of ``z``, with where each maximum is);

then per row ``r`` of ``z`` (column spacing ``dxr``):

2. :func:`row_tables` (per direction: the samples' count, levels, offsets and distances);

and per direction ``a`` and sample ``k`` of that row, all pixels of the row at once:

3. :func:`sample_tangents`: the elevation tangent from each pixel ``P`` of columns ``[c0 + lo,
   c0 + hi)`` to its ray's sample ``k`` (``(h - z_P) * zscale / d``), and the range of pixels
   whose ray is still inside the array.

:func:`gradient` is the pixels' normal both kernels use (the horizon's tangent plane, the
sky's). The horizon kernels and the sky's (:mod:`._sky_kernels`: the running maximum of
:func:`sample_tangents`) call these; :func:`.horizon.sample_schedule` gives ``near``,
``coarse`` and the levels for a radius.

Every pixel's samples are a function of the terrain at fixed offsets from it (the far field's
windows are centred on the ray, not anchored to a grid), so the result is the same for any
window of the raster that holds the pixel's reach (:func:`far_reach_px`).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import numba as nb  # (first: numba is set up there)
from llvmlite import ir  # noqa: E402
from numba.core import types  # noqa: E402
from numba.extending import intrinsic  # noqa: E402

MAX_LEVEL = 15  # windows of up to 2**15 px: the offsets of a maximum fit int16
_SNAP = 1e-9  # sample offsets this close to a whole pixel are snapped to it


@nb.njit(cache=True, nogil=True, error_model="numpy")
def sample_steps(nsteps, near, coarse):
    """Dominant-axis offsets (in ray steps) of the samples of a ray of ``nsteps`` steps, and
    the far-field level of each: every step up to ``near`` (level 0: the DEM itself), then in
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


def far_levels(radius_px: float, near: int, coarse: int) -> int:
    """Highest far-field level a ray of ``radius_px`` pixels (of its step) reaches (0: none)."""
    if near <= 0:
        return 0
    octave = 0
    while octave + coarse < MAX_LEVEL and (near << octave) + (1 << (octave + 1 + coarse)) \
            <= radius_px:
        octave += 1
    return octave + coarse if octave else 0


def far_reach_px(levels: int) -> int:
    """Pixels a far sample's window reaches beyond the sample (half its width, plus one)."""
    return (1 << (levels - 1)) + 1 if levels > 0 else 0


@nb.njit(cache=True, nogil=True, error_model="numpy")
def row_tables(dxr, dy, radius, sin_a, cos_a, near, coarse):
    """Per-direction ray samples for a row with column spacing ``dxr``.

    Returns ``nk, lv, i0, j0, i1, j1, wt, fro, fco, dist``: direction ``a`` has ``nk[a]``
    samples; sample ``k`` (0-based) lies at ground distance ``dist[a, k]`` on the ray, at
    ``(fro, fco)[a, k]`` pixels (rows south +, columns east +) from P; ``lv[a, k]`` is its
    level. Level 0: its height is ``z[r + i0, c + j0] * (1 - wt) + z[r + i1, c + j1] * wt``
    (linear along the minor axis); level ``l > 0``: the far field's window of ``2**l`` px
    around the sample (:func:`sample_tangents`).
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
    """Whether offset (r, c) is more extreme than (br, bc) in direction ``e``: 0 leftmost,
    1 rightmost, 2 topmost, 3 bottommost (ties: the smaller other coordinate)."""
    if e == 0:
        return c < bc or (c == bc and r < br)
    if e == 1:
        return c > bc or (c == bc and r < br)
    if e == 2:
        return r < br or (r == br and c < bc)
    return r > br or (r == br and c < bc)


def far_field_arrays(rows: int, cols: int, levels: int) -> tuple[np.ndarray, np.ndarray]:
    """Empty ``(height, offset)`` arrays for :func:`build_far_field`: float32 heights and the
    offsets in int8 up to level 8 (windows of 256 px: offsets in [-128, 127]), else int16:
    ``4 + 8`` or ``4 + 16`` bytes a pixel a level, and the margin. The offsets are planes
    ``offset[level, extreme, axis]`` of the raster's shape (a far sample reads a run of a
    row of four of them: contiguous loads)."""
    pad = (1 << (levels - 1)) if levels > 0 else 0
    plane = (rows + 2 * pad, cols + 2 * pad)
    height = np.empty((max(levels, 0),) + plane, np.float32)  # (the build writes every value)
    offset = np.empty((max(levels, 0), 4, 2) + plane, np.int8 if levels <= 8 else np.int16)
    return height, offset


def far_field_bytes_per_pixel(levels: int) -> float:
    """Bytes a pixel of :func:`far_field_arrays` (without the margin)."""
    return (12.0 if levels <= 8 else 20.0) * max(levels, 0)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def build_far_field(z, levels, height, offset):
    """Sliding-window maxima of ``z`` (nodata = -inf), and where each maximum is, into
    ``height`` and ``offset`` from :func:`far_field_arrays`.

    Returns ``(height, offset, pad)``. Level ``l`` (``1 <= l <= levels``) at pixel ``(i, j)``
    of ``z`` is the window of rows ``[i - h, i + h)`` and columns ``[j - h, j + h)``,
    ``h = 2**(l - 1)``, clipped to the array: ``height[l - 1, pad + i, pad + j]`` (float32)
    is its highest height and ``offset[l - 1, e, :, pad + i, pad + j] = (dr, dc)`` the offsets
    (int8 or int16) from ``(i, j)`` of four pixels of that height: ``e`` = 0 the leftmost,
    1 the rightmost, 2 the topmost, 3 the bottommost (a plateau's edge nearest to a pixel
    looking at the window from either side; ties: the smaller other coordinate). The levels are
    stored with ``pad = 2**(levels - 1)`` px of margin on every side (height -inf where a
    window holds no terrain), so that a window of level ``l`` is the four windows of level
    ``l - 1`` around it, clipped by the margin: four reads a pixel a level, and every value
    is a function of its window's terrain alone (no grid).
    """
    prow = height.shape[1]
    for lev in range(1, levels + 1):
        build_far_level(z, lev, levels, height, offset, 0, prow)
    return height, offset, (1 << (levels - 1)) if levels > 0 else 0


@nb.njit(cache=True, nogil=True, error_model="numpy")
def build_far_level(z, lev, levels, height, offset, i_first, i_end):
    """Level ``lev`` of :func:`build_far_field` (levels below it built) for the rows
    ``[i_first, i_end)`` of the padded arrays: rows are independent, so threads may share a
    level (each value is a function of the level below alone)."""
    rows, cols = z.shape
    ninf = np.float32(-np.inf)
    pad = (1 << (levels - 1)) if levels > 0 else 0
    prow = rows + 2 * pad
    pcol = cols + 2 * pad
    ext = np.zeros((4, 2), np.int64)
    # the windows of level lev - 1 centred q px off (level 1: the pixels [i - 1, i])
    qa = -1 if lev == 1 else -(1 << (lev - 2))
    qb = 0 if lev == 1 else 1 << (lev - 2)
    for i in range(i_first, i_end):
        for j in range(pcol):
            best = ninf
            ext[:] = 0
            for si in (qa, qb):
                ii = i + si
                if ii < 0 or ii >= prow:
                    continue  # (never needed by the array's own windows)
                for sj in (qa, qb):
                    jj = j + sj
                    if jj < 0 or jj >= pcol:
                        continue
                    if lev == 1:
                        zi = ii - pad
                        zj = jj - pad
                        if zi < 0 or zi >= rows or zj < 0 or zj >= cols:
                            continue
                        v = np.float32(z[zi, zj])
                    else:
                        v = height[lev - 2, ii, jj]
                    if v == ninf or v < best:
                        continue
                    for e in range(4):
                        dr = si
                        dc = sj
                        if lev > 1:
                            dr += np.int64(offset[lev - 2, e, 0, ii, jj])
                            dc += np.int64(offset[lev - 2, e, 1, ii, jj])
                        if v > best or _better(e, dr, dc, ext[e, 0], ext[e, 1]):
                            ext[e, 0] = dr
                            ext[e, 1] = dc
                    best = v
            height[lev - 1, i, j] = best
            for e in range(4):
                offset[lev - 1, e, 0, i, j] = offset.dtype.type(ext[e, 0])
                offset[lev - 1, e, 1, i, j] = offset.dtype.type(ext[e, 1])


@intrinsic
def _max_f32(typingctx, a, b):
    """``llvm.maxnum`` of two float32: the larger, the other where one is NaN (a plain
    ``max`` written back into its own array compiles to masked stores, slow on some CPUs;
    this compiles to ``vmaxps`` and a plain store)."""
    if a != types.float32 or b != types.float32:
        return None

    def codegen(context, builder, signature, args):
        f32 = ir.FloatType()
        fn = builder.module.declare_intrinsic("llvm.maxnum", [f32],
                                              ir.FunctionType(f32, [f32, f32]))
        return builder.call(fn, args)

    return types.float32(types.float32, types.float32), codegen


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def raise_maxima(bmax, t):
    """``bmax[i] = max(bmax[i], t[i])`` (float32; a NaN ``t`` leaves ``bmax``; ``bmax`` is
    never NaN), vectorised."""
    for i in range(np.uint64(bmax.shape[0])):
        bmax[i] = _max_f32(bmax[i], t[i])


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def gradient(z, r, c, dxr, dy):
    """Gradient ``(dz/deast, dz/dnorth)`` at a valid pixel, z units per metre: central
    differences, one-sided where a neighbour is nodata (-inf) or outside, zero where both
    are (the horizon method's normal)."""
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


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _far_tangent(dh, wr, wc, oc_r, oc_c, or_r, or_c, dy, dx, zscale):
    """Elevation tangent and ground distance (float32, metres) of a far window's highest
    pixel, ``dh`` above P, from the window's index ``(wr, wc)`` and the offsets of its two
    extremes facing P (``oc``: along the columns, ``or``: along the rows): the nearer of the
    two for a pixel above P (the larger tangent), the farther below; ``dh = -inf`` (nodata,
    or P invalid) gives tangent ``-inf``."""
    er = (wr + np.float32(oc_r)) * dy
    ec = (wc + np.float32(oc_c)) * dx
    er2 = (wr + np.float32(or_r)) * dy
    ec2 = (wc + np.float32(or_c)) * dx
    da = er * er + ec * ec
    db = er2 * er2 + ec2 * ec2
    lt = da < db
    dnear = da if lt else db
    dfar = db if lt else da
    d = np.sqrt(dnear if dh >= np.float32(0.0) else dfar)
    return dh * (zscale / d), d


@nb.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def sample_tangents(z, zscale, far, tables, r, a, k, sa, ca, c0, lo, hi, dxr, dy, zp, zp32,
                    tcur, dcur):
    """Elevation tangents of sample ``k`` of direction ``a`` for the pixels ``[c0 + lo, c0 +
    hi)`` of row ``r`` of ``z`` (``zscale`` metres per unit, nodata = -inf).

    ``far``: :func:`build_far_field`'s ``(height, offset, pad)``;
    ``tables``: :func:`row_tables` of row ``r``; ``sa, ca``: the direction's sine and cosine
    (east, north); ``zp``, ``zp32``: the pixels' own heights (float64, float32; ``inf`` where
    P is not valid: no sample rises above it), indexed from column ``c0``. Writes
    ``tcur[lo:hi]`` and, for a far sample (level > 0) and unless ``dcur`` is empty, the ground
    distance (metres, float32) of the pixel it reads into ``dcur[lo:hi]`` (an exact sample's
    is ``tables[9][a, k]``); returns the new ``(lo, hi)``: the pixels whose ray may still meet
    the array (``hi <= lo``: none, and none at any later sample). A sample off the array
    has tangent -inf (no terrain) while a far sample's window could still reach back into
    the array (within ``pad`` px of it); farther off, the ray stops (rays without far
    samples: at the edge). So a raster padded with nodata gives what the raster alone
    gives.

    Level 0 (near P): the linear interpolation of the two pixels straddling the ray, at the
    sample's distance. Level ``l``: the highest pixel of the window of ``2**l`` px centred
    on the sample (within half a pixel), at its own distance from P: of its extremes facing
    P along the two axes, the nearer for a pixel above P (the larger tangent), the farther
    below.
    """
    rows, cols = z.shape
    nk, lv, i0, j0, i1, j1, wt, fro, fco, dist = tables
    lev = lv[a, k]
    ninf = np.float32(-np.inf)
    height, offset, pad = far
    # a ray more than ``pad`` (the widest window's half-width) off the array never meets it
    # again (it moves away from the edge it crossed); closer, a far sample's window may
    # reach back into it (rays without far samples have pad 0: they stop at the edge)
    if lev == 0:
        iv = zscale / dist[a, k]
        ia = r + i0[a, k]
        ib = r + i1[a, k]
        if min(ia, ib) < -pad or max(ia, ib) >= rows + pad:
            return lo, lo
        ja = j0[a, k]
        jb = j1[a, k]
        lo = max(lo, -min(ja, jb) - c0 - pad)
        hi = min(hi, cols + pad - max(ja, jb) - c0)
        if hi <= lo:
            return lo, hi
        vlo = max(lo, -min(ja, jb) - c0)  # the pixels whose sample is on the array
        vhi = min(hi, cols - max(ja, jb) - c0)
        if min(ia, ib) < 0 or max(ia, ib) >= rows:
            vhi = vlo
        if vhi <= vlo:
            tcur[lo:hi] = ninf  # off the array: no terrain
            return lo, hi
        tcur[lo:vlo] = ninf  # (the pixels of the range whose sample is off the array)
        tcur[vhi:hi] = ninf
        w = wt[a, k]
        za_row = z[ia, c0 + vlo + ja:c0 + vhi + ja]
        zb_row = z[ib, c0 + vlo + jb:c0 + vhi + jb]
        zp_s = zp[vlo:vhi]
        t_s = tcur[vlo:vhi]
        for i in range(np.uint64(vhi - vlo)):  # (unsigned: no negative-index fix-ups)
            za = za_row[i]
            t_s[i] = ((za + w * (zb_row[i] - za)) - zp_s[i]) * iv
        return lo, hi
    # the window's index: the pixel whose window [-h, h) is centred on the sample; the far
    # field's margin holds every window that reaches into the array
    prow = height.shape[1]
    pcol = height.shape[2]
    wr = int(math.floor(fro[a, k])) + 1
    wc = int(math.floor(fco[a, k])) + 1
    ri = pad + r + wr
    if ri < 0 or ri >= prow:
        return lo, lo
    lo = max(lo, -(pad + c0 + wc))
    hi = min(hi, pcol - (pad + c0 + wc))
    if hi <= lo:
        return lo, hi
    lo_s = lo
    hi_s = hi
    face_c = 0 if sa > 0 else 1  # looking east, the window's leftmost pixel faces P
    face_r = 3 if ca > 0 else 2  # looking north, its bottommost
    first = pad + c0 + lo_s + wc
    end = pad + c0 + hi_s + wc
    h_s = height[lev - 1, ri, first:end]
    # the offsets of the two extremes facing P: four contiguous runs
    oc_r = offset[lev - 1, face_c, 0, ri, first:end]
    oc_c = offset[lev - 1, face_c, 1, ri, first:end]
    or_r = offset[lev - 1, face_r, 0, ri, first:end]
    or_c = offset[lev - 1, face_r, 1, ri, first:end]
    zp_r = zp32[lo_s:hi_s]
    t_r = tcur[lo_s:hi_s]
    zs32 = np.float32(zscale)
    dy32 = np.float32(dy)
    dx32 = np.float32(dxr)
    wr32 = np.float32(wr)
    wc32 = np.float32(wc)
    if dcur.shape[0] == 0:  # (tangents only: the sky's horizon angles)
        for j in range(np.uint64(hi_s - lo_s)):
            t_r[j] = _far_tangent(h_s[j] - zp_r[j], wr32, wc32, oc_r[j], oc_c[j], or_r[j],
                                  or_c[j], dy32, dx32, zs32)[0]
        return lo, hi
    d_r = dcur[lo_s:hi_s]
    for j in range(np.uint64(hi_s - lo_s)):
        t_r[j], d_r[j] = _far_tangent(h_s[j] - zp_r[j], wr32, wc32, oc_r[j], oc_c[j], or_r[j],
                                      or_c[j], dy32, dx32, zs32)
    return lo, hi
