"""The QGIS plugin in real QGIS: Debian's python3-qgis, run by the system Python (QGIS's Python
is not ours), headless. Each QGIS script starts QGIS once and runs many checks; this module
judges what it recorded. Skips only when /usr/bin/python3 cannot import qgis.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import zipfile
from configparser import ConfigParser
from pathlib import Path

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner

from obscurance.cli import main

from conftest import REPO, fractal_terrain, write_dem

QGIS_PYTHON = os.environ.get("OBSCURANCE_QGIS_PYTHON", "/usr/bin/python3")
SCRIPTS = Path(__file__).parent / "qgis_scripts"
JACKSBORO = REPO / "sample_dems" / "jacksboro.tif"
TILES = REPO / "sample_dems" / "synthetic_tiles"


def _qgis_environment(home: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    # the commands QGIS runs load the kernels this process compiled (the throw-away home
    # below would otherwise give them an empty cache: every run would compile again)
    from obscurance.kernel_cache import CACHE_ENV, cache_location

    folder = cache_location().folder
    if folder is not None and CACHE_ENV not in env:
        env[CACHE_ENV] = str(folder.parent.parent)  # <root>/numba/<key>
    # QGIS's settings (the provider's executable) go to a throw-away home
    env.update(QT_QPA_PLATFORM="offscreen", HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"),
               XDG_DATA_HOME=str(home / ".local" / "share"), XDG_RUNTIME_DIR=str(home / "run"))
    (home / "run").mkdir(parents=True, exist_ok=True, mode=0o700)
    return env


def _qgis_available() -> bool:
    try:
        return subprocess.run([QGIS_PYTHON, "-c", "import qgis.core"], capture_output=True,
                              timeout=60, env=dict(os.environ, QT_QPA_PLATFORM="offscreen")
                              ).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


pytestmark = pytest.mark.skipif(not _qgis_available(),
                                reason=f"{QGIS_PYTHON} cannot import qgis (apt-get install "
                                       "python3-qgis)")


def run_qgis_script(script: str, spec: dict, work: Path) -> dict:
    """Run ``qgis_scripts/<script>`` with QGIS's Python on ``spec``; what it recorded."""
    spec_path, result_path = work / f"{script}.spec.json", work / f"{script}.result.json"
    spec_path.write_text(json.dumps(spec))
    done = subprocess.run([QGIS_PYTHON, str(SCRIPTS / script), str(spec_path), str(result_path)],
                          capture_output=True, text=True, timeout=600,
                          env=_qgis_environment(work / "home"))
    assert result_path.exists(), done.stdout + done.stderr
    result = json.loads(result_path.read_text())
    assert result.get("finished"), result.get("traceback") or done.stderr
    return result


def cli(*args) -> CliRunner:
    return CliRunner().invoke(main, [str(a) for a in args])


def click_option(command: str, flag: str):
    """The click option ``flag`` of ``obscurance command`` (the reference for defaults)."""
    return next(p for p in main.commands[command].params if flag in p.opts)


def enum_index(command: str, flag: str, value: str) -> int:
    """The index of ``value`` in the plugin's enum for ``flag``: the CLI's choices, after a
    "default" entry when the option has no default."""
    param = click_option(command, flag)
    choices = list(param.type.choices)
    return choices.index(value) + (1 if param.default in (None, ()) or
                                   not isinstance(param.default, str) else 0)


def other_choice(command: str, flag: str, preferred: str) -> str:
    """``preferred``, or another choice if ``preferred`` is the CLI's default."""
    param = click_option(command, flag)
    if param.default != preferred:
        return preferred
    return next(c for c in param.type.choices if c != preferred)


def assert_same_raster(a: Path, b: Path) -> None:
    """Pixel for pixel, with the same grid, CRS, nodata, data type and band tags."""
    with rasterio.open(a) as x, rasterio.open(b) as y:
        assert (x.width, x.height, x.count, x.dtypes) == (y.width, y.height, y.count, y.dtypes)
        assert x.crs == y.crs and x.transform == y.transform and x.nodata == y.nodata
        # the statistics' last digit depends on the order windows finish in with --jobs 2
        tags_x, tags_y = x.tags(1), y.tags(1)
        assert tags_x.keys() == tags_y.keys()
        for key, value in tags_x.items():
            if key.startswith("STATISTICS_"):
                assert float(value) == pytest.approx(float(tags_y[key]), rel=1e-9), key
            else:
                assert value == tags_y[key], key
        np.testing.assert_array_equal(x.read(1), y.read(1))


