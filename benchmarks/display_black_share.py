"""How much of the land the written QGIS style (--qml) renders black, for both products.

    python benchmarks/display_black_share.py [DEM ...]   (default: the shared DEMs and a
                                                          synthetic coastal DEM)

QGIS's min/max stretch renders a value at or below the style's minimum black (tests/
test_display_range.py checks this against QGIS's own rendering); land is every valid pixel
whose height is not that of a flat area (all eight neighbours equal: water, constant areas).
Prints one Markdown table row per DEM and product.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import rasterio

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("OBSCURANCE_SHARED_DEMS", REPO.parent / "shared" / "dems"))


def flat(z: np.ndarray) -> np.ndarray:
    """Pixels whose eight neighbours have their height (NaN never equal)."""
    out = np.zeros(z.shape, bool)
    core = np.ones((z.shape[0] - 2, z.shape[1] - 2), bool)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            core &= z[1 + dr:z.shape[0] - 1 + dr, 1 + dc:z.shape[1] - 1 + dc] == z[1:-1, 1:-1]
    out[1:-1, 1:-1] = core
    return out


def black_share(dem: Path, command: str, work: Path) -> tuple[float, float, float]:
    out = work / f"{dem.stem}_{command}.tif"
    subprocess.run([sys.executable, "-m", "obscurance", command, str(dem), str(out), "--qml",
                    "-q", "--overwrite"], check=True)
    text = out.with_suffix(".qml").read_text()
    low = float(text.split("<minValue>")[1].split("<")[0])
    high = float(text.split("<maxValue>")[1].split("<")[0])
    with rasterio.open(dem) as src:
        z = src.read(1, masked=True).astype(np.float64).filled(np.nan)
    with rasterio.open(out) as src:
        values = src.read(1)
        valid = values != src.nodata
    land = valid & ~flat(z)
    return float((values[land] <= low).mean()), low, high


if __name__ == "__main__":
    work = Path(tempfile.mkdtemp(prefix="black_share_"))
    dems = [Path(p) for p in sys.argv[1:]]
    if not dems:
        sys.path.insert(0, str(REPO / "tests"))
        from test_display_range import coastal_dem

        dems = [coastal_dem(work / "synthetic_coast.tif"),
                SHARED / "slo_ptuj_lidar1m_1000.tif", SHARED / "N44W072.hgt",
                SHARED / "sf_south_usgs24k_ft_converted.tif",
                SHARED / "akl_tiles" / "DEM_BA32_3902_2013.tif"]
    print("| DEM | product | land black | style min..max |")
    print("|---|---|---|---|")
    for dem in dems:
        for command in ("run", "relief"):
            share, low, high = black_share(dem, command, work)
            print(f"| {dem.name} | {'obscurance' if command == 'run' else 'relief'} | "
                  f"{100 * share:.2f} % | {low:g}..{high:g} |", flush=True)
