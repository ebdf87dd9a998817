"""Render the README gallery (docs/img/*.png) from sample_dems/.

A developer tool: it needs matplotlib (not a run-time dependency of obscurance) and, for the
comparison panel, ``gdaldem``. Run from the repository root::

    PYTHONPATH=src python docs/make_gallery.py

For every sample DEM (and the real DEMs of ``../shared/dems`` when present: 1 m lidar, 30 m
in feet, SRTM 3") it writes one figure (one row of panels, captioned with :data:`CAPTION`):
the DEM (coloured), the byte output of ``obscurance run`` with its defaults (the multiscale
method), of ``--method spline`` and of ``--method horizon`` (their defaults), the relief
shading (``obscurance relief --shadows`` with the default lights and weights) and ``gdaldem
hillshade`` (with the DEM's vertical / horizontal unit ratio as ``-z``, ``-s 111120`` for
geographic DEMs) for comparison.

With the real DEMs of ``../shared/dems`` present it also writes ``relief_low_sun.png``:
``obscurance relief`` at a low sun (azimuth 315, altitude 12) without and with ``--shadows``,
on 1 m lidar and on an SRTM tile (``--low-sun`` renders only that figure).

Every grey panel is shown as QGIS shows the file by default: stretched linearly to its 2-98 %
percentiles (values beyond are clipped; for our outputs, the display range recorded in the
band's metadata, which ``--qml`` and ``--preview`` use too). The caption on the figure says so.
"""

from __future__ import annotations

import os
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

from obscurance import MethodOptions, WriteOptions, obscurance_file  # noqa: E402
from obscurance.api import relief_file  # noqa: E402
from obscurance.io.sideoutputs import display_range  # noqa: E402
from obscurance.params import ReliefOptions  # noqa: E402
from obscurance.units import METRES_PER_UNIT, normalise_unit  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = {
    "jacksboro": ROOT / "sample_dems" / "jacksboro.tif",
    "synthetic_tiles": ROOT / "sample_dems" / "synthetic_tiles" / "tile_r0_c0.tif",
    "synthetic_feet": ROOT / "sample_dems" / "synthetic_feet.tif",
    "synthetic_voids": ROOT / "sample_dems" / "synthetic_voids.tif",
}
SHARED = Path(os.environ.get("OBSCURANCE_SHARED_DEMS", ROOT.parent / "shared" / "dems"))
if SHARED.is_dir():
    SAMPLES.update({
        "lidar_slo_ptuj": SHARED / "slo_ptuj_lidar1m_1000.tif",
        "usgs30m_sf_south_ft": SHARED / "sf_south_usgs24k_ft_converted.tif",
        "srtm_N44W072": SHARED / "N44W072.hgt",
    })
OUT = ROOT / "docs" / "img"
#: Percentiles the grey panels are stretched to.
STRETCH = (2.0, 98.0)
#: Colour of nodata pixels (voids), so that they differ from W = 1.
NODATA_COLOUR = "#f3c9c9"
#: The line under every figure.
CAPTION = ("byte outputs as QGIS shows them (2-98 % stretch); "
           "every method with its defaults (relief --shadows); nodata in pink")


def _read(path: Path) -> np.ndarray:
    with rasterio.open(path) as src:
        return src.read(1, masked=True).astype(float).filled(np.nan)


def _shown(path: Path) -> np.ndarray:
    """A byte output stretched to its recorded display range, as QGIS shows it (0..1)."""
    with rasterio.open(path) as src:
        low, high = display_range(src.tags(1))
        data = src.read(1, masked=True).astype(float).filled(np.nan)
    return np.clip((data - low) / (high - low), 0.0, 1.0)