@pytest.fixture(scope="module")
def provider_run(tmp_path_factory):
    """The plugin written by ``obscurance qgis-plugin``, installed from its zip and run in
    QGIS; the CLI's outputs for the same parameters beside."""
    work = tmp_path_factory.mktemp("qgis")
    # copies: QGIS writes .aux.xml statistics beside the layers it opens
    jacksboro = Path(shutil.copy(JACKSBORO, work / JACKSBORO.name))
    (work / "tiles").mkdir()
    tiles = sorted(str(shutil.copy(p, work / "tiles" / p.name)) for p in TILES.glob("*.tif"))
    written = cli("qgis-plugin", work / "folder", "--zip", work / "obscurance_qgis.zip")
    assert written.exit_code == 0, written.output
    big = write_dem(work / "big.tif", fractal_terrain(1000, 1000, seed=2), nodata=-9999.0,
                    units="m")
    (work / "cancel").mkdir()
    fake = work / "fake-obscurance"
    fake.write_text("#!/bin/sh\necho 'Error: the fake obscurance ran'\nexit 1\n")
    fake.chmod(0o755)
    out = work / "out"
    out.mkdir()
    method = other_choice("run", "--method", "horizon")
    runs = {
        "obscurance_default": ("obscurance:obscurance", {}, ["run"]),
        "obscurance_options": ("obscurance:obscurance", {
            "METHOD": enum_index("run", "--method", method), "PIECE_SIZE": "2000m",
            "DECAY": "0.02/m", "DIRECTIONS": 8, "RADIUS": "20px",
            "Z_UNIT": enum_index("run", "--z-unit", "ft"),
            "DTYPE": enum_index("run", "--dtype", other_choice("run", "--dtype", "float32")),
            "JOBS": 2, "BLOCK_SIZE": 160, "Z_FACTOR": 2.0},
            ["run", "--method", method, "--piece-size", "2000m", "--decay", "0.02/m", "--directions", "8", "--radius", "20px", "--z-unit", "ft", "--z-factor", "2.0",
             "--dtype", other_choice("run", "--dtype", "float32"), "--jobs", "2",
             "--block-size", "160"]),
        "relief_default": ("obscurance:relief", {}, ["relief"]),
        "relief_options": ("obscurance:relief", {
            "METHOD": enum_index("relief", "--method", "spline"),
            "PIECE_SIZE": "1500m", "OFFSET": "-1m", "DECAY": "0.02/m",
            "LIGHTS": "300,40; 45, 30, 0.5", "AMBIENT": 0.3,
            "DIFFUSE": 0.8, "SHADOWS": True, "SHADOW_LENGTH": "3km",
            "DTYPE": enum_index("relief", "--dtype", other_choice("relief", "--dtype",
                                                                  "float32"))},
            ["relief", "--method", "spline",
             "--piece-size", "1500m", "--offset", "-1m", "--decay", "0.02/m",
             "--light", "300,40", "--light", "45,30,0.5",
             "--ambient", "0.3", "--diffuse", "0.8", "--shadows", "--shadow-length", "3km",
             "--dtype", other_choice("relief", "--dtype", "float32")]),
        "sky_options": ("obscurance:sky", {
            "MODEL": enum_index("sky", "--model", "clear"), "SUN": "120,30",
            "DIRECTIONS": 8, "RADIUS": "20px",
            "DTYPE": enum_index("sky", "--dtype", "float32")},
            ["sky", "--model", "clear", "--sun", "120,30", "--directions", "8",
             "--radius", "20px", "--dtype", "float32"]),
        "relief_sky": ("obscurance:relief", {
            "SKY": enum_index("relief", "--sky", "overcast"), "SHADOWS": True,
            "SUN_SIZE": 3.0},
            ["relief", "--shadows", "--sun-size", "3.0", "--sky", "overcast"]),
        "bad_piece_size": ("obscurance:obscurance", {"PIECE_SIZE": "12 parsecs"},
                           ["run", "--piece-size", "12 parsecs"]),
        "bad_light": ("obscurance:relief", {"LIGHTS": "315,95"}, ["relief", "--light", "315,95"]),
        "ignored_radius": ("obscurance:obscurance", {"RADIUS": "20px"},
                           ["run", "--radius", "20px"]),
    }
    spec_runs, reference = {}, {}
    for name, (algorithm, parameters, args) in runs.items():
        spec_runs[name] = {"algorithm": algorithm,
                           "parameters": {"INPUT": str(jacksboro), **parameters,
                                          "OUTPUT": str(out / f"{name}.tif")}}
        ref = work / f"cli_{name}.tif"
        reference[name] = (ref, cli(args[0], jacksboro, ref, *args[1:]))
    spec_runs["batch"] = {"algorithm": "obscurance:batch",
                          "parameters": {"INPUTS": tiles, "VRT": True, "PIECE_SIZE": "24px",
                                         "PRODUCT": enum_index("batch", "--product", "relief"),
                                         "SHADOWS": True, "OUTPUT": str(work / "batch")}}
    batch_ref = cli("batch", *tiles, "--out-dir", work / "cli_batch", "--product", "relief",
                    "--piece-size", "24px", "--shadows", "-q")
    assert batch_ref.exit_code == 0, batch_ref.output
    spec_runs["cancelled"] = {
        "algorithm": "obscurance:obscurance", "cancel": True, "watch": str(work / "cancel"),
        "parameters": {"INPUT": str(big), "METHOD": enum_index("run", "--method", "horizon"),
                       "RADIUS": "40px", "DIRECTIONS": 16, "JOBS": 1, "BLOCK_SIZE": 64,
                       "OUTPUT": str(work / "cancel" / "cancelled.tif")}}
    spec = {
        "zip": str(work / "obscurance_qgis.zip"), "plugins_dir": str(work / "profile_plugins"),
        "runs": spec_runs,
        "load": {
            "obscurance": {"algorithm": "obscurance:obscurance",
                           "parameters": {"INPUT": str(jacksboro),
                                          "OUTPUT": str(work / "loaded.tif")}},
            "temporary": {"algorithm": "obscurance:relief",
                          "parameters": {"INPUT": str(jacksboro), "SHADOWS": True,
                                         "OUTPUT": "TEMPORARY_OUTPUT"}},
            "batch": {"algorithm": "obscurance:batch",
                      "parameters": {"INPUTS": tiles, "VRT": True,
                                     "OUTPUT": str(work / "loaded_batch")}}},
        "model": {"parameters": {"DEM": str(jacksboro),
                                 "relief:shaded": str(work / "model_relief.tif")}},
        "fake_executable": str(fake),
        "setting_run": {"algorithm": "obscurance:obscurance",
                        "parameters": {"INPUT": str(jacksboro), "OUTPUT": str(out / "s.tif")}},
    }
    model_ref = cli("relief", jacksboro, work / "cli_model_relief.tif", "--shadows", "-q")
    assert model_ref.exit_code == 0, model_ref.output
    result = run_qgis_script("provider_checks.py", spec, work)
    return {"result": result, "work": work, "out": out, "reference": reference}


