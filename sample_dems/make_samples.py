#!/usr/bin/env python
"""Generate the sample DEMs committed in ``sample_dems/``.

Run from the repository root::

    python sample_dems/make_samples.py            # writes next to this script
    python sample_dems/make_samples.py --out DIR  # writes somewhere else

Everything is deterministic: the synthetic terrains come from ``numpy.random.default_rng``
with fixed seeds, heights are quantised to exact binary fractions before they are written, and
the GeoTIFFs carry no timestamps. With the same numpy/GDAL versions a re-run gives
byte-identical files (see README.md for the checksums check).

Files written (see README.md for details):

* ``synthetic_tiles/tile_r{R}_c{C}.tif`` - 2 x 2 edge-to-edge tiles of one fractal terrain,
  float32 metres, EPSG:32633, 10 m pixels, irregular tile sizes.
* ``synthetic_feet.tif`` - float32 elevations in US survey feet, EPSG:2227, 32.8 ftUS pixels.
* ``synthetic_voids.tif`` - int16 metres, EPSG:32633, nodata holes and a nodata collar.
* ``jacksboro.tif`` - matplotlib's USGS 3-arc-second DEM of the Jacksboro fault, EPSG:4326.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import rasterio
from rasterio.crs import CRS
from rasterio.transform import Affine, from_origin

#: Master seed; each product derives its own stream from it.
SEED: int = 20240607

#: Tile layout of the synthetic mosaic (deliberately not dividing evenly).
TILE_WIDTHS: tuple[int, ...] = (301, 257)
TILE_HEIGHTS: tuple[int, ...] = (263, 219)
#: Upper-left corner of the mosaic (UTM 33N metres, multiples of 10 m) and pixel size.
TILES_ORIGIN: tuple[float, float] = (432_170.0, 5_161_480.0)
TILES_PIXEL: float = 10.0

#: Feet sample: size, pixel size and upper-left corner in EPSG:2227 (US survey feet).
FEET_SHAPE: tuple[int, int] = (240, 300)  # rows, cols
FEET_PIXEL_FTUS: float = 32.8
FEET_ORIGIN_FTUS: tuple[float, float] = (6_159_840.0, 2_124_320.0)  # multiples of 32.8 ftUS
#: Band unit for the feet sample: the GDAL/PROJ name of EPSG:2227's linear unit.
FEET_UNIT: str = "US survey foot"
METRES_PER_US_FOOT: float = 1200.0 / 3937.0

#: Voids sample: size and upper-left corner (UTM 33N).
VOIDS_SHAPE: tuple[int, int] = (250, 300)
VOIDS_ORIGIN: tuple[float, float] = (455_000.0, 5_148_000.0)
VOIDS_NODATA: int = -32768

FLOAT_NODATA: float = -9999.0
#: Heights are rounded to multiples of this (an exact binary fraction, so float32 holds it
#: exactly and tiny FFT rounding differences between machines rarely change a stored value).
QUANTUM: float = 1.0 / 32.0

GTIFF_OPTIONS: dict[str, str] = {
    "driver": "GTiff",
    "compress": "DEFLATE",
    "tiled": "YES",
    "blockxsize": "256",
    "blockysize": "256",
}


def fractal_surface(rng: np.random.Generator, rows: int, cols: int,
                    beta: float = 3.8, pad: int = 64) -> np.ndarray:
    """Return a zero-mean, unit-std fractal field made by spectral synthesis.

    White Gaussian noise is filtered in the Fourier domain with an amplitude spectrum
    ``|k| ** (-beta / 2)`` (power spectrum ``|k| ** -beta``; beta ~3 gives natural terrain).
    The field is synthesised on a padded grid and cropped so its periodic wrap-around does
    not show at the edges.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the noise.
    rows, cols : int
        Output shape.
    beta : float
        Power-law exponent of the power spectrum.
    pad : int
        Extra cells on every side of the synthesis grid.

    Returns
    -------
    numpy.ndarray
        float64 array of shape ``(rows, cols)``.
    """
    n_r, n_c = rows + 2 * pad, cols + 2 * pad
    noise = rng.standard_normal((n_r, n_c))
    ky = np.fft.fftfreq(n_r)[:, None]
    kx = np.fft.rfftfreq(n_c)[None, :]
    k = np.hypot(kx, ky)
    k[0, 0] = 1.0
    amplitude = k ** (-beta / 2.0)
    amplitude[0, 0] = 0.0
    field = np.fft.irfft2(np.fft.rfft2(noise) * amplitude, s=(n_r, n_c))
    field = field[pad:pad + rows, pad:pad + cols]
    return (field - field.mean()) / field.std()


def line_distance(rows: int, cols: int, points: list[tuple[float, float]]) -> np.ndarray:
    """Distance in pixels from every cell centre to a polyline.

    Parameters
    ----------
    rows, cols : int
        Grid shape.
    points : list of (row, col)
        Polyline vertices in fractional pixel coordinates.

    Returns
    -------
    numpy.ndarray
        float64 array of shape ``(rows, cols)``.
    """
    r, c = np.mgrid[0:rows, 0:cols].astype(np.float64) + 0.5
    best = np.full((rows, cols), np.inf)
    for (r0, c0), (r1, c1) in zip(points[:-1], points[1:]):
        dr, dc = r1 - r0, c1 - c0
        t = np.clip(((r - r0) * dr + (c - c0) * dc) / (dr * dr + dc * dc), 0.0, 1.0)
        best = np.minimum(best, np.hypot(r - (r0 + t * dr), c - (c0 + t * dc)))
    return best


def terrain(rng: np.random.Generator, rows: int, cols: int, base: float, relief: float,
            valleys: list[list[tuple[float, float]]], ridges: list[list[tuple[float, float]]],
            feature_width: float, feature_height: float) -> np.ndarray:
    """Fractal terrain with a regional tilt plus carved valleys and raised ridges.

    Parameters
    ----------
    rng : numpy.random.Generator
        Noise source for the fractal part.
    rows, cols : int
        Output shape.
    base, relief : float
        Mean elevation and the standard deviation of the fractal part.
    valleys, ridges : list of polylines
        Each polyline is a list of (row, col) vertices given as fractions of the grid
        (0..1), so the same layout works at any size.
    feature_width : float
        Half-width (pixels) of the valley / ridge profiles.
    feature_height : float
        Depth of the valleys and height of the ridges.

    Returns
    -------
    numpy.ndarray
        float64 elevations.
    """
    z = base + relief * fractal_surface(rng, rows, cols)
    r, c = np.mgrid[0:rows, 0:cols].astype(np.float64)
    z += 0.6 * relief * (c / cols - r / rows)  # gentle regional tilt, rising to the north-east

    def scale(line: list[tuple[float, float]]) -> list[tuple[float, float]]:
        return [(fr * rows, fc * cols) for fr, fc in line]

    for line in valleys:  # V-shaped valley with a narrow floor, set in a broad trough
        d = line_distance(rows, cols, scale(line))
        z -= feature_height * (np.clip(1.0 - d / feature_width, 0.0, 1.0) ** 1.5
                               + 0.5 * np.exp(-(d / (3.0 * feature_width)) ** 2))
    for line in ridges:  # sharp-crested ridge
        d = line_distance(rows, cols, scale(line))
        z += feature_height * np.clip(1.0 - d / feature_width, 0.0, 1.0) ** 1.3
    return z


def quantise(z: np.ndarray, quantum: float = QUANTUM) -> np.ndarray:
    """Round to multiples of ``quantum`` and cast to float32 (exact for binary quanta)."""
    return (np.round(z / quantum) * quantum).astype(np.float32)


def write_dem(path: Path, data: np.ndarray, crs: CRS, transform: Affine,
              nodata: float | int | None, unit: str | None, description: str) -> None:
    """Write a single-band, deterministic, compressed, tiled GeoTIFF.

    Parameters
    ----------
    path : pathlib.Path
        Output file; its folder is created if needed. An existing file is replaced.
    data : numpy.ndarray
        2-D array; its dtype is the file's (float -> PREDICTOR=3, integer -> PREDICTOR=2).
    crs : rasterio.crs.CRS
        Coordinate reference system.
    transform : affine.Affine
        North-up geotransform of the upper-left pixel corner.
    nodata : number or None
        Declared nodata value.
    unit : str or None
        Band unit type (e.g. ``"m"``).
    description : str
        Band description.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        path.unlink()
    predictor = "3" if np.issubdtype(data.dtype, np.floating) else "2"
    profile = dict(GTIFF_OPTIONS, predictor=predictor, width=data.shape[1],
                   height=data.shape[0], count=1, dtype=data.dtype.name, crs=crs,
                   transform=transform, nodata=nodata)
    with rasterio.Env(GDAL_PAM_ENABLED="NO"):  # no .aux.xml side-car files
        with rasterio.open(path, "w", **profile) as dst:
            dst.write(data, 1)
            dst.update_tags(AREA_OR_POINT="Area")
            dst.set_band_description(1, description)
            if unit is not None:
                dst.units = (unit,)


