"""Compiled (numba) kernels of :mod:`obscurance.encoding`: one pass, no temporaries,
statistics gathered on the way.

Kept apart so that importing the package (the writer process, the CLI) does not load numba.
"""

import math

import numpy as np
from ._jit import njit


@njit(cache=True, nogil=True)
def to_byte(w, out, histogram):
    """``1 + round(254 w)`` (0 where NaN) into ``out``; counts of each value into ``histogram``."""
    rows, cols = w.shape
    for r in range(rows):
        for c in range(cols):
            v = w[r, c]
            if math.isnan(v):
                code = 0
            else:
                v = min(max(v, 0.0), 1.0)
                code = np.uint8(1 + np.rint(v * np.float32(254.0)))
            out[r, c] = code
            histogram[code] += 1


#: The tone is looked up by the occlusion A = -ln W: by the bits of A as a float64 shifted
#: right by this many bits, i.e. by its exponent and 8 bits of mantissa (buckets 0.4 % wide,
#: narrower than any step of the tone, which are at least 2 % of A apart above the floor).
TONE_BUCKET_SHIFT = 44
#: The bucket of A = 2^-24 (below it every W is 255: the first step is at A = 2.2e-5).
TONE_FIRST_BUCKET = (1023 - 24) << 8
#: Buckets up to A = 2^4 (from A = 0.5 on, the tone is 1).
TONE_BUCKETS = 28 << 8


@njit(cache=True, nogil=True)
def tone_of_occlusion(a, floor, span):
    """The obscurance tone of one occlusion A = -ln W >= 0 (float64, not NaN):
    ``255 - round(254 t)``, ``t = min(1, ln(1 + A / floor) / span)``."""
    t = min(math.log1p(a / floor) / span, 1.0)
    return 255 - int(np.rint(254.0 * t))


@njit(cache=True, nogil=True)
def tone_table(floor, span):
    """Per bucket of A (see :data:`TONE_BUCKET_SHIFT`): the tone at the bucket's first value
    and the first A of the bucket at which the tone is one lower (``inf`` if it holds no
    step), found by bisection on the float64 values, so the lookup gives exactly
    :func:`tone_of_occlusion`; a bucket with more than one step (none, with these constants)
    is marked with code 0 and computed exactly."""
    codes = np.zeros(TONE_BUCKETS, dtype=np.int64)
    steps = np.full(TONE_BUCKETS, np.inf)
    bits = np.empty(1, dtype=np.int64)
    for b in range(TONE_BUCKETS):
        start = np.int64(TONE_FIRST_BUCKET + b) << TONE_BUCKET_SHIFT
        end = start + (np.int64(1) << TONE_BUCKET_SHIFT) - 1
        bits[0] = start
        first = tone_of_occlusion(bits.view(np.float64)[0], floor, span)
        bits[0] = end
        last = tone_of_occlusion(bits.view(np.float64)[0], floor, span)
        if first == last:
            codes[b] = first
        elif last == first - 1:
            low, high = start, end  # tone(low) == first, tone(high) == last
            while high - low > 1:
                mid = low + (high - low) // 2
                bits[0] = mid
                if tone_of_occlusion(bits.view(np.float64)[0], floor, span) == first:
                    low = mid
                else:
                    high = mid
            codes[b] = first
            bits[0] = high
            steps[b] = bits.view(np.float64)[0]
    return codes, steps


@njit(cache=True, nogil=True)
def to_tone_byte(w, codes, steps, out, histogram, floor, span):
    """The obscurance tone of ``w`` (:func:`tone_of_occlusion` of A = -ln W; 255 for W >= 1,
    1 for W <= 0, 0 where NaN) into ``out``, looked up in :func:`tone_table`'s ``codes`` and
    ``steps`` where it can be; counts of each value into ``histogram``."""
    rows, cols = w.shape
    bits = np.empty(1, dtype=np.int64)
    for r in range(rows):
        for c in range(cols):
            v = np.float64(w[r, c])
            if math.isnan(v):
                code = 0
            elif v >= 1.0:
                code = 255
            elif v <= 0.0:
                code = 1
            else:
                a = -math.log(v)
                bits.view(np.float64)[0] = a
                b = (bits[0] >> TONE_BUCKET_SHIFT) - TONE_FIRST_BUCKET
                if b < 0:
                    code = 255
                elif b < TONE_BUCKETS and codes[b] != 0:
                    code = codes[b] - (1 if a >= steps[b] else 0)
                else:
                    code = tone_of_occlusion(a, floor, span)
            out[r, c] = code
            histogram[code] += 1


@njit(cache=True, nogil=True)
def to_float(w, out, nodata, sums, histogram):
    """W clipped to [0, 1] (``nodata`` where NaN) into ``out``; ``sums`` gets count, sum,
    sum of squares, minimum and maximum of the valid values (float64), ``histogram`` the
    counts of ``floor(v * (bins - 1) + 0.5)``."""
    rows, cols = w.shape
    top = histogram.shape[0] - 1
    for r in range(rows):
        for c in range(cols):
            v = w[r, c]
            if math.isnan(v):
                out[r, c] = nodata
                continue
            v = min(max(v, np.float32(0.0)), np.float32(1.0))
            out[r, c] = v
            d = np.float64(v)
            sums[0] += 1.0
            sums[1] += d
            sums[2] += d * d
            sums[3] = min(sums[3], d)
            sums[4] = max(sums[4], d)
            histogram[int(d * top + 0.5)] += 1


@njit(cache=True, nogil=True)
def _is_flat(dem, r, c):
    """Whether the height at ``dem[r, c]`` equals all eight neighbours' (a flat water surface
    or a constant area; a missing neighbour or the array's edge is not flat)."""
    rows, cols = dem.shape
    z = dem[r, c]
    if r < 1 or c < 1 or r + 1 >= rows or c + 1 >= cols:
        return False
    for dr in range(-1, 2):
        for dc in range(-1, 2):
            if dem[r + dr, c + dc] != z:  # NaN (nodata) differs from everything
                return False
    return True


@njit(cache=True, nogil=True)
def terrain_counts_byte(out, dem, r0, c0, histogram):
    """Counts of the byte values of ``out`` at pixels that are not flat in ``dem`` (whose
    pixel ``(r0, c0)`` is ``out``'s ``(0, 0)``); nodata (0) is not counted."""
    rows, cols = out.shape
    for r in range(rows):
        for c in range(cols):
            code = out[r, c]
            if code != 0 and not _is_flat(dem, r + r0, c + c0):
                histogram[code] += 1


@njit(cache=True, nogil=True)
def terrain_counts_float(out, nodata, dem, r0, c0, histogram):
    """As :func:`terrain_counts_byte` for float values in [0, 1], binned as :func:`to_float`
    bins them."""
    rows, cols = out.shape
    top = histogram.shape[0] - 1
    for r in range(rows):
        for c in range(cols):
            v = out[r, c]
            if v != nodata and not _is_flat(dem, r + r0, c + c0):
                histogram[int(np.float64(v) * top + 0.5)] += 1
