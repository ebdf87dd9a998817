"""Soft shadows (relief --sun-size): the visible fraction of a sun disc against a brute-force
sampling of the disc (rays marched through the bilinear terrain), on a step and a ridge."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from obscurance.methods.relief import Light, cast_shadows
from obscurance.methods.sky_relief import soft_shadows


def brute_force_fraction(z, pixels, light, size_deg, length, samples=1000, step=0.25):
    """The share of a disc of ``size_deg`` (degrees, angular diameter) around the light's
    direction whose rays from each pixel (dx = dy = 1) clear the terrain within ``length``;
    ``samples`` directions evenly over the disc (a sunflower pattern: no rows of points
    that a level horizon would cross all at once)."""
    rho = math.radians(size_deg) / 2.0
    i = np.arange(samples) + 0.5
    radius, angle = np.sqrt(i / samples), i * math.pi * (3.0 - math.sqrt(5.0))
    u, v = radius * np.cos(angle), radius * np.sin(angle)
    az0, alt0 = math.radians(light.azimuth), math.radians(light.altitude)
    # the disc's directions: the light's unit vector turned by (u, v) rho on the sky
    d0 = np.array([math.cos(alt0) * math.sin(az0), math.cos(alt0) * math.cos(az0),
                   math.sin(alt0)])
    east = np.array([math.cos(az0), -math.sin(az0), 0.0])  # horizontal, across the light
    up = np.cross(east, d0)
    dirs = (d0[None, :] + rho * (u[:, None] * east[None, :] + v[:, None] * up[None, :]))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    horiz = np.hypot(dirs[:, 0], dirs[:, 1])
    rise = dirs[:, 2] / horiz
    top = float(np.max(z))
    out = []
    for r, c in pixels:
        z0 = z[r, c]
        clear = np.ones(len(dirs), bool)
        for k in range(1, int(length / step) + 1):
            d = k * step
            if z0 + d * rise.min() > top:  # every ray above the highest terrain: none can hit
                break
            rr = r - d * dirs[:, 1] / horiz
            cc = c + d * dirs[:, 0] / horiz
            h = map_coordinates(z, [rr, cc], order=1, mode="nearest")
            clear &= h <= z0 + d * rise
        out.append(clear.mean())
    return np.array(out)


def _soft(z, light, size, length):
    return soft_shadows(cast_shadows, z, np.ones(z.shape[0]), 1.0, (light,), size, length,
                        None, (0, 0), 1.0)[0]


@pytest.mark.parametrize("size", [2.0, 6.0])
def test_a_step_against_brute_force_disc_sampling(size):
    z = np.zeros((41, 200))
    z[:, :40] = 20.0  # a cliff 20 m high along column 39.5, lit from the west
    light = Light(270.0, 20.0)
    soft = _soft(z, light, size, 160.0)
    pixels = [(20, c) for c in range(41, 199)]
    want = brute_force_fraction(z, pixels, light, size, 160.0)
    got = np.array([soft[p] for p in pixels])
    assert np.max(np.abs(got - want)) <= 0.05 and np.mean(np.abs(got - want)) <= 0.01
    assert got.min() == 0.0 and got.max() == 1.0 and ((got > 0.02) & (got < 0.98)).sum() >= 3


def test_a_ridge_lit_obliquely_against_brute_force():
    rows, cols = 120, 200
    rr, cc = np.mgrid[0:rows, 0:cols].astype(float)
    # a ridge running north-south (slightly skewed), 30 m high, flanks of 1:1
    z = np.maximum(0.0, 30.0 - np.abs(cc - 50.0 - 0.1 * rr))
    light = Light(250.0, 15.0)
    soft = _soft(z, light, 5.0, 250.0)
    # rows whose rays towards the light stay inside the array (brute force: no edge)
    pixels = [(60, c) for c in range(60, 196, 2)] + [(40, c) for c in range(60, 196, 5)]
    want = brute_force_fraction(z, pixels, light, 5.0, 250.0)
    got = np.array([soft[p] for p in pixels])
    assert np.max(np.abs(got - want)) <= 0.04 and np.mean(np.abs(got - want)) <= 0.01


def test_penumbrae_widen_with_distance_from_the_casting_edge():
    widths = []
    for height in (10.0, 30.0):
        z = np.zeros((21, 400))
        z[:, :40] = height
        f = _soft(z, Light(270.0, 15.0), 4.0, 380.0)[10]
        widths.append(((f > 0.02) & (f < 0.98)).sum())
    assert widths[1] >= 2.5 * widths[0] and widths[0] >= 3


def test_size_zero_limit_is_the_hard_shadow():
    rng = np.random.default_rng(2)
    z = np.cumsum(np.cumsum(rng.normal(size=(90, 110)), axis=0), axis=1) * 0.05
    light = Light(135.0, 25.0)
    hard = cast_shadows(z, np.ones(90), 1.0, light, 200.0)
    soft = _soft(z, light, 1e-4, 200.0)
    assert np.mean((soft > 0.5) == hard) > 0.995