def make_tiles(out: Path, rng: np.random.Generator) -> list[Path]:
    """Write the 2 x 2 mosaic of adjacent tiles cut from one terrain; return their paths."""
    rows, cols = sum(TILE_HEIGHTS), sum(TILE_WIDTHS)
    z = terrain(rng, rows, cols, base=620.0, relief=90.0,
                valleys=[[(0.05, 0.0), (0.35, 0.3), (0.55, 0.45), (0.7, 0.75), (1.0, 0.95)],
                         [(0.0, 0.7), (0.3, 0.62), (0.55, 0.45)]],
                ridges=[[(0.85, 0.05), (0.7, 0.35), (0.9, 0.6)],
                        [(0.1, 0.85), (0.25, 1.0)]],
                feature_width=30.0, feature_height=140.0)
    z = quantise(z)
    x0, y0 = TILES_ORIGIN
    crs = CRS.from_epsg(32633)
    paths = []
    row_start = 0
    for i, height in enumerate(TILE_HEIGHTS):
        col_start = 0
        for j, width in enumerate(TILE_WIDTHS):
            transform = from_origin(x0 + col_start * TILES_PIXEL, y0 - row_start * TILES_PIXEL,
                                    TILES_PIXEL, TILES_PIXEL)
            path = out / "synthetic_tiles" / f"tile_r{i}_c{j}.tif"
            write_dem(path, z[row_start:row_start + height, col_start:col_start + width],
                      crs, transform, FLOAT_NODATA, "m", "elevation")
            paths.append(path)
            col_start += width
        row_start += height
    return paths


