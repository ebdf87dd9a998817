"""Render the README gallery (docs/img/*.png) from sample_dems/.

A developer tool: it needs matplotlib (not a run-time dependency of obscurance) and, for the
comparison panel, ``gdaldem``. Run from the repository root::

    PYTHONPATH=src python docs/make_gallery.py

For every sample DEM it writes one figure: the DEM (coloured), the obscurance W (spline, and
horizon when that method exists), the relief shading (``obscurance relief --shadows`` with the
default lights and weights) and ``gdaldem hillshade`` for comparison.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import rasterio  # noqa: E402

from obscurance import MethodOptions, ObscuranceError, WriteOptions, obscurance_file  # noqa: E402
from obscurance.api import relief_file  # noqa: E402
from obscurance.params import ReliefOptions  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = {
    "jacksboro": ROOT / "sample_dems" / "jacksboro.tif",
    "synthetic_tiles": ROOT / "sample_dems" / "synthetic_tiles" / "tile_r0_c0.tif",
    "synthetic_feet": ROOT / "sample_dems" / "synthetic_feet.tif",
    "synthetic_voids": ROOT / "sample_dems" / "synthetic_voids.tif",
}
OUT = ROOT / "docs" / "img"


def _read(path: Path) -> np.ndarray:
    with rasterio.open(path) as src:
        return src.read(1, masked=True).astype(float).filled(np.nan)


def panels(dem: Path, work: Path) -> list[tuple[str, np.ndarray, str]]:
    """(title, array, colour map) for one DEM."""
    write = WriteOptions(dtype="float32", jobs=2)
    result = [("DEM", _read(dem), "terrain")]
    for method in ("spline", "horizon"):
        out = work / f"w_{method}.tif"
        try:
            obscurance_file(str(dem), str(out), MethodOptions(method=method), write)
        except (ObscuranceError, ValueError, TypeError):
            continue  # e.g. no horizon method in this version
        result.append((f"obscurance W ({method})", _read(out), "gray"))
    out = work / "relief.tif"
    relief_file(str(dem), str(out), relief=ReliefOptions(shadows=True), write=write)
    result.append(("relief (--shadows)", _read(out), "gray"))
    gdaldem = shutil.which("gdaldem")
    if gdaldem:
        out = work / "hillshade.tif"
        with rasterio.open(dem) as src:
            geographic = src.crs.is_geographic
            unit = (src.units[0] or "").lower()
        args = ["-s", "111120"] if geographic else []
        if "foot" in unit or unit in ("ft", "us-ft"):
            args += ["-z", "0.3048"]
        subprocess.run([gdaldem, "hillshade", "-q", "-compute_edges", *args, str(dem),
                        str(out)], check=True)
        with rasterio.open(out) as src:
            data = src.read(1).astype(float)
        result.append(("gdaldem hillshade", np.where(data == 0, np.nan, data), "gray"))
    return result


def render(name: str, dem: Path) -> Path:
    """One gallery figure."""
    with tempfile.TemporaryDirectory() as tmp:
        items = panels(dem, Path(tmp))
    rows, cols = items[0][1].shape
    width = 3.0 * len(items)
    fig, axes = plt.subplots(1, len(items), figsize=(width, 3.0 * rows / cols + 0.4))
    for ax, (title, data, cmap) in zip(np.atleast_1d(axes), items):
        ax.imshow(data, cmap=cmap, interpolation="lanczos",
                  vmin=None if cmap == "terrain" else np.nanmin(data),
                  vmax=None if cmap == "terrain" else np.nanmax(data))
        ax.set_title(title, fontsize=9)
        ax.set_axis_off()
    fig.tight_layout(pad=0.3)
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{name}.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    from PIL import Image  # matplotlib's own dependency

    with Image.open(path) as image:  # a 128-colour palette keeps each figure small
        small = image.convert("RGB").quantize(colors=128)
    small.save(path, optimize=True)
    return path


def main() -> int:
    for name, dem in SAMPLES.items():
        path = render(name, dem)
        print(f"{path.relative_to(ROOT)}: {path.stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
