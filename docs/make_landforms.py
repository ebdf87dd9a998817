"""Figures of docs/method-horizon.md: synthetic landforms and a lidar DEM shaded by the horizon
method (``--method horizon``, its default far field) and by the exact march
(``--horizon-algorithm exact``), at 1:1.

One command (from the repository root, with the package installed)::

    python docs/make_landforms.py

writes

* ``docs/img/horizon_landforms.png``: one row per landform of ``tests/landforms.py`` (a
  Gaussian hill, a crater, a cone, a valley at 30 degrees to the grid; 512 x 512, 10 m
  pixels), five panels each: the byte output of the default and of the exact march, the same
  two with QGIS's default 2-98 % cumulative cut stretch (each image its own), and the
  difference default - exact in DN (grey 128 = 0, 40 levels a DN);
* ``docs/img/horizon_slo_ptuj.png``: the same five panels for the 1 m lidar slo_ptuj
  (1000 x 1000, from ../shared/dems or $OBSCURANCE_SHARED_DEMS; skipped if absent).

The command line's defaults: 16 directions, radius 3 S, decay 1 / S, S = 32 px of ground.
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from pathlib import Path

import numpy as np
import rasterio

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from landforms import cone, crater, gaussian_hill, inclined_valley  # noqa: E402

from obscurance.encoding import encode_with_statistics  # noqa: E402
from obscurance.methods.horizon import horizon_obscurance  # noqa: E402

SHARED_DEMS = Path(os.environ.get("OBSCURANCE_SHARED_DEMS",
                                  HERE.parent.parent / "shared" / "dems"))
GAP = 6  # white pixels between panels


def shade(z: np.ndarray, pixel_m: float, algorithm: str) -> np.ndarray:
    """Byte output (the obscurance tone) of the horizon method with the CLI's defaults."""
    piece = 32 * pixel_m
    w = horizon_obscurance(z, np.isfinite(z), np.full(z.shape[0], pixel_m), pixel_m, 1.0,
                           3 * piece, 16, 1 / piece, algorithm=algorithm)
    return encode_with_statistics(w, "uint8")[0]


def stretch(dn: np.ndarray) -> np.ndarray:
    """QGIS's default contrast enhancement: linear between the 2nd and 98th percentiles."""
    lo, hi = np.percentile(dn[dn > 0], (2.0, 98.0))
    if hi <= lo:
        hi = lo + 1.0
    return np.clip(np.rint((dn.astype(np.float64) - lo) / (hi - lo) * 255.0), 0, 255)


def panels(z: np.ndarray, pixel_m: float) -> list[np.ndarray]:
    fast = shade(z, pixel_m, "pyramid")
    exact = shade(z, pixel_m, "exact")
    diff = np.clip(128 + 40 * (fast.astype(np.int64) - exact.astype(np.int64)), 0, 255)
    return [fast, exact, stretch(fast), stretch(exact), diff]


def mosaic(rows: list[list[np.ndarray]]) -> np.ndarray:
    h = max(p.shape[0] for row in rows for p in row)
    w = max(p.shape[1] for row in rows for p in row)
    ncol = max(len(row) for row in rows)
    out = np.full((len(rows) * (h + GAP) - GAP, ncol * (w + GAP) - GAP), 255, np.uint8)
    for i, row in enumerate(rows):
        for j, p in enumerate(row):
            out[i * (h + GAP):i * (h + GAP) + p.shape[0],
                j * (w + GAP):j * (w + GAP) + p.shape[1]] = p
    return out


def write_png(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
        with rasterio.open(path, "w", driver="PNG", width=image.shape[1],
                           height=image.shape[0], count=1, dtype="uint8") as dst:
            dst.write(image, 1)
    print(path)


def main() -> None:
    rows = [panels(make(), 10.0) for make in (gaussian_hill, crater, cone, inclined_valley)]
    write_png(HERE / "img" / "horizon_landforms.png", mosaic(rows))
    lidar = SHARED_DEMS / "slo_ptuj_lidar1m_1000.tif"
    if lidar.exists():
        with rasterio.open(lidar) as src:
            z = src.read(1, masked=True).astype(np.float64).filled(math.nan)
        write_png(HERE / "img" / "horizon_slo_ptuj.png", mosaic([panels(z, 1.0)]))


if __name__ == "__main__":
    main()
