"""Compiled (numba) kernels of the relief: cast shadows (the sweep and the brute-force march)
and the fused direct light; see :mod:`..relief`.

Kept apart so that importing the package (the writer process, the CLI) does not load numba.
"""

import math  # noqa: F401 - used by the kernel

import numpy as np  # noqa: F401 - used by the kernel

from .._jit import numba


@numba.njit(cache=True, nogil=True)
def shadow_kernel(z, dx_m, dy_m, sin_az, cos_az, tan_alt, max_len, zmax, lit):  # pragma: no cover - compiled
    rows, cols = z.shape
    for r in range(rows):
        # pixel steps per metre towards the light: east = +col, north = -row
        pc = sin_az / dx_m[r]
        pr = -cos_az / dy_m
        major = max(abs(pc), abs(pr))
        sc = pc / major
        sr = pr / major
        step_m = 1.0 / major
        rise = step_m * tan_alt
        nsteps = int(max_len / step_m + 1e-9)
        row_major = abs(pr) >= abs(pc)
        for c in range(cols):
            z0 = z[r, c]
            if z0 != z0:
                continue
            for k in range(1, nsteps + 1):
                h = z0 + k * rise
                if h >= zmax:
                    break
                fr = r + k * sr
                fc = c + k * sc
                if row_major:
                    rr = int(round(fr))
                    c0 = int(math.floor(fc))
                    t = fc - c0
                    if rr < 0 or rr >= rows or c0 < -1 or c0 >= cols:
                        break
                    za = z[rr, c0] if 0 <= c0 < cols else np.nan
                    zb = z[rr, c0 + 1] if 0 <= c0 + 1 < cols else np.nan
                else:
                    cc = int(round(fc))
                    r0 = int(math.floor(fr))
                    t = fr - r0
                    if cc < 0 or cc >= cols or r0 < -1 or r0 >= rows:
                        break
                    za = z[r0, cc] if 0 <= r0 < rows else np.nan
                    zb = z[r0 + 1, cc] if 0 <= r0 + 1 < rows else np.nan
                if za != za:
                    zt = zb
                elif zb != zb:
                    zt = za
                else:
                    zt = za + t * (zb - za)
                if zt > h:
                    lit[r, c] = False
                    break



@numba.njit(cache=True, nogil=True)
def _line_height(z, r, f, c):  # pragma: no cover - compiled
    """Height of a sweep line at window column ``c``, ``f`` of a pixel above window row ``r``.

    ``z[r - 1, c] f + z[r, c] (1 - f)``; one of them nodata (NaN) or outside the window: the
    other; both: -inf (never blocks the light).
    """
    rows = z.shape[0]
    za = z[r, c] if 0 <= r < rows else np.nan
    if f == 0.0:
        return za if za == za else -np.inf
    zb = z[r - 1, c] if 0 <= r - 1 < rows else np.nan
    if za != za:
        return zb if zb == zb else -np.inf
    if zb != zb:
        return za
    return za + f * (zb - za)


@numba.njit(cache=True, nogil=True)
def _sampled_columns(sc, n, c0, c1, cols):  # pragma: no cover - compiled
    """The window columns ``[s_lo, s_hi)`` a sweep line is sampled on: the crop's and ``n``
    more towards the light (column ``+sc``), within the window."""
    if sc > 0:
        return c0, min(cols, c1 + n)
    return max(0, c0 - n), c1


@numba.njit(cache=True, nogil=True)
def _line_offsets(q, s_lo, width, origin_c):  # pragma: no cover - compiled
    """``K(col) = floor(-q col)`` and ``f(col) = -q col - K`` in [0, 1) at the ``width``
    sampled columns from window column ``s_lo`` (``col`` global: ``+ origin_c``)."""
    kk = np.empty(width, np.int64)
    ff = np.empty(width)
    for i in range(width):
        x = -q * (s_lo + i + origin_c)
        k = math.floor(x)
        kk[i] = k
        ff[i] = x - k
    return kk, ff


