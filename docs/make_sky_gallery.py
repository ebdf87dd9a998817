"""Render the sky-light gallery (docs/img/sky_*.png) from the real DEMs of ../shared/dems.

A developer tool (needs matplotlib, not a run-time dependency)::

    python docs/make_sky_gallery.py

For lidar (slo_ptuj, 1 m), a 30 m DEM in feet (sf_south) and SRTM (N44W072, 3"), crops of
each: ``gdaldem hillshade`` beside ``obscurance relief --shadows``, the overcast sky light
(``obscurance sky``), and the relief lit by each of the three skies (``relief --sky
uniform``, ``relief --sky overcast``, ``relief --sky clear``, with shadows): ``sky_gallery.png``. Then a low sun (10
degrees) with hard shadows and with ``--sun-size 1`` and ``--sun-size 4``:
``sky_soft_shadows.png``. Every panel is the byte output stretched 2-98 %, as QGIS shows it.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import rasterio  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("OBSCURANCE_SHARED_DEMS", ROOT.parent / "shared" / "dems"))
OUT = ROOT / "docs" / "img"
EXE = str(Path(sys.executable).with_name("obscurance"))
#: name, file, window (col, row, width, height), extra gdaldem options (scale: ft or degrees)
DEMS = [
    ("lidar 1 m (slo_ptuj)", "slo_ptuj_lidar1m_1000.tif", (300, 0, 500, 500), []),
    ("30 m, feet (sf_south)", "sf_south_usgs24k_ft_converted.tif", (0, 0, 371, 466),
     ["-s", "3.2808"]),
    ('SRTM 3" (N44W072)', "N44W072.hgt", (300, 300, 500, 500), ["-s", "111120"]),
]
LIGHT = "315,45"
LOW_SUN = "135,10"


def crop(src: Path, window: tuple[int, int, int, int], dst: Path) -> Path:
    subprocess.run(["gdal_translate", "-q", "-srcwin", *map(str, window), str(src), str(dst)],
                   check=True)
    return dst


def obscurance(*args: object) -> None:
    subprocess.run([EXE, *map(str, args), "--overwrite", "-q"], check=True)


def shown(path: Path) -> np.ndarray:
    with rasterio.open(path) as src:
        data = src.read(1).astype(float)
        nodata = src.nodata
    if nodata is not None:
        data[data == nodata] = np.nan
    low, high = np.nanpercentile(data, [2.0, 98.0])
    return np.clip((data - low) / max(high - low, 1e-9), 0.0, 1.0)


def figure(rows: list[tuple[str, list[tuple[str, Path]]]], out: Path, title: str) -> None:
    ncol = max(len(panels) for _, panels in rows)
    fig, axes = plt.subplots(len(rows), ncol, figsize=(3.2 * ncol, 3.4 * len(rows)),
                             squeeze=False)
    for i, (name, panels) in enumerate(rows):
        for j in range(ncol):
            ax = axes[i, j]
            ax.set_axis_off()
            if j < len(panels):
                label, path = panels[j]
                ax.imshow(shown(path), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
                ax.set_title(f"{name}\n{label}" if j == 0 else label, fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main() -> None:
    if not SHARED.is_dir():
        sys.exit(f"{SHARED} is not present")
    OUT.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="sky_gallery_"))
    gallery, soft = [], []
    for k, (name, file, window, scale) in enumerate(DEMS):
        dem = crop(SHARED / file, window, tmp / f"dem{k}.tif")
        p = {key: tmp / f"{key}{k}.tif" for key in
             ("hill", "shadows", "sky", "uniform", "overcast", "clear", "low", "soft1",
              "soft4")}
        subprocess.run(["gdaldem", "hillshade", "-q", "-compute_edges", "-az", "315", "-alt",
                        "45", *scale, str(dem), str(p["hill"])], check=True)
        obscurance("relief", dem, p["shadows"], "--shadows", "--light", LIGHT)
        obscurance("sky", dem, p["sky"], "--model", "overcast", "--directions", "32")
        obscurance("relief", dem, p["uniform"], "--shadows", "--light", LIGHT, "--sky",
                   "uniform", "--directions", "32")
        obscurance("relief", dem, p["overcast"], "--shadows", "--light", LIGHT, "--sky",
                   "overcast", "--directions", "32")
        obscurance("relief", dem, p["clear"], "--shadows", "--light", LIGHT, "--sky", "clear",
                   "--directions", "32")
        obscurance("relief", dem, p["low"], "--shadows", "--light", LOW_SUN)
        obscurance("relief", dem, p["soft1"], "--shadows", "--light", LOW_SUN, "--sun-size", 1)
        obscurance("relief", dem, p["soft4"], "--shadows", "--light", LOW_SUN, "--sun-size", 4)
        gallery.append((name, [("gdaldem hillshade 315,45", p["hill"]),
                               ("relief --shadows", p["shadows"]),
                               ("sky --model overcast (S)", p["sky"]),
                               ("relief --shadows --sky uniform", p["uniform"]),
                               ("relief --shadows --sky overcast", p["overcast"]),
                               ("relief --shadows --sky clear", p["clear"])]))
        soft.append((name, [(f"relief --shadows --light {LOW_SUN}", p["low"]),
                            ("... --sun-size 1", p["soft1"]),
                            ("... --sun-size 4", p["soft4"])]))
    figure(gallery, OUT / "sky_gallery.png",
           "Sky light: byte outputs stretched 2-98 % (as QGIS shows them); light 315,45; "
           "32 directions, default radius")
    figure(soft, OUT / "sky_soft_shadows.png",
           f"Soft shadows: a low sun ({LOW_SUN}), hard and with sun discs of 1 and 4 degrees")
    print(f"wrote {OUT / 'sky_gallery.png'} and {OUT / 'sky_soft_shadows.png'}")


if __name__ == "__main__":
    main()
