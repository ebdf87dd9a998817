"""Relief shading: analytic cases, agreement with gdaldem, seamless tiling, COG/QML/preview."""

from __future__ import annotations

import math
import shutil
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner
from rasterio.transform import from_origin

from obscurance.api import WriteOptions, obscurance_file, relief_file
from obscurance.cli import main
from obscurance.io.sideoutputs import QGIS_BLEND_MULTIPLY
from obscurance.methods.relief import (Light, ReliefParams, cast_shadows, horn_gradient,
                                       relief_shading)
from obscurance.params import MethodOptions, ReliefOptions

from conftest import read, write_dem

GDALDEM = shutil.which("gdaldem")
needs_gdaldem = pytest.mark.skipif(GDALDEM is None, reason="gdaldem is not installed")
DIRECT_ONLY = dict(ambient=0.0, diffuse=1.0)


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def plane(rows, cols, gx, gy, cell=10.0):
    """z = gx * east + gy * north (metres), on a grid of ``cell`` m pixels."""
    east = np.arange(cols) * cell
    north = -np.arange(rows)[:, None] * cell
    return (200.0 + gx * east + gy * north + 0 * north).astype(np.float64)


# ---------------------------------------------------------------- analytic
def test_plane_facing_the_light_is_brightest():
    light = Light(315.0, 45.0)
    params = ReliefParams(lights=(light,), **DIRECT_ONLY)
    shade = {}
    # facing NW: rising to the SE, i.e. z grows east and south
    for name, (gx, gy) in {"towards": (0.5, -0.5), "flat": (0.0, 0.0),
                           "away": (-1.5, 1.5), "side": (0.5, 0.5)}.items():
        z = plane(20, 20, gx, gy)
        out = relief_shading(np.ones_like(z), z, np.full(20, 10.0), 10.0, params)
        shade[name] = float(out[10, 10])
    assert shade["towards"] > shade["flat"] > shade["side"] > shade["away"]
    assert shade["flat"] == pytest.approx(math.sin(math.radians(45)), abs=1e-6)
    # the normal of the "towards" plane is 35.3 degrees from the light
    n = np.array([-0.5, 0.5, 1.0]) / math.sqrt(1.5)
    l = np.array([-math.sqrt(0.5) * math.sqrt(0.5), math.sqrt(0.5) * math.sqrt(0.5),
                  math.sqrt(0.5)])
    assert shade["towards"] == pytest.approx(float(n @ l), abs=1e-6)
    assert shade["away"] == 0.0  # slope 65 degrees away from a 45 degree light


def test_horn_gradient_in_ground_units_per_row():
    z = plane(9, 11, 0.3, -0.2, cell=1.0)
    dx = np.linspace(1.0, 2.0, 9)  # pixels twice as wide in the south: slope halves there
    z_wide = z.copy()
    de, dn = horn_gradient(z_wide, dx, 1.0)
    assert de[4, 5] == pytest.approx(0.3 / dx[4])
    assert dn[4, 5] == pytest.approx(-0.2)


def test_shadow_behind_a_wall_only_with_shadows():
    z = np.full((40, 60), 100.0)
    z[:, 30] = 150.0  # a north-south wall, 50 m high, 10 m pixels
    light = Light(270.0, 30.0)  # from the west, 30 degrees: shadow 86.6 m = 8.7 px long
    lit = cast_shadows(z, np.full(40, 10.0), 10.0, light, 1000.0)
    assert lit[:, :31].all() and not lit[:, 31:39].any() and lit[:, 39:].all()
    out = {}
    for shadows in (False, True):
        params = ReliefParams(lights=(light,), shadows=shadows, shadow_length_m=1000.0,
                              **DIRECT_ONLY)
        out[shadows] = relief_shading(np.ones_like(z), z, np.full(40, 10.0), 10.0, params)
    behind = (20, 35)
    assert out[False][behind] == pytest.approx(0.5, abs=1e-6)  # flat: sin 30
    assert out[True][behind] == 0.0
    assert out[True][20, 50] == out[False][20, 50]
    # too short a search misses the wall
    short = cast_shadows(z, np.full(40, 10.0), 10.0, light, 30.0)
    assert not short[20, 33] and short[20, 35]


