"""RVT's sky illumination as a whole command, for the side-by-side benchmark.

::

    python benchmarks/peer_rvt_sky.py DEM OUT [--model overcast] [--directions 32] [--radius-px 100]

What a user of RVT (``pip install --no-deps rvt-py``) runs to shade a GeoTIFF with sky light:
start Python, import RVT, read the DEM, compute ``rvt.vis.sky_illumination`` (no cast
shadow) and write the result as ``rvt.default.save_raster`` does (float32 GeoTIFF, LZW, the
input's grid and CRS). RVT's own reader and writer need GDAL's Python bindings, which this
project does not install, so the reading and writing are done with rasterio, with RVT's
creation options. Used only by ``bench_sky.py``; RVT is a peer, not a dependency.
"""

from __future__ import annotations

import argparse

import numpy as np
import rasterio
import rvt.vis


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dem")
    parser.add_argument("out")
    parser.add_argument("--model", default="overcast", choices=("uniform", "overcast"))
    parser.add_argument("--directions", type=int, default=32)
    parser.add_argument("--radius-px", type=int, default=100)
    args = parser.parse_args()
    with rasterio.open(args.dem) as src:
        dem = src.read(1).astype(np.float32)
        profile = src.profile
        res = abs(src.transform.a)
        nodata = src.nodata
    sky = rvt.vis.sky_illumination(dem=dem, resolution=res, sky_model=args.model,
                                   compute_shadow=False, max_fine_radius=args.radius_px,
                                   num_directions=args.directions, no_data=nodata)
    profile.update(driver="GTiff", dtype="float32", count=1, compress="lzw",
                   BIGTIFF="IF_SAFER", nodata=np.nan)
    for key in ("blockxsize", "blockysize", "tiled", "interleave", "photometric"):
        profile.pop(key, None)
    with rasterio.open(args.out, "w", **profile) as dst:
        dst.write(np.asarray(sky, dtype=np.float32), 1)


if __name__ == "__main__":
    main()