def test_zip_is_what_the_plugin_installer_expects(provider_run):
    work = provider_run["work"]
    with zipfile.ZipFile(work / "obscurance_qgis.zip") as archive:
        names = archive.namelist()
        metadata = ConfigParser()
        metadata.read_string(archive.read("obscurance_qgis/metadata.txt").decode())
        recorded = json.loads(archive.read("obscurance_qgis/obscurance.json"))
    assert all(name.startswith("obscurance_qgis/") for name in names)
    for required in ("__init__.py", "metadata.txt", "provider.py", "icon.png"):
        assert f"obscurance_qgis/{required}" in names
    general = metadata["general"]
    for field in ("name", "qgisMinimumVersion", "description", "version", "author", "about"):
        assert general.get(field, "").strip(), field
    for field in ("repository", "tracker", "homepage"):  # a real address, or none
        assert "pypi.org" not in general.get(field, ""), field
    from obscurance import __version__

    assert general["version"] == __version__ and recorded["version"] == __version__
    assert general["hasProcessingProvider"] == "yes"
    # the folder form has the same files
    folder = work / "folder" / "obscurance_qgis"
    assert sorted(p.name for p in folder.iterdir()) == sorted(n.split("/", 1)[1]
                                                              for n in names if n[-1] != "/")
    result = provider_run["result"]
    installer = result["installer"]
    assert installer["error"] == "", installer
    assert installer["name"] == "Obscurance" and installer["version_installed"] == __version__
    assert installer["author_email"] == general.get("email", "")
    assert result["icon_is_valid"]