@numba.njit(cache=True, nogil=True)
def _line_range(kk, s_lo, r0, r1, c0, c1, origin_r):  # pragma: no cover - compiled
    """The first and last sweep line ``j`` that bounds a pixel of the crop: pixel
    ``(r, c)`` lies between lines ``r + K(c)`` and ``r + K(c) + 1`` (global rows)."""
    k_lo = kk[c0 - s_lo]
    k_hi = kk[c0 - s_lo]
    for c in range(c0, c1):
        k_lo = min(k_lo, kk[c - s_lo])
        k_hi = max(k_hi, kk[c - s_lo])
    return r0 + origin_r + k_lo, r1 - 1 + origin_r + k_hi + 1


@numba.njit(cache=True, nogil=True)
def _line_samples(j, q, origin_r, origin_c, r0, r1, s_lo, width, o_first, o_last, sc,
                  n):  # pragma: no cover - compiled
    """The sample indices ``[i_lo, i_hi)`` line ``j`` needs: the crop's columns (sample
    indices ``[o_first, o_last)``) where the line is within a row of the crop (its pixels
    lie between this line and the next), with two columns to spare, and ``n`` more towards
    the light. A sample elsewhere is in no pixel's window; none: ``(0, 0)``."""
    if q == 0.0:
        y = j - origin_r
        o_lo, o_hi = (o_first, o_last) if r0 - 2 <= y <= r1 + 1 else (0, 0)
    else:
        ca = (origin_r + r0 - 2 - j) / q - origin_c - s_lo
        cb = (origin_r + r1 + 1 - j) / q - origin_c - s_lo
        o_lo = max(o_first, int(math.floor(min(ca, cb))) - 2)
        o_hi = min(o_last, int(math.ceil(max(ca, cb))) + 3)
    if o_hi <= o_lo:
        return 0, 0
    if sc > 0:
        return o_lo, min(width, o_hi + n)
    return max(0, o_lo - n), o_hi


@numba.njit(cache=True, nogil=True)
def _sample_line(z, g, j, kk, ff, s_lo, i_lo, i_hi, origin_r, origin_c, sc,
                 drop):  # pragma: no cover - compiled
    """``g[i] = h(c) - u(c) drop`` on line ``j`` for the samples ``[i_lo, i_hi)`` (window
    column ``c = s_lo + i``, ``u = sc * global column``): the line's height less the light
    ray's rise to it; ``-inf`` where the line is outside the window's rows."""
    for i in range(i_lo, i_hi):
        c = s_lo + i
        g[i] = (_line_height(z, j - kk[i] - origin_r, ff[i], c)
                - drop * (sc * (c + origin_c)))


@numba.njit(cache=True, nogil=True)
def _sliding_maximum(g, dq, m_cur, i_lo, i_hi, s_lo, c0, c1, n, sc, drop,
                     origin_c):  # pragma: no cover - compiled
    """``m_cur[c - c0] = M(c) = max_{k=1..n} g(c + sc k) + u(c) drop`` for the crop's
    columns among the samples ``[i_lo, i_hi)`` (``-inf``: no sample in the window), by a
    monotone deque ``dq`` of sample indices walking away from the light."""
    head = 0
    tail = 0
    for step in range(max(i_hi - i_lo, 0)):
        i = i_hi - 1 - step if sc > 0 else i_lo + step
        c = s_lo + i
        # the window of column c holds the samples c + sc, ..., c + sc n
        while head < tail and abs(dq[head] - i) > n:
            head += 1
        if c0 <= c < c1:
            if head < tail:
                m_cur[c - c0] = g[dq[head]] + drop * (sc * (c + origin_c))
            else:
                m_cur[c - c0] = -np.inf
        while head < tail and g[dq[tail - 1]] <= g[i]:
            tail -= 1
        dq[tail] = i
        tail += 1