def test_relief_combines_ambient_and_direct(tmp_path, dem_path):
    w_out, r_out = tmp_path / "w.tif", tmp_path / "r.tif"
    method = MethodOptions(piece_size="9px")
    obscurance_file(str(dem_path), str(w_out), method, WriteOptions(dtype="float32", jobs=1))
    relief_file(str(dem_path), str(r_out), method, ReliefOptions(ambient=1.0, diffuse=0.0),
                WriteOptions(dtype="float32", jobs=1))
    w, _ = read(w_out)
    r, profile = read(r_out)
    assert np.allclose(r, w, atol=1e-6)
    assert profile["tags"]["OBSCURANCE_PRODUCT"] == "relief"


# ---------------------------------------------------------------- seamless
@pytest.mark.parametrize("extra", [[], ["--shadows", "--shadow-length", "300m"],
                                   ["--multidirectional", "--shadows"]])
def test_tiles_and_jobs_do_not_change_relief(tmp_path, dem_path, extra):
    base = ["relief", dem_path, None, "--piece-size", "9px", "-q", "--light", "300,25",
            *extra]
    outputs = []
    for i, (block, jobs) in enumerate([(None, 1), (37, 1), (100, 2), (64, 2)]):
        out = tmp_path / f"r{i}.tif"
        args = [a if a is not None else out for a in base] + ["-j", jobs]
        if block:
            args += ["--block-size", block]
        result = invoke(*args)
        assert result.exit_code == 0, result.output
        outputs.append(read(out)[0])
    for got in outputs[1:]:
        assert np.array_equal(got, outputs[0])
    data, _ = read(dem_path)
    assert (outputs[0][data == -9999] == 0).all() and (outputs[0][data != -9999] > 0).all()


# ---------------------------------------------------------------- gdaldem
def _gdaldem(args, src, dst):
    subprocess.run([GDALDEM, "hillshade", "-q", "-compute_edges", *args, str(src), str(dst)],
                   check=True)
    data, _ = read(dst)
    return data


def _correlation(ours, theirs, mask):
    a, b = ours[mask].astype(np.float64), theirs[mask].astype(np.float64)
    return float(np.corrcoef(a, b)[0, 1])


@needs_gdaldem
@pytest.mark.parametrize("name, z_factor", [("slo_ptuj_lidar1m_1000.tif", 1.0),
                                            ("sf_south_usgs24k_ft_converted.tif", 0.3048)])
@pytest.mark.parametrize("multi", [False, True])
def test_direct_light_agrees_with_gdaldem(tmp_path, shared_dems, name, z_factor, multi):
    """Equal to gdaldem's rounding away from edges and voids (synthetic cases, and why, in
    test_relief_gdaldem.py). Catches on real data what those catch (light direction, Horn's
    gradient, the feet DEM's vertical unit, multidirectional weights), and masking faults
    around real voids."""
    from scipy import ndimage

    src = shared_dems / name
    ours_path = tmp_path / "ours.tif"
    relief_file(str(src), str(ours_path), MethodOptions(method="spline", piece_size="9px"),
                relief=ReliefOptions(multidirectional=multi, **DIRECT_ONLY),
                write=WriteOptions(jobs=1, dtype="float32"))
    ours, _ = read(ours_path)
    args = ["-z", str(z_factor)] + (["-multidirectional"] if multi else ["-az", "315", "-alt", "45"])
    theirs = _gdaldem(args, src, tmp_path / "gdal.tif").astype(np.float64)
    with rasterio.open(src) as ds:
        has_data = ds.read_masks(1) > 0
    comparable = np.zeros(has_data.shape, bool)
    comparable[1:-1, 1:-1] = True
    comparable &= ~ndimage.binary_dilation(~has_data, iterations=1)
    assert comparable.mean() > 0.9
    error_in_grey_levels = np.abs(1.0 + 254.0 * ours[comparable] - theirs[comparable])
    assert error_in_grey_levels.max() <= 0.5 + 0.02


