"""What a batch reads and writes per tile, cheaply: a plain mosaic of small tiles read through
VRTs of many tiles at once, a written output checked from its TIFF directory; both against
references built from the definition (numpy compositing, the file's own bytes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin
from rasterio.windows import Window

from obscurance.batch import build_mosaic
from obscurance.io.mosaic import MosaicReader, elevation_limits
from obscurance.io.mosaicvrt import NOT_PLAIN
from obscurance.io.reading import describe_dem
from obscurance.io.tiffcheck import TiffError, missing_block

from conftest import fractal_terrain, write_dem

X0, Y0, PX = 500000.0, 5200000.0, 10.0


def tiled_mosaic(folder: Path, z: np.ndarray, size: int, dtype: str, nodata, skip=()):
    """``z`` cut into tiles of ``size`` px (as ``dtype``), the tiles at ``skip`` left out;
    the mosaic and the merged heights as the reader must give them (NaN where invalid)."""
    folder.mkdir()
    tiles, merged = [], np.full(z.shape, np.nan, dtype=np.float32)
    for r in range(0, z.shape[0], size):
        for c in range(0, z.shape[1], size):
            if (r, c) in skip:
                continue
            part = z[r:r + size, c:c + size].astype(dtype)
            path = write_dem(folder / f"t_{r}_{c}.tif", part, nodata=nodata,
                             transform=from_origin(X0 + c * PX, Y0 - r * PX, PX, PX))
            tiles.append(describe_dem(str(path)))
            values = part.astype(np.float32)
            bad = ~np.isfinite(values) | ((values == np.float32(nodata)) if nodata is not None
                                          else False)
            values[bad] = np.nan
            merged[r:r + size, c:c + size] = values
    return build_mosaic(tiles)[0], merged


@pytest.mark.parametrize("dtype, nodata", [("float32", -9999.0), ("int16", -32768),
                                           ("uint16", None), ("float32", None)])
def test_plain_mosaic_reads_as_the_merged_heights(tmp_path, dtype, nodata):
    z = fractal_terrain(70, 90, seed=3, relief=500.0)
    if dtype == "float32":
        z[5, 7], z[40, 41] = np.nan, np.inf  # invalid however given
    if nodata is not None:
        z[10:14, 20:30] = nodata
    mosaic, merged = tiled_mosaic(tmp_path / "in", z, 16, dtype, nodata, skip={(32, 48)})
    assert mosaic.plain is not NOT_PLAIN  # read through VRTs, not tile by tile
    top, left = mosaic.offsets[0]
    assert (top, left) == (0, 0)
    with MosaicReader(mosaic) as reader:
        for window in (Window(0, 0, 90, 70), Window(-9, -5, 40, 30), Window(33, 21, 70, 60),
                       Window(48, 32, 16, 16), Window(100, 0, 5, 5)):
            dem, valid = reader.read(window)
            expected = np.full((int(window.height), int(window.width)), np.nan, np.float32)
            r0, c0 = int(window.row_off), int(window.col_off)
            rs, cs = slice(max(r0, 0), max(min(r0 + int(window.height), 70), 0)), \
                slice(max(c0, 0), max(min(c0 + int(window.width), 90), 0))
            expected[rs.start - r0:rs.stop - r0, cs.start - c0:cs.stop - c0] = merged[rs, cs]
            assert np.array_equal(valid, np.isfinite(expected))
            assert np.array_equal(dem, expected, equal_nan=True)
    limits = elevation_limits(mosaic)
    assert limits is not None and not limits.from_statistics
    assert (limits.low, limits.high) == (float(np.nanmin(merged)), float(np.nanmax(merged)))


def test_mosaics_that_are_not_plain_are_read_tile_by_tile(tmp_path):
    z = fractal_terrain(40, 40, seed=4)
    mosaic, _ = tiled_mosaic(tmp_path / "a", z, 20, "float32", -9999.0)
    assert mosaic.plain is not NOT_PLAIN
    mixed = build_mosaic([mosaic.tiles[0], describe_dem(str(write_dem(
        tmp_path / "other.tif", z[:20, 20:], nodata=-1.0,
        transform=from_origin(X0 + 20 * PX, Y0, PX, PX))))])[0]
    assert mixed.plain is NOT_PLAIN  # two nodata values
    big, _ = tiled_mosaic(tmp_path / "b", fractal_terrain(300, 300, seed=5), 300, "float32",
                          None)
    assert big.plain is NOT_PLAIN  # large tiles: each read through the block cache


def write_output(path: Path, **options) -> tuple[int, int]:
    data = np.arange(300 * 200, dtype=np.uint32).reshape(300, 200) % 251 + 1
    with rasterio.open(path, "w", driver="GTiff", width=200, height=300, count=1,
                       dtype="uint8", crs="EPSG:32633", nodata=0,
                       transform=from_origin(X0, Y0, PX, PX), **options) as dst:
        dst.write(data.astype(np.uint8), 1)
    return 200, 300


@pytest.mark.parametrize("options", [
    dict(tiled=True, blockxsize=64, blockysize=64, compress="deflate"),
    dict(tiled=False, compress="deflate"), dict(BIGTIFF="YES", tiled=True, blockxsize=128,
                                                blockysize=128)])
def test_written_output_checked_from_its_directory(tmp_path, options):
    path = tmp_path / "out.tif"
    width, height = write_output(path, **options)
    assert missing_block(str(path), width, height) is None
    assert missing_block(str(path), width + 1, height) == "the written file is 200 x 300 px"
    with rasterio.open(path) as src:  # the last block as GDAL reads it: cut off
        rows, cols = src.block_shapes[0]
        last = (-(-height // rows) - 1, -(-width // cols) - 1)
        offset = int(src.get_tag_item(f"BLOCK_OFFSET_{last[1]}_{last[0]}", "TIFF", bidx=1))
    data = path.read_bytes()
    cut = tmp_path / "cut.tif"
    cut.write_bytes(data[:offset + 1])
    assert missing_block(str(cut), width, height) == \
        f"block (row {last[0]}, column {last[1]}) was not written"
    (tmp_path / "junk.tif").write_bytes(b"not a tiff at all")
    with pytest.raises(TiffError):
        missing_block(str(tmp_path / "junk.tif"), width, height)