def test_plugin_starts_and_registers_the_provider(provider_run):
    result = provider_run["result"]
    assert result["available"] and result["started"]
    assert result["has_processing_provider"] == "yes"
    assert result["provider"] == {"name": "Obscurance", "algorithms": [
        "obscurance:batch", "obscurance:obscurance", "obscurance:relief", "obscurance:sky"]}
    assert result["unloaded"] and result["registered_headless"]


@pytest.mark.parametrize("algorithm, command", [("obscurance:obscurance", "run"),
                                                ("obscurance:relief", "relief"),
                                                ("obscurance:sky", "sky"),
                                                ("obscurance:batch", "batch")])
def test_parameters_have_the_cli_defaults(provider_run, algorithm, command):
    described = provider_run["result"]["parameters"][algorithm]
    params = described["params"]
    assert ("Illumination model for landscapes" in described["help"]
            or "sky light" in described["help"])
    expected = {"obscurance:obscurance": {"INPUT", "OUTPUT", "METHOD", "PIECE_SIZE", "OFFSET",
                                          "DECAY", "DIRECTIONS", "RADIUS", "Z_UNIT", "DTYPE",
                                          "JOBS"},
                "obscurance:relief": {"LIGHTS", "MULTIDIRECTIONAL", "AMBIENT", "DIFFUSE",
                                      "SHADOWS", "SHADOW_LENGTH", "SUN_SIZE", "SKY"},
                "obscurance:sky": {"INPUT", "OUTPUT", "MODEL", "SUN", "DIRECTIONS", "RADIUS",
                                   "DTYPE"},
                "obscurance:batch": {"INPUTS", "OUTPUT", "VRT", "PRODUCT"}}[algorithm]
    assert expected <= set(params)
    flags = {"METHOD": "--method", "DTYPE": "--dtype", "Z_UNIT": "--z-unit",
             "PRODUCT": "--product", "PIECE_SIZE": "--piece-size", "DECAY": "--decay",
             "OFFSET": "--offset", "DIRECTIONS": "--directions", "JOBS": "--jobs",
             "AMBIENT": "--ambient", "SHADOWS": "--shadows", "MODEL": "--model",
             "SKY": "--sky", "SUN_SIZE": "--sun-size"}
    for name, flag in flags.items():
        if name not in params:
            continue
        option = click_option(command, flag)
        param = params[name]
        assert param["help"] == option.help
        if param["type"] == "enum":
            default = option.default if isinstance(option.default, str) else None
            shown = param["options"][param["default"]]
            if default is None:  # a "default: ..." entry that passes no option
                assert param["default"] == 0 and shown.startswith("default")
            else:
                assert shown == default
            assert [c for c in param["options"] if not c.startswith("default")] == \
                list(option.type.choices)
        elif param["type"] == "boolean":
            assert param["default"] is False and option.is_flag
        else:  # resolved by the CLI from the DEM: unset in QGIS, so no option is passed
            assert param["default"] is None and param["optional"]


@pytest.mark.parametrize("name", ["obscurance_default", "obscurance_options", "relief_default",
                                  "relief_options", "sky_options", "relief_sky"])
def test_outputs_are_the_cli_outputs(provider_run, name):
    run = provider_run["result"]["runs"][name]
    assert run["ok"], run
    reference, done = provider_run["reference"][name]
    assert done.exit_code == 0, done.output
    output = provider_run["out"] / f"{name}.tif"
    assert run["results"]["OUTPUT"] == str(output)
    assert_same_raster(output, reference)
    assert output.with_suffix(".qml").exists()
    # progress reached the feedback window by window, the CLI's report reached the log
    assert run["progress"] and run["progress"][-1] == 100.0
    assert run["progress"] == sorted(run["progress"])
    assert any(line.startswith("obscurance ") for line in run["console"])
    assert len(run["commands"]) == 1 and "--progress-format lines" in run["commands"][0]


