"""The band statistics a run writes (``STATISTICS_*``, what QGIS stretches by) against numpy on
the written pixels, for an output of many windows computed by several workers: the merge of
the windows' statistics is what is checked (each window's alone is a sum over its pixels)."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio

from obscurance import MethodOptions, WriteOptions, obscurance_file


@pytest.mark.parametrize("dtype", ["byte", "float32"])
def test_statistics_of_many_windows_are_the_pixels(tmp_path, dem_path, dtype):
    out = tmp_path / f"o_{dtype}.tif"
    obscurance_file(str(dem_path), str(out), MethodOptions(method="spline"),
                    WriteOptions(dtype=dtype, block_size=64, jobs=2))
    with rasterio.open(out) as f:
        data = f.read(1).astype(np.float64)
        nodata = f.nodata
        stats = {k: float(v) for k, v in f.tags(1).items() if k.startswith("STATISTICS_")}
    valid = data[data != nodata]
    assert 0 < valid.size < data.size  # the DEM has voids: nodata is not counted
    assert stats["STATISTICS_MINIMUM"] == pytest.approx(valid.min(), rel=1e-6)
    assert stats["STATISTICS_MAXIMUM"] == pytest.approx(valid.max(), rel=1e-6)
    assert stats["STATISTICS_MEAN"] == pytest.approx(valid.mean(), rel=1e-6)
    assert stats["STATISTICS_STDDEV"] == pytest.approx(valid.std(), rel=1e-4)
    assert stats["STATISTICS_VALID_PERCENT"] == pytest.approx(100 * valid.size / data.size,
                                                              rel=1e-5)