@needs_gdaldem
def test_geographic_gradient_in_ground_units(tmp_path, shared_dems):
    """The SRTM tile: our per-row ground dx against gdaldem on the same grid in metres."""
    src = shared_dems / "N44W072.hgt"
    ours_path = tmp_path / "ours.tif"
    relief_file(str(src), str(ours_path), relief=ReliefOptions(**DIRECT_ONLY),
                write=WriteOptions(jobs=1, dtype="float32"))
    ours, _ = read(ours_path)
    with rasterio.open(src) as ds:
        data = ds.read(1)
        t = ds.transform
    from obscurance.units import ground_cell
    with rasterio.open(src) as ds:
        cell = ground_cell(ds.crs.to_wkt(), t, ds.width, ds.height)
    # the same heights on a metric grid with the centre latitude's ground pixel size
    metric = write_dem(tmp_path / "metric.tif", data, crs="EPSG:32619", nodata=-32768,
                       transform=from_origin(0.0, 0.0, cell.dx_m, cell.dy_m))
    theirs = _gdaldem(["-alt", "45", "-az", "315"], metric, tmp_path / "g.tif")
    naive = _gdaldem(["-alt", "45", "-az", "315", "-s", "111120"], src, tmp_path / "n.tif")
    ours_b = np.where(np.isnan(ours), 0, np.rint(ours * 254) + 1)
    rows = slice(550, 650)  # near the centre latitude, where both use the same dx
    mask = (theirs[rows] > 0) & (ours_b[rows] > 0)
    assert np.median(np.abs(ours_b[rows][mask] - theirs[rows][mask])) <= 1
    mask_all = (theirs > 0) & (ours_b > 0) & (naive > 0)
    assert _correlation(ours_b, theirs, mask_all) > 0.99
    # -s 111120 ignores the convergence of meridians: clearly worse than ground units
    assert _correlation(ours_b, naive, mask_all) < _correlation(ours_b, theirs, mask_all)


# ---------------------------------------------------------------- publishing
@pytest.mark.parametrize("command", ["run", "relief"])
@pytest.mark.parametrize("dtype", ["byte", "float32"])
def test_cog_is_valid_and_keeps_metadata(tmp_path, dem_path, command, dtype):
    cogeo = pytest.importorskip("rio_cogeo.cogeo")
    out = tmp_path / "o.tif"
    result = invoke(command, dem_path, out, "--cog", "--dtype", dtype, "-j", "1", "-q",
                    "--piece-size", "9px")
    assert result.exit_code == 0, result.output
    valid, errors, _ = cogeo.cog_validate(str(out))
    assert valid, errors
    with rasterio.open(out) as dst:
        assert dst.overviews(1), "a COG of this size should have overviews"
        stats = dst.tags(1)
        for key in ("MINIMUM", "MAXIMUM", "MEAN", "STDDEV"):
            assert f"STATISTICS_{key}" in stats
        assert dst.descriptions[0] == ("obscurance" if command == "run" else "relief")
        assert dst.units[0] == ("1" if dtype == "float32" else "DN")
        assert dst.colorinterp[0] == rasterio.enums.ColorInterp.gray
        assert dst.nodata == (0 if dtype == "byte" else -9999)
        assert dst.tags()["OBSCURANCE_METHOD"] == "multiscale"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dem.tif", "o.tif"]


def test_overviews_average_and_respect_nodata(tmp_path, dem_path):
    out = tmp_path / "o.tif"
    result = invoke("relief", dem_path, out, "--overviews", "-j", "1", "-q", "--block-size", "64")
    assert result.exit_code == 0, result.output
    with rasterio.open(out) as dst:
        assert dst.overviews(1) == [2]
        full = dst.read(1)
    with rasterio.open(out, overview_level=0) as ovr:
        over = ovr.read(1)
    assert over.shape == (102, 159)
    # the void (rows 50-60, cols 80-95) stays nodata in the overview, its surroundings do not
    assert over[27, 43] == 0 and over[40, 43] > 0
    # average, not nearest: smoother than the full resolution, same mean
    assert abs(over[over > 0].mean() - full[full > 0].mean()) < 1.0
    assert over[over > 0].std() < full[full > 0].std()


