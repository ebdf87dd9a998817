"""Accuracy of ``obscurance sky`` against the independent quadrature of tests/sky_reference.py.

One command (from the repository root)::

    python benchmarks/sky_accuracy.py [--directions 32] [--radius-px 64]

On crops of lidar 1 m (slo_ptuj), 30 m in feet (sf_south) and SRTM 3" (N44W072) from
../shared/dems: S of the three skies (clear: sun 315,30) with the default far field
(``pyramid``: the horizon method's sliding-window maxima) and with the exact march, against
the reference (180 azimuths x 180 elevations, rays in half-pixel bilinear steps) at every
7th pixel of the crop's interior. Prints a
Markdown table: mean |dS|, mean dS (bias), Pearson r, and the spread of the reference.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import numpy as np
import rasterio
from rasterio.windows import Window

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
from sky_reference import reference_sky  # noqa: E402

from obscurance.methods.sky import MODELS, sky_illumination  # noqa: E402

SHARED = Path(os.environ.get("OBSCURANCE_SHARED_DEMS", HERE.parent.parent / "shared" / "dems"))
CASES = [("slo_ptuj lidar 1 m", "slo_ptuj_lidar1m_1000.tif", 1.0, 1.0, 1.0,
          Window(350, 250, 260, 240)),
         ("sf_south 30 m ft", "sf_south_usgs24k_ft_converted.tif", 30.0, 30.0, 0.3048,
          Window(60, 80, 220, 260)),
         ("SRTM N44W072", "N44W072.hgt", 66.3, 92.6, 1.0, Window(500, 400, 230, 250))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--directions", type=int, default=32)
    parser.add_argument("--radius-px", type=int, default=64)
    args = parser.parse_args()
    print(f"{args.directions} directions, radius {args.radius_px} px\n")
    print("| DEM | sky | far field | mean abs dS | mean dS | r | std of S |")
    print("|---|---|---|---|---|---|---|")
    for label, name, dx, dy, z_to_m, window in CASES:
        with rasterio.open(SHARED / name) as src:
            z = src.read(1, window=window).astype(float)
            nodata = src.nodata
        valid = np.isfinite(z) if nodata is None else z != nodata
        radius = args.radius_px * math.sqrt(dx * dy)
        m = int(math.ceil(radius / min(dx, dy))) + 2
        pixels = [(r, c) for r in range(m, z.shape[0] - m, 7)
                  for c in range(m, z.shape[1] - m, 7) if valid[r - 1:r + 2, c - 1:c + 2].all()]
        for model in MODELS:
            ref = reference_sky(z * z_to_m, dx, dy, pixels, radius, model, (315.0, 30.0), 180,
                                180)
            for algorithm in ("pyramid", "exact"):
                s = sky_illumination(z, valid, np.full(z.shape[0], dx), dy, z_to_m, radius,
                                     args.directions, (model,), (315.0, 30.0),
                                     algorithm=algorithm)[0]
                got = np.array([s[p] for p in pixels])
                print(f"| {label} | {model} | {algorithm} | {np.mean(np.abs(got - ref)):.4f} | "
                      f"{np.mean(got - ref):+.4f} | {np.corrcoef(got, ref)[0, 1]:.4f} | "
                      f"{ref.std():.3f} |")


if __name__ == "__main__":
    main()
