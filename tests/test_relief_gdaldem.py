"""Direct light of ``obscurance relief`` against ``gdaldem hillshade`` on synthetic DEMs.

gdaldem is an independent implementation of the same formula (Horn's gradient, Lambert's
cosine, the light's azimuth and altitude; ``-multidirectional`` its weighted four lights),
and stores ``round(1 + 254 cos)`` with 1 for shaded slopes. So away from the raster edge
and from voids (where the two fill in differently: gdaldem's ``-compute_edges``
extrapolates) our float32 output must equal ``(gdaldem - 1) / 254`` to within half a grey
level: only gdaldem's rounding remains. The tests with ``../shared`` are in
``test_relief.py``; these need only gdaldem (``.ci/run`` installs it).
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner
from rasterio.transform import from_origin
from scipy import ndimage

from obscurance.cli import main

from conftest import fractal_terrain, write_dem

GDALDEM = shutil.which("gdaldem")
pytestmark = pytest.mark.skipif(GDALDEM is None, reason="gdaldem is not installed "
                                "(apt-get install gdal-bin)")
NODATA = -9999.0


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """Rough terrain with a void: in metres on 10 m pixels, and the same heights in feet on
    10 m x 15 m pixels."""
    folder = tmp_path_factory.mktemp("gdaldem")
    data = fractal_terrain(301, 257, seed=9, relief=400.0)
    data[100:130, 50:90] = NODATA
    metres = write_dem(folder / "m.tif", data, nodata=NODATA, units="m")
    feet = np.where(data == NODATA, NODATA, data / 0.3048).astype(np.float32)
    feet_path = write_dem(folder / "ft.tif", feet, nodata=NODATA, units="ft",
                          transform=from_origin(500000.0, 5200000.0, 10.0, 15.0))
    return {"m": (metres, data), "ft": (feet_path, data)}


def comparable(data: np.ndarray) -> np.ndarray:
    """Pixels whose whole 3 x 3 neighbourhood is inside the raster and has data."""
    inner = np.zeros(data.shape, bool)
    inner[1:-1, 1:-1] = True
    return inner & ~ndimage.binary_dilation(data == NODATA, iterations=1)


@pytest.mark.parametrize("dem, ours_args, gdal_args", [
    ("m", [], ["-az", "315", "-alt", "45"]),
    ("m", ["--light", "200,30"], ["-az", "200", "-alt", "30"]),
    ("ft", ["--light", "80,60"], ["-az", "80", "-alt", "60", "-z", "0.3048"]),
    ("m", ["--multidirectional"], ["-multidirectional"]),
    ("ft", ["--multidirectional"], ["-multidirectional", "-z", "0.3048"]),
])
def test_direct_light_equals_gdaldem_hillshade(tmp_path, synthetic, dem, ours_args, gdal_args):
    """Catches: azimuth measured the wrong way (or from east), altitude as zenith angle, the
    gradient's sign or axis swapped, dx and dy swapped (the feet DEM has 10 x 15 m pixels),
    the vertical unit not converted, Horn's weights wrong, gdaldem's multidirectional weights
    or azimuths wrong, shaded slopes not clamped to 0.
    """
    src, data = synthetic[dem]
    ours_path, theirs_path = tmp_path / "ours.tif", tmp_path / "gdal.tif"
    result = CliRunner().invoke(main, [
        "relief", str(src), str(ours_path), "--method", "spline", "--piece-size", "9px",
        "--ambient", "0", "--diffuse", "1", "--dtype", "float32", "-j", "1", "-q", *ours_args])
    assert result.exit_code == 0, result.output
    subprocess.run([GDALDEM, "hillshade", "-q", "-compute_edges", *gdal_args, str(src),
                    str(theirs_path)], check=True)
    with rasterio.open(ours_path) as a, rasterio.open(theirs_path) as b:
        ours, theirs = a.read(1).astype(np.float64), b.read(1).astype(np.float64)
    mask = comparable(data)
    assert mask.mean() > 0.95
    error_in_grey_levels = np.abs(1.0 + 254.0 * ours[mask] - theirs[mask])
    assert error_in_grey_levels.max() <= 0.5 + 0.02  # gdaldem rounds (in float32)
    # the comparison has something to compare: lit, grazing and shaded slopes alike
    assert np.ptp(theirs[mask]) > 150
    # nodata where the input has none, and nowhere else
    assert np.array_equal(ours == NODATA, data == NODATA)