def make_feet(out: Path, rng: np.random.Generator) -> Path:
    """Write the float32 US-survey-feet terrain in EPSG:2227; return its path."""
    rows, cols = FEET_SHAPE
    z_m = terrain(rng, rows, cols, base=420.0, relief=90.0,
                  valleys=[[(0.0, 0.2), (0.45, 0.4), (1.0, 0.55)]],
                  ridges=[[(0.2, 0.6), (0.4, 0.8), (0.75, 1.0)]],
                  feature_width=22.0, feature_height=100.0)
    z_ft = quantise(z_m / METRES_PER_US_FOOT)
    x0, y0 = FEET_ORIGIN_FTUS
    path = out / "synthetic_feet.tif"
    write_dem(path, z_ft, CRS.from_epsg(2227),
              from_origin(x0, y0, FEET_PIXEL_FTUS, FEET_PIXEL_FTUS),
              FLOAT_NODATA, FEET_UNIT, "elevation (US survey feet)")
    return path


def make_voids(out: Path, rng: np.random.Generator) -> Path:
    """Write the int16 terrain with nodata holes and a two-edge nodata collar."""
    rows, cols = VOIDS_SHAPE
    z = terrain(rng, rows, cols, base=900.0, relief=80.0,
                valleys=[[(0.0, 0.55), (0.5, 0.5), (1.0, 0.3)]],
                ridges=[[(0.6, 0.0), (0.75, 0.4)]],
                feature_width=20.0, feature_height=80.0)
    data = np.round(z).astype(np.int16)
    r, c = np.mgrid[0:rows, 0:cols].astype(np.float64)
    void = np.zeros((rows, cols), dtype=bool)
    # Irregular blobs: thresholded smooth noise inside a few ellipses.
    wobble = fractal_surface(rng, rows, cols, beta=2.5)
    for rc, cc, ra, ca in [(60, 80, 14, 22), (150, 200, 20, 12), (190, 70, 8, 8),
                           (95, 230, 6, 15), (120, 140, 3, 3)]:
        ellipse = ((r - rc) / ra) ** 2 + ((c - cc) / ca) ** 2
        void |= ellipse + 0.35 * wobble < 1.0
    # Collar: ragged nodata bands along the north (top) and east (right) edges.
    top = 6 + np.round(4 * np.sin(c[0] / 17.0) + 2 * wobble[0]).astype(int)
    right = 9 + np.round(5 * np.cos(r[:, 0] / 23.0) + 2 * wobble[:, -1]).astype(int)
    void |= r < np.clip(top, 1, None)[None, :]
    void |= c >= cols - np.clip(right, 1, None)[:, None]
    data[void] = VOIDS_NODATA
    x0, y0 = VOIDS_ORIGIN
    path = out / "synthetic_voids.tif"
    write_dem(path, data, CRS.from_epsg(32633), from_origin(x0, y0, 10.0, 10.0),
              VOIDS_NODATA, "m", "elevation")
    return path