def test_qml_and_preview(tmp_path, dem_path):
    out = tmp_path / "shade.tif"
    png = tmp_path / "quick.png"
    result = invoke("relief", dem_path, out, "--qml", "--preview", png, "-j", "1")
    assert result.exit_code == 0, result.output
    qml = tmp_path / "shade.qml"
    root = ET.parse(qml).getroot()
    assert root.tag == "qgis"
    renderer = root.find("pipe/rasterrenderer")
    assert renderer.get("type") == "singlebandgray" and renderer.get("grayBand") == "1"
    assert int(root.find("blendMode").text) == QGIS_BLEND_MULTIPLY == 6
    _, profile = read(out)
    stats = profile["band_tags"]
    ce = renderer.find("contrastEnhancement")
    data, _ = read(out)
    valid = data[data > 0]
    cut = np.percentile(valid, [2, 98])
    # the style and the preview stretch to the display range: the 2-98 % cut of the data
    assert float(ce.find("minValue").text) == float(stats["OBSCURANCE_DISPLAY_MIN"])
    assert float(ce.find("maxValue").text) == float(stats["OBSCURANCE_DISPLAY_MAX"])
    assert float(stats["OBSCURANCE_DISPLAY_MIN"]) == pytest.approx(cut[0], abs=1)
    assert float(stats["OBSCURANCE_DISPLAY_MAX"]) == pytest.approx(cut[1], abs=1)
    with rasterio.open(png) as p:  # noqa: SIM117 - a PNG has no georeferencing
        assert p.driver == "PNG" and p.dtypes[0] == "uint8"
        assert p.width / p.height == pytest.approx(profile["width"] / profile["height"], rel=0.02)
        shown = p.read(1)
    shown = shown[shown > 0]
    assert 0.005 < np.mean(shown == 1) < 0.05 and 0.005 < np.mean(shown == 255) < 0.05
    # existing side files are refused without --overwrite, before any work
    again = invoke("relief", dem_path, tmp_path / "other.tif", "--preview", png, "-j", "1")
    assert again.exit_code == 1 and "exists" in again.output
    assert not (tmp_path / "other.tif").exists()


def test_preview_downsamples_large_outputs(tmp_path):
    from conftest import fractal_terrain

    dem = write_dem(tmp_path / "big.tif", fractal_terrain(600, 2100, seed=3))
    png = tmp_path / "p.png"
    result = invoke("relief", dem, tmp_path / "o.tif", "--preview", png, "-q",
                    "--ambient", "0", "--diffuse", "1")
    assert result.exit_code == 0, result.output
    with rasterio.open(png) as p:
        assert p.width == 1024 and p.height == 293


@pytest.mark.parametrize("args, fragment", [
    (["--light", "315"], "AZIMUTH,ALTITUDE"),
    (["--light", "315,0"], "altitude"),
    (["--light", "a,b"], "AZIMUTH,ALTITUDE"),
    (["--shadow-length", "1km"], "needs --shadows"),
    (["--shadows", "--shadow-length", "-3m"], "positive"),
    (["--ambient", "-1"], "non-negative"),
    (["--multidirectional", "--light", "1,2", "--light", "3,4"], "at most one"),
])
def test_relief_parameter_errors_are_one_line(tmp_path, dem_path, args, fragment):
    result = invoke("relief", dem_path, tmp_path / "o.tif", *args)
    assert result.exit_code == 2  # a bad option value is a usage error
    assert "Traceback" not in result.output
    assert result.output.strip().splitlines()[-1].startswith("Error")
    assert fragment in result.output
    assert not (tmp_path / "o.tif").exists()


def test_relief_report_and_help(tmp_path, dem_path):
    result = invoke("relief", dem_path, tmp_path / "o.tif", "--shadows", "-j", "1")
    assert result.exit_code == 0, result.output
    assert "lights (azimuth, altitude, intensity): 315,45,1" in result.output
    assert "cast shadows: up to" in result.output
    text = invoke("relief", "--help").output
    for option in ("--light", "--multidirectional", "--shadows", "--shadow-length",
                   "--ambient", "--diffuse", "--cog", "--overviews", "--qml", "--preview",
                   "--piece-size"):
        assert option in text