def panels(dem: Path, work: Path) -> list[tuple[str, np.ndarray, str]]:
    """(title, array, colour map) for one DEM."""
    write = WriteOptions(jobs=1)
    result = [("DEM", _read(dem), "terrain")]
    for title, method in (("obscurance run (default)", MethodOptions()),
                          ("--method spline", MethodOptions(method="spline")),
                          ("--method horizon", MethodOptions(method="horizon"))):
        out = work / f"w_{method.method}.tif"
        obscurance_file(str(dem), str(out), method, write)
        result.append((title, _shown(out), "shown"))
    out = work / "relief.tif"
    relief_file(str(dem), str(out), relief=ReliefOptions(shadows=True), write=write)
    result.append(("relief --shadows", _shown(out), "shown"))
    gdaldem = shutil.which("gdaldem")
    if gdaldem:
        out = work / "hillshade.tif"
        with rasterio.open(dem) as src:
            geographic = src.crs.is_geographic
            z_unit = normalise_unit(src.units[0] or "m")
            xy_m = 1.0 if geographic else src.crs.linear_units_factor[1]
        z_factor = METRES_PER_UNIT.get(z_unit, 1.0) / xy_m
        args = ["-s", "111120"] if geographic else []
        if abs(z_factor - 1.0) > 1e-9:
            args += ["-z", f"{z_factor:.10g}"]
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
    fig, axes = plt.subplots(1, len(items), figsize=(width, 3.0 * rows / cols + 0.65))
    for ax, (title, data, cmap) in zip(np.atleast_1d(axes), items):
        if cmap == "terrain":
            vmin = vmax = None
        elif cmap == "shown":
            cmap, vmin, vmax = "gray", 0.0, 1.0
        else:
            vmin, vmax = np.nanpercentile(data, STRETCH)
        colours = matplotlib.colormaps[cmap].copy()
        colours.set_bad(NODATA_COLOUR)
        ax.imshow(data, cmap=colours, interpolation="lanczos", vmin=vmin, vmax=vmax)
        ax.set_title(title, fontsize=9)
        ax.set_axis_off()
    fig.tight_layout(pad=0.3, rect=(0, 0.06, 1, 1))
    fig.text(0.5, 0.015, f"{name}: {CAPTION}", ha="center", va="bottom", fontsize=8)
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{name}.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    from PIL import Image  # matplotlib's own dependency

    with Image.open(path) as image:  # a 128-colour palette keeps each figure small
        small = image.convert("RGB").quantize(colors=128)
    small.save(path, optimize=True)
    return path


#: The real DEMs for the low-sun shadow figure.
LOW_SUN = {"slo_ptuj (1 m lidar)": SHARED / "slo_ptuj_lidar1m_1000.tif",
           "N44W072 (SRTM 3\")": SHARED / "N44W072.hgt"}
LOW_SUN_LIGHT = "315,12"


def render_low_sun() -> Path | None:
    """``relief`` at a low sun without and with ``--shadows``, on lidar and SRTM."""
    dems = {name: path for name, path in LOW_SUN.items() if path.exists()}
    if not dems:
        return None
    write = WriteOptions(dtype="float32", jobs=1)
    fig, axes = plt.subplots(len(dems), 2, figsize=(8.0, 4.2 * len(dems)), squeeze=False)
    with tempfile.TemporaryDirectory() as tmp:
        for row, (name, dem) in enumerate(dems.items()):
            for col, shadows in enumerate((False, True)):
                out = Path(tmp) / f"{row}_{col}.tif"
                relief_file(str(dem), str(out), relief=ReliefOptions(
                    lights=(LOW_SUN_LIGHT,), shadows=shadows), write=write)
                data = _read(out)
                colours = matplotlib.colormaps["gray"].copy()
                colours.set_bad(NODATA_COLOUR)
                axes[row, col].imshow(data, cmap=colours, interpolation="lanczos",
                                      vmin=0.0, vmax=1.0)
                flag = " --shadows" if shadows else ""
                axes[row, col].set_title(f"{name}: relief --light {LOW_SUN_LIGHT}{flag}",
                                         fontsize=8)
                axes[row, col].set_axis_off()
    fig.tight_layout(pad=0.3, rect=(0, 0.03, 1, 1))
    fig.text(0.5, 0.01, "relief shading I in [0, 1], no stretch; default ambient/diffuse and "
             "shadow length", ha="center", va="bottom", fontsize=8)
    path = OUT / "relief_low_sun.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    from PIL import Image

    with Image.open(path) as image:
        small = image.convert("RGB").quantize(colors=128)
    small.save(path, optimize=True)
    return path


def main() -> int:
    only_low_sun = "--low-sun" in sys.argv[1:]
    for name, dem in ({} if only_low_sun else SAMPLES).items():
        path = render(name, dem)
        print(f"{path.relative_to(ROOT)}: {path.stat().st_size // 1024} KB")
    path = render_low_sun()
    if path is not None:
        print(f"{path.relative_to(ROOT)}: {path.stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