def make_jacksboro(out: Path) -> Path:
    """Write matplotlib's Jacksboro fault DEM as a georeferenced GeoTIFF.

    The npz holds ``elevation`` (int16, 344 x 403, metres) and scalars ``dx``, ``dy``
    (3 arc-seconds), ``xmin``, ``xmax``, ``ymin``, ``ymax``. Row 0 is the north edge, and
    the key named ``ymin`` (36.7329) is the *northern* latitude: ``ymin > ymax`` in the file.
    The extents span exactly ``n * dx`` and ``n * dy``, so they are outer pixel edges;
    pixel centres then fall on whole multiples of 3", as USGS 3" DEM posts do.
    """
    from matplotlib import cbook

    npz = cbook.get_sample_data("jacksboro_fault_dem.npz")
    elevation = np.ascontiguousarray(npz["elevation"])
    dx, dy = float(npz["dx"]), float(npz["dy"])
    west, east = float(npz["xmin"]), float(npz["xmax"])
    north = max(float(npz["ymin"]), float(npz["ymax"]))
    south = min(float(npz["ymin"]), float(npz["ymax"]))
    rows, cols = elevation.shape
    if not (np.isclose(east - west, cols * dx) and np.isclose(north - south, rows * dy)):
        raise ValueError("jacksboro extents do not match the grid size")
    path = out / "jacksboro.tif"
    write_dem(path, elevation, CRS.from_epsg(4326), from_origin(west, north, dx, dy),
              None, "m", "elevation")
    return path


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point: write every sample DEM into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent,
                        help="output folder (default: the folder of this script)")
    args = parser.parse_args(argv)
    seeds = np.random.SeedSequence(SEED).spawn(3)
    paths = make_tiles(args.out, np.random.default_rng(seeds[0]))
    paths.append(make_feet(args.out, np.random.default_rng(seeds[1])))
    paths.append(make_voids(args.out, np.random.default_rng(seeds[2])))
    paths.append(make_jacksboro(args.out))
    for path in paths:
        print(f"{path}  {path.stat().st_size:>8d} bytes")


if __name__ == "__main__":
    main()
