"""Render the landform panel of the default method (docs/img/landforms_default.png).

A developer tool (needs matplotlib). Run from the repository root::

    PYTHONPATH=src:tests python docs/make_landforms_default.py

Four synthetic landforms of ``tests/landforms.py`` (512² px, 10 m pixels): a Gaussian hill
(σ = 50 px, 300 m), a crater (rim radius 100 px, 150 m), a cone (radius 100 px, 300 m) and
a valley at 30° to the grid; one row each, with the byte output of ``obscurance run``'s
default (the multiscale method), of ``--method horizon`` (its pyramid) and of ``--method
horizon --horizon-algorithm exact`` (the integral itself), every panel stretched to its
2-98 % percentiles as QGIS shows it and drawn at 1:1 (one DEM pixel, one image pixel). Also
prints each panel's most uneven ring (p98 − p2 of the bytes along a ring around the centre,
from 12 px out) as a Markdown table.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import rasterio  # noqa: E402
from rasterio.transform import from_origin  # noqa: E402

from obscurance import MethodOptions, WriteOptions, obscurance_file  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from landforms import cone, crater, gaussian_hill, inclined_valley  # noqa: E402

OUT = ROOT / "docs" / "img"
LANDFORMS = {"Gaussian hill": gaussian_hill(), "crater": crater(), "cone": cone(),
             "valley at 30°": inclined_valley()}
METHODS = {"obscurance run (default)": MethodOptions(),
           "--method horizon": MethodOptions(method="horizon"),
           "--horizon-algorithm exact": MethodOptions(method="horizon",
                                                      horizon_algorithm="exact")}
STRETCH = (2.0, 98.0)


def byte_output(dem: np.ndarray, method: MethodOptions, work: Path) -> np.ndarray:
    """The byte output of one method on a DEM of 10 m pixels."""
    src, out = work / "dem.tif", work / "out.tif"
    with rasterio.open(src, "w", driver="GTiff", width=dem.shape[1], height=dem.shape[0],
                       count=1, dtype="float32", crs="EPSG:32633",
                       transform=from_origin(500000.0, 5200000.0, 10.0, 10.0)) as dst:
        dst.write(dem.astype(np.float32), 1)
    obscurance_file(str(src), str(out), method, WriteOptions(dtype="uint8", overwrite=True))
    with rasterio.open(out) as f:
        return f.read(1).astype(np.float64)


def worst_ring(dn: np.ndarray) -> tuple[float, int]:
    """The largest p98 − p2 of the bytes along a ring (12 px … n/2 − 100 px) and its radius."""
    n = dn.shape[0]
    o = np.arange(n) - n // 2
    ring = np.rint(np.hypot(o[:, None], o[None, :])).astype(int)
    spreads = [(float(np.ptp(np.percentile(dn[ring == r], STRETCH, method="nearest"))), r)
               for r in range(12, n // 2 - 100 + 1)]
    return max(spreads)


def main() -> int:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, dem in LANDFORMS.items():
            rows.append((name, [(title, byte_output(dem, m, Path(tmp)))
                                for title, m in METHODS.items()]))
    n = 512
    dpi = 100
    fig = plt.figure(figsize=(3 * n / dpi, 4 * (n + 28) / dpi + 0.3), dpi=dpi)
    lines = ["| landform | " + " | ".join(METHODS) + " |", "|---|" + "---:|" * len(METHODS)]
    for i, (name, panels) in enumerate(rows):
        cells = []
        for j, (title, dn) in enumerate(panels):
            ax = fig.add_axes((j / 3, 1 - (i + 1) * (n + 28) / (4 * (n + 28) + 30), 1 / 3,
                               n / (4 * (n + 28) + 30)))
            low, high = np.percentile(dn, STRETCH)
            ax.imshow(np.clip((dn - low) / max(high - low, 1.0), 0, 1), cmap="gray",
                      vmin=0, vmax=1, interpolation="nearest")
            ax.set_axis_off()
            spread, radius = worst_ring(dn)
            ring = f", worst ring {spread:.0f} DN" if name != "valley at 30°" else ""
            ax.set_title(f"{name}: {title}{ring}", fontsize=8, pad=2)
            cells.append(f"{spread:.0f} DN (r = {radius} px)" if ring else "")
        if name != "valley at 30°":
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    fig.text(0.5, 0.002, "byte outputs, each stretched 2-98 % as QGIS shows it; 1:1; "
             "10 m pixels", ha="center", va="bottom", fontsize=8)
    OUT.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT / "landforms_default.png", dpi=dpi)
    plt.close(fig)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