@numba.njit(cache=True, nogil=True)
def _shade_between_lines(z, j, kk, ff, s_lo, origin_r, r0, r1, c0, m_prev, prev_lo, prev_hi,
                         m_cur, cur_lo, cur_hi, lit, margin,
                         fill):  # pragma: no cover - compiled
    """The pixels between lines ``j - 1`` and ``j``: one per column ``[cur_lo, cur_hi)``
    where line ``j`` is within a row of the window (elsewhere the pixel is outside it).
    The light's ray clears the pixel at ``(1 - f) M_{j-1} + f M_j`` (``m_prev`` valid on
    ``[prev_lo, prev_hi)``); above the pixel's height: ``lit`` cleared; ``margin`` (when
    ``fill``) gets that height above the pixel's."""
    for c in range(cur_lo, cur_hi):
        i = c - s_lo
        r = j - 1 - kk[i] - origin_r
        if r < r0 or r >= r1:
            continue
        zp = z[r, c]
        if zp != zp:
            continue
        f = ff[i]
        ma = m_prev[c - c0] if prev_lo <= c < prev_hi else -np.inf
        mb = m_cur[c - c0]
        if f == 0.0 or mb == -np.inf:
            t = ma
        elif ma == -np.inf:
            t = mb
        else:
            t = ma + f * (mb - ma)
        if t > zp:
            lit[r - r0, c - c0] = False
        if fill:
            margin[r - r0, c - c0] = t - zp


@numba.njit(cache=True, nogil=True)
def shadow_sweep_kernel(z, origin_r, origin_c, q, sc, drop, n, r0, r1, c0, c1,
                        lit, margin):  # pragma: no cover - compiled
    """Cast shadows by sweeps along the light, for the columns-dominant case.

    Sweep line ``j`` is the line ``row = j + q * col`` in global pixel coordinates
    (``origin_r``, ``origin_c``: the global row and column of ``z[0, 0]``), written
    ``row = j - K(col) - f(col)`` with ``K = floor(-q col)`` and ``f = -q col - K`` in [0, 1),
    so that every window computes the same numbers. One column step towards the light
    (column ``+sc``) is one ground step, over which the light's ray rises by ``drop``. On each
    line the heights ``h`` of its samples (one per column, linear across the two pixels the
    line passes between) give for every column ``c``
    ``M(c) = max_{k=1..n} h(c + sc k) - k drop``: a sliding-window maximum (monotone deque)
    of ``g = h - u drop``, ``u = sc * global column``, plus ``u(c) drop``. Pixel ``(r, c)``
    lies between lines ``j = row + K(c)`` (``f`` below it) and ``j + 1``; it is in shadow when
    ``(1 - f) M_j(c) + f M_{j+1}(c)`` rises above its height, and then ``lit[r - r0, c - c0]``
    is cleared (it is never set). Unless ``margin`` is empty, ``margin[r - r0, c - c0]`` gets
    that height above the pixel's (``-inf``: none; left as it was where not computed).
    """
    fill = margin.shape[0] > 0
    cols = z.shape[1]
    if r1 <= r0 or c1 <= c0:
        return
    s_lo, s_hi = _sampled_columns(sc, n, c0, c1, cols)
    width = s_hi - s_lo
    kk, ff = _line_offsets(q, s_lo, width, origin_c)
    j_lo, j_hi = _line_range(kk, s_lo, r0, r1, c0, c1, origin_r)
    g = np.empty(width)
    m_prev = np.empty(c1 - c0)
    m_cur = np.empty(c1 - c0)
    dq = np.empty(width + 1, np.int64)  # monotone deque of sample indices (max of g)
    prev_lo, prev_hi = c0, c0  # the crop's columns whose M the previous line gave
    o_first = c0 - s_lo  # the crop's columns, as sample indices
    o_last = c1 - s_lo
    for j in range(j_lo, j_hi + 1):
        i_lo, i_hi = _line_samples(j, q, origin_r, origin_c, r0, r1, s_lo, width, o_first,
                                   o_last, sc, n)
        _sample_line(z, g, j, kk, ff, s_lo, i_lo, i_hi, origin_r, origin_c, sc, drop)
        # the crop's columns whose M this line gives (elsewhere -inf: the line is outside
        # the window there)
        cur_lo = max(c0, s_lo + i_lo)
        cur_hi = min(c1, s_lo + i_hi)
        _sliding_maximum(g, dq, m_cur, i_lo, i_hi, s_lo, c0, c1, n, sc, drop, origin_c)
        if j > j_lo:
            _shade_between_lines(z, j, kk, ff, s_lo, origin_r, r0, r1, c0, m_prev, prev_lo,
                                 prev_hi, m_cur, cur_lo, cur_hi, lit, margin, fill)
        m_prev, m_cur = m_cur, m_prev
        prev_lo, prev_hi = cur_lo, cur_hi


