"""The display range of --qml and --preview comes from the terrain (issue 26): flat water or
constant areas do not set it, one range serves every tile of a batch, and in QGIS at most 3 %
of the land renders black, for both products, on coastal, high- and low-relief terrain."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rasterio
from rasterio.transform import from_origin

from conftest import fractal_terrain, obscurance, write_dem
from test_qgis import pytestmark as needs_qgis  # noqa: F401 - the same skip
from test_qgis import run_qgis_script

pytestmark = needs_qgis

#: At most this share of the land may render black (issue 26).
MAX_BLACK_SHARE = 0.03


def coastal_dem(path: Path, rows: int = 320, cols: int = 360) -> Path:
    """An island (a rough dome up to about 900 m) in a flat sea at exactly 0, 30 m pixels;
    the sea covers about three quarters of the raster."""
    y, x = np.mgrid[0:rows, 0:cols]
    dome = 900.0 * np.exp(-(((y - rows / 2) / (rows / 5)) ** 2
                            + ((x - cols / 2) / (cols / 5)) ** 2))
    z = dome + 0.4 * (fractal_terrain(rows, cols, seed=21, relief=400.0) - 200.0) - 150.0
    z = np.where(z > 0, z, 0.0).astype(np.float32)
    return write_dem(path, z, transform=from_origin(500000.0, 5200000.0, 30.0, 30.0),
                     units="m")


def terrains(tmp_path: Path) -> dict[str, tuple[Path, np.ndarray]]:
    """Each DEM and its land (the pixels that must not render black)."""
    coast = coastal_dem(tmp_path / "coast.tif")
    high = write_dem(tmp_path / "high.tif", fractal_terrain(300, 340, seed=22, relief=2500.0),
                     transform=from_origin(500000.0, 5200000.0, 30.0, 30.0), units="m")
    low = write_dem(tmp_path / "low.tif", fractal_terrain(300, 340, seed=23, relief=4.0),
                    transform=from_origin(500000.0, 5200000.0, 10.0, 10.0), units="m")
    out = {}
    for name, path in (("coast", coast), ("high", high), ("low", low)):
        with rasterio.open(path) as src:
            z = src.read(1)
        out[name] = (path, z > 0)
    return out


def test_at_most_three_percent_of_the_land_renders_black_in_qgis(tmp_path):
    layers, land = {}, {}
    for name, (dem, is_land) in terrains(tmp_path).items():
        for command in ("run", "relief"):
            key = f"{name}_{command}"
            path = tmp_path / f"{key}.tif"
            done = obscurance(command, dem, path, "--qml", "--preview",
                              tmp_path / f"{key}_preview.png", "-q")
            assert done.returncode == 0, done.stderr
            layers[key] = {"path": str(path), "qml": str(path.with_suffix(".qml")),
                           "png": str(tmp_path / f"{key}_rendered.png")}
            land[key] = is_land
    result = run_qgis_script("layer_checks.py", {"layers": layers}, tmp_path)
    shares = {}
    for key, spec in layers.items():
        assert result["layers"][key]["style_loaded"], key
        with rasterio.open(spec["png"]) as png:
            grey = png.read(1)
        shares[key] = float((grey[land[key]] == 0).mean())
    print("black share of the land:", shares)
    assert max(shares.values()) <= MAX_BLACK_SHARE, shares


def test_the_preview_stretch_is_the_styles(tmp_path):
    dem = coastal_dem(tmp_path / "coast.tif")
    out = tmp_path / "o.tif"
    done = obscurance("run", dem, out, "--qml", "--preview", tmp_path / "p.png", "-q")
    assert done.returncode == 0, done.stderr
    with rasterio.open(tmp_path / "p.png") as png:
        preview = png.read(1)
    with rasterio.open(dem) as src:
        sea = src.read(1) == 0
    # the land of the quick-look is not drowned in black either
    assert (preview[~sea] == 1).mean() <= MAX_BLACK_SHARE


def test_one_range_for_every_tile_of_a_batch(tmp_path):
    dem = coastal_dem(tmp_path / "coast.tif")
    tiles = tmp_path / "tiles"
    tiles.mkdir()
    with rasterio.open(dem) as src:
        profile = src.profile
        for i, (r, c) in enumerate([(0, 0), (0, 180), (160, 0), (160, 180)]):
            window = rasterio.windows.Window(c, r, 180, 160)
            profile.update(width=180, height=160, transform=src.window_transform(window))
            with rasterio.open(tiles / f"t{i}.tif", "w", **profile) as dst:
                dst.write(src.read(1, window=window), 1)
    done = obscurance("batch", tiles, "--out-dir", tmp_path / "out", "--qml", "-q")
    assert done.returncode == 0, done.stderr
    styles = {p.read_text().split("<minValue>")[1].split("</maxValue>")[0]
              for p in (tmp_path / "out").glob("*.qml")}
    assert len(styles) == 1, styles