def test_non_default_parameters_reach_the_cli(provider_run):
    command = provider_run["result"]["runs"]["obscurance_options"]["commands"][0]
    for fragment in ("--piece-size 2000m", "--decay 0.02/m", "--directions 8",
                     "--radius 20px", "--z-unit ft", "--jobs 2", "--block-size 160"):
        assert fragment in command
    relief = provider_run["result"]["runs"]["relief_options"]["commands"][0]
    for fragment in ("--offset -1m", "--light 300,40 --light 45,30,0.5", "--ambient 0.3",
                     "--diffuse 0.8", "--shadows", "--shadow-length 3km"):
        assert fragment in relief
    many = provider_run["result"]["runs"]["obscurance_options"]["progress"]
    assert len(many) >= 6  # 403 x 344 px in 160 px windows: 9 windows
    default = provider_run["result"]["runs"]["obscurance_default"]["commands"][0]
    assert default.split()[2:] == [str(provider_run["work"] / JACKSBORO.name), str(provider_run["out"] /
                                                       "obscurance_default.tif"),
                                   "--qml", "--overwrite", "--progress-format", "lines"]


def test_a_model_runs_the_algorithm(provider_run):
    run = provider_run["result"]["model"]
    assert run["ok"], run
    work = provider_run["work"]
    assert_same_raster(work / "model_relief.tif", work / "cli_model_relief.tif")


def test_batch_outputs_are_the_cli_outputs(provider_run):
    run = provider_run["result"]["runs"]["batch"]
    assert run["ok"], run
    work = provider_run["work"]
    outputs = sorted(p.name for p in (work / "cli_batch").glob("*.tif"))
    assert len(outputs) == 4
    for name in outputs:
        assert_same_raster(work / "batch" / name, work / "cli_batch" / name)
    assert run["results"]["VRT_LAYER"] == str(work / "batch" / "mosaic.vrt")
    with rasterio.open(work / "batch" / "mosaic.vrt") as vrt:
        assert (vrt.width, vrt.height) == (558, 482)


@pytest.mark.parametrize("name", ["bad_piece_size", "bad_light"])
def test_a_cli_error_is_a_processing_error_with_its_message(provider_run, name):
    run = provider_run["result"]["runs"][name]
    _, done = provider_run["reference"][name]
    assert done.exit_code != 0
    message = done.output.strip().splitlines()[-1]
    assert message.startswith("Error: ")
    assert not run["ok"] and run["error_type"] == "QgsProcessingException"
    assert run["error"] == message[len("Error: "):]
    assert not (provider_run["out"] / f"{name}.tif").exists()


def test_a_parameter_the_method_ignores_is_refused_by_name(provider_run):
    run = provider_run["result"]["runs"]["ignored_radius"]
    _, done = provider_run["reference"]["ignored_radius"]
    assert done.exit_code == 2 and "--radius is used by --method horizon only" in done.output
    assert not run["ok"] and run["error_type"] == "QgsProcessingException"
    assert "(RADIUS) is used by method horizon only" in run["error"], run["error"]
    assert not (provider_run["out"] / "ignored_radius.tif").exists()


def test_cancel_stops_the_run_and_leaves_nothing(provider_run):
    run = provider_run["result"]["runs"]["cancelled"]
    assert not run["ok"] and "cancelled" in run["error"]
    assert run["progress"] and run["progress"][-1] < 100.0
    assert run["stop_seconds"] < 5.0
    assert run["processes_left"] == []
    assert list((provider_run["work"] / "cancel").iterdir()) == []


def test_toolbox_loads_the_output_with_its_style(provider_run):
    loaded = provider_run["result"]["loaded"]["obscurance"]
    assert loaded["errors"] == []
    (layer,) = loaded["layers"]
    work = provider_run["work"]
    assert layer["source"] == str(work / "loaded.tif") and layer["name"] == "Obscurance"
    assert layer["renderer"] == "singlebandgray" and layer["multiply"]
    with rasterio.open(work / "loaded.tif") as out:
        stats = out.tags(1)
    assert layer["minimum"] == float(stats["OBSCURANCE_DISPLAY_MIN"])
    assert layer["maximum"] == float(stats["OBSCURANCE_DISPLAY_MAX"])
    temporary = provider_run["result"]["loaded"]["temporary"]
    (layer,) = temporary["layers"]
    assert temporary["errors"] == [] and layer["name"] == "Relief shading"
    assert layer["source"] == temporary["results"]["OUTPUT"] and layer["source"].endswith(".tif")
    assert layer["renderer"] == "singlebandgray" and layer["multiply"]
    (mosaic,) = provider_run["result"]["loaded"]["batch"]["layers"]
    assert mosaic["source"] == str(work / "loaded_batch" / "mosaic.vrt")
    assert mosaic["renderer"] == "singlebandgray" and mosaic["multiply"]
    # one display range for the whole batch: every tile's style holds it, the mosaic shows it
    ranges = set()
    for style in (work / "loaded_batch").glob("*.qml"):
        text = style.read_text()
        ranges.add((float(text.split("<minValue>")[1].split("<")[0]),
                    float(text.split("<maxValue>")[1].split("<")[0])))
    assert len(ranges) == 1 and (mosaic["minimum"], mosaic["maximum"]) == ranges.pop()