@numba.njit(cache=True, nogil=True)
def relief_kernel(z, dx_m, dy_m, r0, r1, c0, c1, sin_az, cos_az, sin_alt, cos_alt, intensity,
                  multi_towards, lit, use_lit, w, ambient, diffuse, out, soft, use_soft,
                  sky_ratio, use_sky):  # pragma: no cover
    """``clip(ambient W + diffuse I_S, 0, 1)`` for the crop ``[r0, r1) x [c0, c1)`` of ``z``.

    The same formulas as :func:`..relief.relief_shading` (Horn's gradient with missing
    neighbours taking the centre's value, Lambert per light, gdaldem's multidirectional
    weights when ``multi_towards`` holds each light's direction angle, cast shadows from
    ``lit[light]`` when ``use_lit``), in one pass and only where the result is kept.
    ``w`` is W on the crop (ignored when ``ambient == 0``); NaN where ``z`` or W is NaN.
    ``use_soft``: each light's term is weighted by the visible fraction ``soft[light]`` of its
    disc (soft shadows) instead; ``use_sky``: W is multiplied by ``sky_ratio`` (the ambient
    term under a sky model). Without them the arithmetic is that of hard shadows and W alone.
    """
    rows, cols = z.shape
    nl = sin_az.shape[0]
    multi = multi_towards.shape[0] == nl
    for r in range(r0, r1):
        inv8x = 1.0 / (8.0 * dx_m[r])
        inv8y = 1.0 / (8.0 * dy_m)
        for c in range(c0, c1):
            e = z[r, c]
            wv = w[r - r0, c - c0] if ambient != 0.0 else 0.0
            if e != e or wv != wv:
                out[r - r0, c - c0] = np.nan
                continue
            a = z[r - 1, c - 1] if r > 0 and c > 0 else e
            b = z[r - 1, c] if r > 0 else e
            cc = z[r - 1, c + 1] if r > 0 and c + 1 < cols else e
            d = z[r, c - 1] if c > 0 else e
            f = z[r, c + 1] if c + 1 < cols else e
            g = z[r + 1, c - 1] if r + 1 < rows and c > 0 else e
            h = z[r + 1, c] if r + 1 < rows else e
            i = z[r + 1, c + 1] if r + 1 < rows and c + 1 < cols else e
            a = a if a == a else e
            b = b if b == b else e
            cc = cc if cc == cc else e
            d = d if d == d else e
            f = f if f == f else e
            g = g if g == g else e
            h = h if h == h else e
            i = i if i == i else e
            de = ((cc + 2.0 * f + i) - (a + 2.0 * d + g)) * inv8x
            dn = ((a + 2.0 * b + cc) - (g + 2.0 * h + i)) * inv8y
            norm = 1.0 / math.sqrt(1.0 + de * de + dn * dn)
            aspect = math.atan2(-dn, -de) if multi else 0.0
            total = 0.0
            for k in range(nl):
                if use_lit and not lit[k, r - r0, c - c0]:
                    continue
                fraction = soft[k, r - r0, c - c0] if use_soft else 1.0
                if fraction <= 0.0:
                    continue
                ci = (sin_alt[k] - cos_alt[k] * (de * sin_az[k] + dn * cos_az[k])) * norm
                if ci <= 0.0:
                    continue
                term = ci * intensity[k]
                if use_soft:
                    term = term * fraction
                if multi:
                    cw = math.cos(aspect - multi_towards[k])
                    term = term * (0.5 * cw * cw)
                total += term
            if use_sky:
                wv = wv * sky_ratio[r - r0, c - c0]
            v = diffuse * total + ambient * wv
            out[r - r0, c - c0] = min(max(v, 0.0), 1.0)
