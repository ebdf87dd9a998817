"""Byte encodings: the obscurance tone (a fixed logarithmic mapping of the occlusion −ln W)
and the linear relief encoding; round trips through files; the display range."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rasterio

from obscurance import MethodOptions, WriteOptions, obscurance_file
from obscurance.encoding import (TONE_CEILING, TONE_FLOOR, BandStatistics,
                                 encode_with_statistics, w_from_tone)

from conftest import encode, tone_from_w


def _tone_by_hand(w: float) -> int:
    """The documented formula, written out independently of the module."""
    if w >= 1:
        return 255
    a = -math.log(w)
    t = min(1.0, math.log(1 + a / 0.002) / math.log(1 + 0.5 / 0.002))
    return int(255 - round(254 * t))


def test_tone_matches_the_documented_formula():
    """Catches: the floor or ceiling changed without the docs, log instead of log1p, the
    scale reversed (1 = open), rounding to the wrong side."""
    assert (TONE_FLOOR, TONE_CEILING) == (0.002, 0.5)
    w = np.concatenate([[1.0, 0.9999999, 0.998, 0.99, 0.95, 0.9, 0.7, math.exp(-0.5), 0.3, 0.0],
                        np.random.default_rng(1).uniform(0.55, 1.0, 2000)]).astype(np.float32)
    got = encode(w.reshape(1, -1), "uint8")[0]
    expected = [_tone_by_hand(float(v)) if v > 0 else 1 for v in w]
    assert got.tolist() == expected
    assert got[0] == 255 and got[-3 - 2000] == 1  # W = e^-0.5 reaches DN 1
    assert np.array_equal(tone_from_w(w), got)


def test_tone_at_every_step_is_the_formula_on_both_sides():
    """The encoder looks the tone up by buckets of A = -ln W with one step each: at every
    step of the tone (its 254 boundaries in W), the float32 values around it encode exactly
    as the formula (numpy, float64). Catches: a step's threshold one value off, a bucket
    holding two steps read as one, the bucket index shifted, the ends of the table."""
    from obscurance.encoding import TONE_SPAN

    k = np.arange(0.5, 254.0)  # DN 255 - k changes to 254 - k at t = (k + 0.5) / 254 ...
    a = TONE_FLOOR * np.expm1((k / 254.0) * TONE_SPAN)  # ... A where rint(254 t) = k + 0.5
    edges = np.exp(-a).astype(np.float32).view(np.int32)
    around = (edges[:, None] + np.arange(-40, 41)[None, :]).ravel().view(np.float32)
    tiny = np.float32(2.0) ** -np.arange(1, 40, dtype=np.float32)  # W near 0 (A up to 27)
    near_one = np.float32(1.0) - np.arange(1, 5000, dtype=np.float32) * np.float32(2 ** -24)
    w = np.concatenate([around, tiny, near_one, [0.0, 1.0, np.nan]]).astype(np.float32)
    assert np.array_equal(encode(w.reshape(1, -1), "uint8")[0], tone_from_w(w))


def test_tone_round_trip_within_one_step():
    """W recovered from DN is within half a DN step of W (in the tone's own scale), and
    encoding it again gives the same DN: the mapping the metadata records is exact."""
    dn = np.arange(1, 256)
    w = w_from_tone(dn)
    assert np.all(np.diff(w) > 0) and w[-1] == 1.0
    assert np.array_equal(tone_from_w(w), dn)
    assert np.isnan(w_from_tone(np.array([0]))[0])
    rng = np.random.default_rng(2)
    values = rng.uniform(0.61, 1.0, 5000)
    back = w_from_tone(tone_from_w(values))
    upper, lower = w_from_tone(np.minimum(tone_from_w(values).astype(int) + 1, 255)), w_from_tone(
        np.maximum(tone_from_w(values).astype(int) - 1, 1))
    assert np.all((values <= upper + 1e-12) & (values >= lower - 1e-12))
    assert np.max(np.abs(np.log(back) - np.log(values)) / np.maximum(-np.log(values), 0.002)
                  ) < 0.025  # half a step of the tone (ln(251) / 254 / 2 in ln A, doubled at A0)


def test_nodata_and_relief_linear():
    w = np.array([[np.nan, 0.0, 0.5, 1.0]], np.float32)
    assert encode(w, "uint8").tolist() == [[0, 1, encode(w, "uint8")[0, 2], 255]]
    assert encode(w, "uint8", "relief").tolist() == [[0, 1, 128, 255]]
    f = encode(w, "float32")
    assert f[0, 0] == -9999.0 and f[0, 1:].tolist() == [0.0, 0.5, 1.0]
    with pytest.raises(ValueError):
        encode(w, "uint8", "hillshade")


def test_statistics_display_range_is_the_2_98_percentiles():
    """Catches: percentiles taken over nodata, min/max reported instead of the cut."""
    values = np.concatenate([np.full(200, np.nan), np.linspace(0.7, 1.0, 10000)]).astype(
        np.float32).reshape(1, -1)
    out, stats = encode_with_statistics(values, "uint8")
    valid = out[out > 0]
    lo, hi = stats.display_range()
    assert lo == pytest.approx(np.percentile(valid, 2), abs=1)
    assert hi == pytest.approx(np.percentile(valid, 98), abs=1)
    merged = BandStatistics()
    for part in np.array_split(values, 7, axis=1):
        merged.merge(encode_with_statistics(np.ascontiguousarray(part), "uint8")[1])
    assert merged.display_range() == (lo, hi) and merged.count == 10000
    _, fstats = encode_with_statistics(values, "float32")
    flo, fhi = fstats.display_range()
    assert flo == pytest.approx(0.706, abs=1e-3) and fhi == pytest.approx(0.994, abs=1e-3)


def test_file_records_the_mapping(tmp_path, dem_path):
    """The byte file's metadata formula, applied to its DN, gives the float32 run's W."""
    byte_out, float_out = tmp_path / "b.tif", tmp_path / "f.tif"
    obscurance_file(str(dem_path), str(byte_out), MethodOptions(), WriteOptions(jobs=1))
    obscurance_file(str(dem_path), str(float_out), MethodOptions(),
                    WriteOptions(dtype="float32", jobs=1))
    with rasterio.open(byte_out) as b, rasterio.open(float_out) as f:
        dn, w = b.read(1), f.read(1, masked=True).filled(np.nan)
        formula = b.tags()["OBSCURANCE_W_FROM_DN"]
        assert "OBSCURANCE_DISPLAY_MIN" in b.tags(1)
    assert formula.startswith("W = exp(")
    expr = formula.split("=", 1)[1].replace("exp", "np.exp").replace("ln", "np.log")
    recovered = eval(expr, {"np": np, "DN": dn.astype(np.float64)})  # noqa: S307 - our text
    assert np.array_equal(tone_from_w(w), dn)
    assert np.nanmax(np.abs(recovered - w)) < 0.01


def test_sky_tone_fixed_points_and_inverse():
    """The sky tone (module docstring): S = 1 (the open plain) is 128, S >= 2 (SKY_MAX) the
    top 255, S <= 1/2 (A = ln 2, the ceiling) the bottom 1, NaN 0; increasing in S, and
    s_from_sky_tone inverts it to within half a tone step."""
    from obscurance.encoding import s_from_sky_tone, sky_tone

    s = np.array([0.0, 0.2, 0.5, 1.0, 2.0, 3.0, np.nan])
    np.testing.assert_array_equal(sky_tone(s), [1, 1, 1, 128, 255, 255, 0])
    grid = np.linspace(0.5, 2.0, 2001)
    dn = sky_tone(grid).astype(int)
    assert np.all(np.diff(dn) >= 0) and dn[0] == 1 and dn[-1] == 255
    back = s_from_sky_tone(dn)
    up, down = s_from_sky_tone(np.minimum(dn + 1, 255)), s_from_sky_tone(np.maximum(dn - 1, 1))
    inner = (dn > 1) & (dn < 255)
    assert np.all(np.abs(np.log(grid[inner] / back[inner]))
                  <= 0.5 * np.abs(np.log(up[inner] / down[inner])) + 1e-12)