def test_the_provider_setting_chooses_the_executable(provider_run):
    result = provider_run["result"]
    recorded = json.loads((provider_run["work"] / "folder" / "obscurance_qgis" /
                           "obscurance.json").read_text())["executable"]
    assert recorded and Path(recorded).name.startswith("obscurance")
    assert result["setting_default"] == recorded
    fake = result["setting_run"]
    assert not fake["ok"] and fake["error"] == "the fake obscurance ran"
    # a setting that points nowhere falls back to the recorded executable
    assert result["missing_setting_run"]["ok"], result["missing_setting_run"]


def test_qgis_loads_and_renders_the_outputs(tmp_path, dem_path):
    """QGIS opens what we write as we wrote it: CRS, extent, nodata, statistics, overviews,
    the .qml style; and renders it as the style says (grey, min/max stretch, voids clear)."""
    outputs = {"relief_cog": ("relief", "--cog"), "float32": ("run", "--dtype", "float32")}
    layers = {}
    for name, (command, *extra) in outputs.items():
        path = tmp_path / f"{name}.tif"
        done = cli(command, dem_path, path, *extra, "--qml", "-j", "1", "-q")
        assert done.exit_code == 0, done.output
        layers[name] = {"path": str(path), "qml": str(path.with_suffix(".qml")),
                        "png": str(tmp_path / f"{name}_rendered.png")}
    result = run_qgis_script("layer_checks.py", {"layers": layers}, tmp_path)
    for name, spec in layers.items():
        seen = result["layers"][name]
        assert seen["valid"], name
        with rasterio.open(spec["path"]) as out:
            data = out.read(1)
            valid = data != out.nodata
            tags = out.tags(1)
            assert seen["crs_authid"] == out.crs.to_string() == "EPSG:32633"
            b = out.bounds
            assert seen["extent"] == pytest.approx([b.left, b.bottom, b.right, b.top])
            assert seen["size"] == [out.width, out.height] and seen["bands"] == 1
            assert seen["has_nodata"] and seen["nodata"] == out.nodata
            assert seen["overviews"] == bool(out.overviews(1))
        stats = seen["statistics"]
        assert stats["count"] == valid.sum()
        # the band statistics (written with 10 digits) are the data's
        assert stats["minimum"] == data[valid].min()
        assert stats["maximum"] == data[valid].max()
        assert stats["minimum"] == pytest.approx(float(tags["STATISTICS_MINIMUM"]), rel=1e-9)
        assert stats["maximum"] == pytest.approx(float(tags["STATISTICS_MAXIMUM"]), rel=1e-9)
        assert stats["mean"] == pytest.approx(float(tags["STATISTICS_MEAN"]), rel=1e-6)
        assert seen["style_loaded"], seen["style_message"]
        assert seen["renderer"] == "singlebandgray" and seen["multiply"]
        low, high = seen["stretch"]
        # the style stretches to the display range: the 2-98 % cut of the data
        assert (low, high) == pytest.approx((float(tags["OBSCURANCE_DISPLAY_MIN"]),
                                             float(tags["OBSCURANCE_DISPLAY_MAX"])), rel=1e-9)
        cut = np.percentile(data[valid], [2, 98])
        assert low == pytest.approx(cut[0], abs=0.002 if out.dtypes[0] == "float32" else 1)
        assert high == pytest.approx(cut[1], abs=0.002 if out.dtypes[0] == "float32" else 1)
        # the rendering: grey = the min/max stretch of the value, voids show the background
        assert seen["rendered"] and seen["rendered_size"] == seen["size"]
        with rasterio.open(spec["png"]) as png:
            rgb = png.read([1, 2, 3]).astype(int)
        assert (rgb[0] == rgb[1]).all() and (rgb[1] == rgb[2]).all()
        expected = np.clip((data.astype(float) - low) / (high - low) * 255.0, 0, 255)
        assert np.abs(rgb[0][valid] - expected[valid]).max() <= 1.0
        assert (rgb[0][~valid] == 255).all() and (~valid).sum() > 100
