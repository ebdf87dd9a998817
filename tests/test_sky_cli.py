"""`obscurance sky` and `batch --product sky`: the files, windows, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from obscurance.cli import main
from obscurance.methods.sky import sky_illumination

from conftest import fractal_terrain, read, write_dem


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture
def dem(tmp_path):
    z = fractal_terrain(211, 187, seed=4, relief=300.0)
    z[100:108, 50:61] = -9999.0
    return write_dem(tmp_path / "dem.tif", z, nodata=-9999.0, units="m")


def test_sky_file_equals_the_array_function_and_tiles_agree(tmp_path, dem):
    opts = ["--model", "clear", "--sun", "120,25", "--radius", "70px", "--directions", "8",
            "--dtype", "float32", "-q"]
    outputs = []
    for i, (block, jobs) in enumerate([(None, 1), (53, 2), (100, 1)]):
        out = tmp_path / f"s{i}.tif"
        extra = ["--block-size", block] if block else []
        result = invoke("sky", dem, out, *opts, "-j", jobs, *extra)
        assert result.exit_code == 0, result.output
        outputs.append(read(out))
    for got, _ in outputs[1:]:
        assert np.array_equal(got, outputs[0][0])
    data, profile = outputs[0]
    tags = profile["tags"]
    assert tags["OBSCURANCE_SKY_MODEL"] == "clear" and tags["OBSCURANCE_SUN"] == "120,25"
    assert tags["OBSCURANCE_DIRECTIONS"] == "8" and float(tags["OBSCURANCE_RADIUS_M"]) == 700
    z = fractal_terrain(211, 187, seed=4, relief=300.0)
    valid = np.ones(z.shape, bool)
    valid[100:108, 50:61] = False
    want = sky_illumination(z, valid, np.full(z.shape[0], 10.0), 10.0, 1.0, 700.0, 8,
                            ("clear",), (120.0, 25.0))[0]
    ok = valid
    assert np.array_equal(data[ok], np.clip(want[ok], 0, 2))
    assert np.all(data[~ok] == -9999.0)
    assert data[ok].max() > 1.0  # sun-facing slopes


def test_sky_bytes_are_the_sky_tone(tmp_path, dem):
    f32, b8 = tmp_path / "f.tif", tmp_path / "b.tif"
    assert invoke("sky", dem, f32, "--dtype", "float32", "-q").exit_code == 0
    result = invoke("sky", dem, b8, "--qml")
    assert result.exit_code == 0, result.output
    assert "sky: overcast" in result.output and "radius 960 m" in result.output
    s, _ = read(f32)
    dn, profile = read(b8)
    ok = s != -9999.0
    # the sky tone written out from its documented formula
    a = -np.log(s[ok].astype(np.float64))
    g = np.sign(a) * np.minimum(1.0, np.log1p(np.abs(a) / 0.002) / np.log1p(np.log(2) / 0.002))
    assert np.array_equal(dn[ok], (128 - np.rint(127 * g)).astype(np.uint8))
    assert np.all(dn[~ok] == 0) and dn[ok].min() >= 1
    assert "A = -ln S" in profile["tags"]["OBSCURANCE_BYTE_ENCODING"]
    from obscurance.encoding import s_from_sky_tone, sky_tone

    back = s_from_sky_tone(dn[ok])
    # half a step of the tone: dA / dDN = (|A| + A0) ln(1 + A1 / A0) / 127
    inside = np.abs(a) < np.log(2)  # beyond, the tone saturates (1 or 255)
    err = np.abs(np.log(back) - np.log(s[ok]))
    assert np.all(err[inside] <= 0.024 * (np.abs(a[inside]) + 0.002) + 1e-6)
    assert sky_tone(np.array([1.0, 0.5, 2.0, 3.0, 0.1, np.nan])).tolist() == [128, 1, 255, 255,
                                                                              1, 0]
    assert (tmp_path / "b.qml").exists()


@pytest.mark.parametrize("args, message", [
    (["--model", "sunny"], "sunny"),
    (["--sun", "100"], "AZIMUTH,ALTITUDE"),
    (["--sun", "100,95", "--model", "clear"], "altitude"),
    (["--sun", "100,30"], "--model clear"),
    (["--radius", "-3"], "radius"),
    (["--directions", "0"], "directions"),
])
def test_bad_options_are_one_line_errors(tmp_path, dem, args, message):
    result = invoke("sky", dem, tmp_path / "x.tif", *args)
    assert result.exit_code == 2 and message in result.output, result.output
    assert "Traceback" not in result.output and not (tmp_path / "x.tif").exists()


def test_the_memory_limit_is_honoured(tmp_path):
    dem = write_dem(tmp_path / "big.tif", fractal_terrain(700, 650, seed=5), units="m")
    result = invoke("sky", dem, tmp_path / "x.tif", "--memory-limit", "16MB", "--radius",
                    "2000px")
    assert result.exit_code == 2 and "--radius" in result.output, result.output
    assert not (tmp_path / "x.tif").exists()
    ok = invoke("sky", dem, tmp_path / "y.tif", "--memory-limit", "16MB", "--radius", "100px",
                "-q")
    assert ok.exit_code == 0, ok.output


def test_existing_output_needs_overwrite(tmp_path, dem):
    out = tmp_path / "s.tif"
    assert invoke("sky", dem, out, "-q").exit_code == 0
    again = invoke("sky", dem, out, "-q")
    assert again.exit_code != 0 and "--overwrite" in again.output
    assert invoke("sky", dem, out, "-q", "--overwrite").exit_code == 0


def test_batch_sky_tiles_equal_sky_on_the_mosaic(tmp_path):
    from test_batch import TILES, assert_outputs_match, merged_run

    opts = ["--radius", "40px", "--directions", "8", "--dtype", "float32", "-q"]
    out = tmp_path / "out"
    result = invoke("batch", TILES, "--out-dir", out, "--jobs", "2", "--product", "sky",
                    "--model", "clear", "--sun", "200,30", *opts)
    assert result.exit_code == 0, result.output
    reference, transform = merged_run(sorted(TILES.glob("*.tif")), tmp_path, "--model",
                                      "clear", "--sun", "200,30", *opts, command="sky")
    assert_outputs_match(out, reference, transform, 4, suffix="_sky")
    bad = invoke("batch", TILES, "--out-dir", out, "--model", "clear")
    assert bad.exit_code == 2 and "--product sky" in bad.output


def test_relief_without_the_new_options_is_unchanged_and_sky_uniform_is_the_same(tmp_path, dem):
    base = ["--dtype", "float32", "-q", "--light", "135,20"]
    outs = {}
    for name, extra in [("plain", []), ("uniform", ["--sky", "uniform"]),
                        ("hard", ["--shadows"]), ("zero", ["--shadows", "--sun-size", "0"])]:
        out = tmp_path / f"{name}.tif"
        result = invoke("relief", dem, out, *base, *extra)
        assert result.exit_code == 0, result.output
        outs[name] = read(out)[0]
    assert np.array_equal(outs["plain"], outs["uniform"])
    assert np.array_equal(outs["hard"], outs["zero"])


def test_relief_sky_and_soft_shadows_tile_bit_for_bit(tmp_path, dem):
    opts = ["--sky", "clear", "--light", "135,15", "--shadows", "--sun-size", "4",
            "--radius", "50px", "--directions", "8", "--dtype", "float32", "-q"]
    got = []
    for i, (block, jobs) in enumerate([(None, 1), (53, 2)]):
        out = tmp_path / f"r{i}.tif"
        extra = ["--block-size", block] if block else []
        result = invoke("relief", dem, out, *opts, "-j", jobs, *extra)
        assert result.exit_code == 0, result.output
        got.append(read(out))
    assert np.array_equal(got[0][0], got[1][0])
    tags = got[0][1]["tags"]
    assert tags["OBSCURANCE_SKY_MODEL"] == "clear" and tags["OBSCURANCE_SUN_SIZE_DEG"] == "4"
    plain = tmp_path / "p.tif"
    assert invoke("relief", dem, plain, "--light", "135,15", "--shadows", "--dtype",
                  "float32", "-q").exit_code == 0
    hard = read(plain)[0]
    ok = hard != -9999.0
    assert np.mean(np.abs(got[0][0][ok] - hard[ok])) > 1e-3  # the sky and the penumbrae


@pytest.mark.parametrize("args, message", [
    (["--sun-size", "2"], "--shadows"),
    (["--sky", "clear", "--multidirectional"], "--multidirectional"),
    (["--shadows", "--sun-size", "40"], "sun-size"),
])
def test_relief_bad_sky_options(tmp_path, dem, args, message):
    result = invoke("relief", dem, tmp_path / "x.tif", *args)
    assert result.exit_code == 2 and message in result.output, result.output
