"""The multiscale method's vectorised row kernels give the values of their plain forms, bit
for bit: exp(−A) rounded to float32 against the C library's ``exp``, and Φ's slopes of the
branch-free loop against the pixel-by-pixel one, next to voids and the array's edges."""

from __future__ import annotations

import math

import numpy as np
import pytest

from obscurance.methods._exp_kernels import A_MAX, exp_negative_row
from obscurance.methods._phi_kernels import phi_row, phi_slopes


def _exp_row(a: np.ndarray, ok: np.ndarray) -> np.ndarray:
    n = a.size
    out = np.empty(n, dtype=np.float32)
    exp_negative_row(a, ok, out, np.empty(n), np.empty(n), np.empty(n, dtype=np.bool_))
    return out


def _libm(a: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """np.float32(math.exp(-a)) per value (Python's math.exp is the C library's)."""
    return np.array([np.float32(math.exp(-v)) if good else np.float32(np.nan)
                     for v, good in zip(a.tolist(), ok.tolist())], dtype=np.float32)


@pytest.mark.parametrize("kind", ["wide", "small", "tiny", "special"])
def test_exp_row_matches_the_c_library_bit_for_bit(kind):
    rng = np.random.default_rng({"wide": 1, "small": 2, "tiny": 3, "special": 4}[kind])
    n = 200_000
    if kind == "wide":
        a = rng.random(n) * 90.0  # beyond A_MAX too (recomputed by the C library)
    elif kind == "small":
        a = rng.exponential(0.05, n)  # what real terrain's occlusion looks like
    elif kind == "tiny":
        a = np.exp(-rng.random(n) * 45.0)
    else:
        a = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, A_MAX, np.nextafter(A_MAX, 100),
                      -1e-300, 5e-324, 1e-8, 0.5, math.log(2.0), 87.0, 104.0, 800.0, -3.0])
        n = a.size
    ok = rng.random(n) < 0.97
    got = _exp_row(a, ok)
    want = _libm(a, ok)
    assert np.array_equal(got.view(np.int32), want.view(np.int32))


def test_exp_row_values_near_float32_rounding_boundaries():
    """A whose exp lies within a few float64 ulps of a midpoint between two float32 values:
    where a fast exp and the C library's could round to different float32."""
    rng = np.random.default_rng(5)
    w = rng.random(20_000).astype(np.float32) * np.float32(0.9) + np.float32(0.05)
    mid = (w.astype(np.float64) + np.nextafter(w, np.float32(1)).astype(np.float64)) / 2.0
    a = -np.log(mid)
    a = np.concatenate([np.nextafter(a, -1.0), a, np.nextafter(a, 2.0)])
    ok = np.ones(a.size, dtype=bool)
    assert np.array_equal(_exp_row(a, ok).view(np.int32), _libm(a, ok).view(np.int32))


def _phi_reference(dem, valid, r, c0, c1):
    n = c1 - c0
    phi, phi_x, phi_y = np.empty(n), np.empty(n), np.empty(n)
    ok = np.empty(n, dtype=np.bool_)
    phi_slopes(dem, valid, r, c0, c1, phi, phi_x, phi_y, ok)
    return phi, phi_x, phi_y, ok


def test_phi_row_matches_the_pixel_by_pixel_slopes():
    rng = np.random.default_rng(6)
    dem = (rng.random((9, 23)) * 50.0).astype(np.float32)
    valid = rng.random(dem.shape) > 0.25
    dem[rng.random(dem.shape) < 0.1] = np.nan
    dem[2, 5] = np.inf
    for r in range(dem.shape[0]):
        for c0, c1 in ((0, 23), (0, 1), (22, 23), (1, 22), (3, 9), (0, 2), (21, 23)):
            n = c1 - c0
            phi, phi_x, phi_y = np.empty(n), np.empty(n), np.empty(n)
            ok = np.empty(n, dtype=np.bool_)
            phi32, phi32_x, phi32_y = (np.empty(n, dtype=np.float32) for _ in range(3))
            phi_row(dem, valid, r, c0, c1, phi, phi_x, phi_y, ok, phi32, phi32_x, phi32_y,
                    np.empty((3, n + 2), dtype=np.bool_))
            want = _phi_reference(dem, valid, r, c0, c1)
            for got, expected in zip((phi, phi_x, phi_y, ok), want):
                assert np.array_equal(got, expected), (r, c0, c1)
            assert np.array_equal(phi32, np.where(want[3], dem[r, c0:c1], 0).astype(np.float32))
            assert np.array_equal(phi32_x, want[1].astype(np.float32))
            assert np.array_equal(phi32_y, want[2].astype(np.float32))
