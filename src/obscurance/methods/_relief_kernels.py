"""Compiled (numba) kernel of the relief's cast shadows; see :func:`..relief.cast_shadows`.

Kept apart so that importing the package (the writer process, the CLI) does not load numba.
"""

import math  # noqa: F401 - used by the kernel

import numba
import numpy as np  # noqa: F401 - used by the kernel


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
