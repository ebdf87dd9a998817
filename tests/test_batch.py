"""obscurance batch: adjacent tiles in, seamless per-tile outputs out."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner
from rasterio.merge import merge
from rasterio.transform import from_origin
from rasterio.windows import Window, from_bounds

from obscurance.batch import output_paths
from obscurance.cli import main
from obscurance.errors import InputError, OutputError
from obscurance.io.mosaic import MosaicReader
from obscurance.io.reading import describe_dem
from obscurance.io.batch_inputs import expand_inputs
from obscurance.batch import build_mosaic

from conftest import REPO, free_port, read, write_dem

TILES = REPO / "sample_dems" / "synthetic_tiles"
FAST = ["--piece-size", "16px", "--dtype", "float32", "-q"]


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def batch(inputs, out_dir, *extra):
    result = invoke("batch", *inputs, "--out-dir", out_dir, *extra)
    return result


def merged_run(tiles, tmp_path: Path, *extra, command="run") -> tuple[np.ndarray, object]:
    """`obscurance run` (or ``command``) on the rasterio.merge mosaic of ``tiles``:
    (array, transform)."""
    with rasterio.open(tiles[0]) as first:
        profile = first.profile
        units = first.units
    arrays, transform = merge([str(t) for t in tiles])
    merged = tmp_path / "merged.tif"
    write_dem(merged, arrays[0], crs=profile["crs"], transform=transform,
              nodata=profile["nodata"], units=units[0] if units else None)
    out = tmp_path / "merged_obscurance.tif"
    result = invoke(command, merged, out, "--overwrite", *extra)
    assert result.exit_code == 0, result.output
    data, prof = read(out)
    return data, prof["transform"]


def assert_outputs_match(out_dir: Path, reference: np.ndarray, ref_transform, n: int,
                         suffix: str = "_obscurance") -> None:
    outputs = sorted(out_dir.glob(f"*{suffix}.tif"))
    assert len(outputs) == n
    for path in outputs:
        with rasterio.open(path) as src:
            window = from_bounds(*src.bounds, transform=ref_transform)
            window = window.round_offsets().round_lengths()
            expected = reference[int(window.row_off):int(window.row_off + window.height),
                                 int(window.col_off):int(window.col_off + window.width)]
            assert np.array_equal(src.read(1), expected), path.name


def copy_tiles(tmp_path: Path, name="in") -> Path:
    folder = tmp_path / name
    shutil.copytree(TILES, folder)
    return folder


# ------------------------------------------------------------------ equality with run
def test_synthetic_tiles_equal_run_on_mosaic_and_vrt(tmp_path):
    out = tmp_path / "out"
    vrt = tmp_path / "all.vrt"
    result = batch([TILES], out, "--vrt", vrt, "--jobs", "1", *FAST)
    assert result.exit_code == 0, result.output
    reference, transform = merged_run(sorted(TILES.glob("*.tif")), tmp_path, *FAST)
    assert_outputs_match(out, reference, transform, 4)
    with rasterio.open(vrt) as src:
        assert src.transform == transform and src.nodata == -9999.0
        assert np.array_equal(src.read(1), reference)


def test_gap_is_nodata_like_raster_edges(tmp_path):
    tiles = [TILES / "tile_r0_c0.tif", TILES / "tile_r0_c1.tif", TILES / "tile_r1_c1.tif"]
    out = tmp_path / "out"
    result = batch(tiles, out, "--jobs", "1", *FAST)
    assert result.exit_code == 0, result.output
    reference, transform = merged_run(tiles, tmp_path, *FAST)
    assert_outputs_match(out, reference, transform, 3)


def test_akl_real_tiles_equal_run_on_mosaic(tmp_path, shared_dems):
    tiles = sorted((shared_dems / "akl_tiles").glob("*.tif"))
    out = tmp_path / "out"
    result = batch([shared_dems / "akl_tiles" / "*.tif"], out, "--jobs", "2", "-q")
    assert result.exit_code == 0, result.output
    reference, transform = merged_run(tiles, tmp_path, "-q")
    assert_outputs_match(out, reference, transform, 9)


def test_srtm_subtiles_sharing_edges(tmp_path, shared_dems):
    hgt = shared_dems / "N44W072.hgt"
    folder = tmp_path / "sub"
    folder.mkdir()
    with rasterio.open(hgt) as src:
        data = src.read(1)
        profile = src.profile
        cuts = [(0, 601), (600, 1201)]  # 601-pixel subtiles sharing row / column 600
        for i, (r0, r1) in enumerate(cuts):
            for j, (c0, c1) in enumerate(cuts):
                window = Window(c0, r0, c1 - c0, r1 - r0)
                write_dem(folder / f"s{i}{j}.tif", data[r0:r1, c0:c1], crs=profile["crs"],
                          transform=src.window_transform(window), nodata=profile["nodata"])
    out = tmp_path / "out"
    result = batch([folder], out, "--jobs", "2", "--dtype", "float32", "-q")
    assert result.exit_code == 0, result.output
    whole = tmp_path / "whole.tif"
    result = invoke("run", hgt, whole, "--dtype", "float32", "-q")
    assert result.exit_code == 0, result.output
    reference, _ = read(whole)
    outs = {(i, j): read(out / f"s{i}{j}_obscurance.tif")[0] for i in (0, 1) for j in (0, 1)}
    for (i, j), got in outs.items():
        r0, c0 = cuts[i][0], cuts[j][0]
        assert np.array_equal(got, reference[r0:r0 + 601, c0:c0 + 601]), (i, j)
    assert np.array_equal(outs[0, 0][-1], outs[1, 0][0])      # shared row
    assert np.array_equal(outs[0, 0][:, -1], outs[0, 1][:, 0])  # shared column


# ------------------------------------------------------------------ grids that do not fit
def _variant(tmp_path, **change) -> list[Path]:
    folder = copy_tiles(tmp_path)
    path = folder / "tile_r0_c1.tif"
    data, profile = read(path)
    transform = change.pop("transform", profile["transform"])
    write_dem(path, data, crs=change.pop("crs", profile["crs"]), transform=transform,
              nodata=profile["nodata"], units="m")
    return sorted(folder.glob("*.tif"))


@pytest.mark.parametrize("change, fragment", [
    ({"crs": "EPSG:32632"}, "CRS differs"),
    ({"transform": from_origin(435180.0, 5161480.0, 20.0, 20.0)}, "pixel size"),
    ({"transform": from_origin(435183.0, 5161480.0, 10.0, 10.0)}, "not aligned"),
])
def test_mismatched_tiles_refused(tmp_path, change, fragment):
    tiles = _variant(tmp_path, **change)
    result = batch(tiles, tmp_path / "out", *FAST)
    assert result.exit_code == 1
    assert "Traceback" not in result.output
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("Error:") and fragment in last and "tile_r0_c1.tif" in last
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


# ------------------------------------------------------------------ failures and resume
def test_corrupt_tile_reported_others_written(tmp_path):
    folder = copy_tiles(tmp_path)
    (folder / "tile_r0_c1.tif").write_bytes(b"II*\x00garbage" * 100)
    out = tmp_path / "out"
    result = invoke("batch", folder, "--out-dir", out, "--piece-size", "16px", "-j", "1")
    assert result.exit_code == 1
    assert "Traceback" not in result.output
    assert "failed: " in result.output and "tile_r0_c1.tif" in result.output
    assert "3 written, 0 skipped, 1 failed" in result.output
    assert result.output.strip().splitlines()[-1].startswith("Error: 1 of 4 tiles failed")
    names = sorted(p.name for p in out.iterdir())
    assert names == ["tile_r0_c0_obscurance.tif", "tile_r1_c0_obscurance.tif",
                     "tile_r1_c1_obscurance.tif"]


def test_resume_skips_existing_outputs(tmp_path):
    out = tmp_path / "out"
    assert batch([TILES], out, "-j", "1", *FAST).exit_code == 0
    first = {p.name: read(p)[0] for p in out.glob("*.tif")}
    victim = out / "tile_r1_c0_obscurance.tif"
    victim.unlink()  # as if interrupted before this tile
    (out / ".tile_r1_c0_obscurance.tif.1234abcd.partial").write_bytes(b"junk")
    stats = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in out.glob("*.tif")}
    result = batch([TILES], out, "-j", "1", "--piece-size", "16px", "--dtype", "float32")
    assert result.exit_code == 0, result.output
    assert result.output.count("skipped: ") == 3 and "1 written, 3 skipped" in result.output
    for name, stat in stats.items():
        p = out / name
        assert (p.stat().st_ino, p.stat().st_mtime_ns) == stat
    assert np.array_equal(read(victim)[0], first[victim.name])
    result = batch([TILES], out, "-j", "1", "--overwrite", *FAST)
    assert result.exit_code == 0
    assert (out / "tile_r0_c0_obscurance.tif").stat().st_mtime_ns != \
        stats["tile_r0_c0_obscurance.tif"][1]


def test_name_collisions_and_escapes_refused(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    shutil.copy(TILES / "tile_r0_c0.tif", a / "x.tif")
    shutil.copy(TILES / "tile_r0_c1.tif", b / "x.tif")
    result = batch([a / "x.tif", b / "x.tif"], tmp_path / "out", *FAST)
    assert result.exit_code == 1 and "would both be written to" in result.output
    result = batch([a / "x.tif"], tmp_path / "out", "--suffix", "/../../evil", *FAST)
    assert result.exit_code == 2 and "path separator" in result.output  # a bad option value
    result = batch([a / "x.tif"], a, "--suffix", "", *FAST)
    assert result.exit_code == 1 and "is an input" in result.output
    with pytest.raises(OutputError, match="would both"):
        output_paths(["a/X.tif", "b/x.hgt"], str(tmp_path), "_o")  # case-insensitive too
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ inputs
def test_inputs_from_list_glob_and_folder(tmp_path):
    folder = copy_tiles(tmp_path)
    (folder / "notes.txt").write_text("not a raster")
    listing = tmp_path / "list.txt"
    listing.write_text("# tiles\nin/tile_r0_c0.tif\n\n" + str(folder / "tile_r0_c1.tif") + "\n")
    paths = expand_inputs([f"@{listing}", str(folder / "tile_r1_*.tif"), str(folder)])
    assert [Path(p).name for p in paths] == ["tile_r0_c0.tif", "tile_r0_c1.tif",
                                             "tile_r1_c0.tif", "tile_r1_c1.tif"]
    with pytest.raises(InputError, match="matches no file"):
        expand_inputs([str(folder / "*.hgt")])
    out = folder  # outputs beside the inputs: a rerun must not take them as inputs
    assert batch([f"@{listing}", folder], out, "-j", "1", *FAST).exit_code == 0
    result = batch([folder], out, "-j", "1", "--piece-size", "16px")
    assert result.exit_code == 0 and "4 skipped" in result.output
    assert "batch of 4 input(s)" in result.output


# ------------------------------------------------------------------ units, dtypes, nodata
def test_mixed_units_dtypes_and_nodata(tmp_path):
    plain = copy_tiles(tmp_path, "plain")
    mixed = copy_tiles(tmp_path, "mixed")
    # a void in one tile, expressed with each tile's own nodata value
    data, profile = read(plain / "tile_r1_c0.tif")
    data[100:140, 250:301] = -9999.0
    write_dem(plain / "tile_r1_c0.tif", data, crs=profile["crs"],
              transform=profile["transform"], nodata=-9999.0, units="m")
    void = data.astype(np.float64)
    void[data == -9999.0] = -1e30
    write_dem(mixed / "tile_r1_c0.tif", void, crs=profile["crs"],
              transform=profile["transform"], nodata=-1e30, units="m")
    # one tile in feet; the metres tile holds exactly what the batch converts it to
    data, profile = read(plain / "tile_r0_c1.tif")
    feet = (data / 0.3048).astype(np.float32)
    write_dem(mixed / "tile_r0_c1.tif", feet, crs=profile["crs"],
              transform=profile["transform"], nodata=-9999.0, units="ft")
    metres = (feet.astype(np.float64) * 0.3048).astype(np.float32)
    write_dem(plain / "tile_r0_c1.tif", metres, crs=profile["crs"],
              transform=profile["transform"], nodata=-9999.0, units="m")
    result = batch([mixed], tmp_path / "o_mixed", "-j", "1", "--piece-size", "16px",
                   "--dtype", "float32")
    assert result.exit_code == 0, result.output
    assert "vertical unit: m (tiles in ft, m: converted to m)" in result.output
    assert batch([plain], tmp_path / "o_plain", "-j", "1", *FAST).exit_code == 0
    for name in ("tile_r0_c0", "tile_r0_c1", "tile_r1_c0", "tile_r1_c1"):
        a = read(tmp_path / "o_mixed" / f"{name}_obscurance.tif")[0]
        b = read(tmp_path / "o_plain" / f"{name}_obscurance.tif")[0]
        assert np.array_equal(a, b), name
    assert (read(tmp_path / "o_plain" / "tile_r1_c0_obscurance.tif")[0] == -9999.0).sum() \
        == 40 * 51


def test_mosaic_reader_first_valid_value_wins(tmp_path):
    base = np.arange(20, dtype=np.float32).reshape(4, 5)
    t = from_origin(1000.0, 2000.0, 10.0, 10.0)
    a = base.copy()
    a[0, 4] = -9999.0
    write_dem(tmp_path / "a.tif", a, transform=t, nodata=-9999.0)
    b = np.full((4, 3), 99, dtype=np.int16)  # overlaps a's last column
    write_dem(tmp_path / "b.tif", b, transform=from_origin(1040.0, 2000.0, 10.0, 10.0),
              nodata=-1)
    tiles = [describe_dem(str(tmp_path / n)) for n in ("a.tif", "b.tif")]
    mosaic, unit, _ = build_mosaic(tiles)
    assert (mosaic.info.width, mosaic.info.height) == (7, 4) and mosaic.offsets[1] == (0, 4)
    with MosaicReader(mosaic) as reader:
        dem, valid = reader.read(Window(-1, -1, 9, 6))
    assert not valid[0].any() and not valid[:, 0].any()
    assert np.array_equal(dem[1:5, 1:5], base[:, :4])
    assert dem[2, 5] == base[1, 4] and dem[1, 5] == 99  # a's value, or b's where a is void
    assert (dem[1:5, 6:8] == 99).all()


# ------------------------------------------------------------------ parallel and dask
def cut_small_tiles(source: Path, folder: Path, size: int) -> Path:
    """``source`` cut into tiles of ``size`` px (a plain mosaic: read through VRTs)."""
    folder.mkdir()
    with rasterio.open(source) as src:
        profile, data = src.profile, src.read(1)
        for r in range(0, src.height, size):
            for c in range(0, src.width, size):
                part = data[r:r + size, c:c + size]
                window = Window(c, r, part.shape[1], part.shape[0])
                with rasterio.open(folder / f"s_{r:03d}_{c:03d}.tif", "w", **dict(
                        profile, width=part.shape[1], height=part.shape[0], tiled=False,
                        transform=src.window_transform(window))) as dst:
                    dst.write(part, 1)
    return folder


def test_jobs_and_local_dask_cluster_identical(tmp_path, dask_scheduler):
    args = ["--block-size", "128", *FAST]
    small = cut_small_tiles(TILES / "tile_r0_c0.tif", tmp_path / "small", 40)
    assert batch([TILES], tmp_path / "j1", "-j", "1", *args).exit_code == 0
    assert batch([TILES], tmp_path / "j2", "-j", "2", *args).exit_code == 0
    assert batch([small], tmp_path / "s1", "-j", "1", *args).exit_code == 0
    result = batch([TILES], tmp_path / "dask", "--scheduler", dask_scheduler, *args)
    assert result.exit_code == 0, result.output
    result = batch([small], tmp_path / "sdask", "--scheduler", dask_scheduler, *args)
    assert result.exit_code == 0, result.output
    for path in sorted((tmp_path / "j1").glob("*.tif")):
        reference = read(path)[0]
        assert np.array_equal(read(tmp_path / "j2" / path.name)[0], reference), path.name
        assert np.array_equal(read(tmp_path / "dask" / path.name)[0], reference), path.name
    small_outputs = sorted((tmp_path / "s1").glob("*.tif"))
    assert len(small_outputs) == 56
    for path in small_outputs:
        assert np.array_equal(read(tmp_path / "sdask" / path.name)[0], read(path)[0]), path.name


def test_unreachable_scheduler_is_a_clean_error(tmp_path):
    pytest.importorskip("distributed")
    import dask

    port = free_port()
    start = time.perf_counter()
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        result = batch([TILES], tmp_path / "o", "--scheduler", f"tcp://127.0.0.1:{port}",
                       *FAST)
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert "cannot connect to the dask scheduler" in result.output
    assert time.perf_counter() - start < 15


def test_few_outputs_open_at_once(tmp_path, monkeypatch):
    from obscurance import MethodOptions, WriteOptions
    from obscurance.batch import BatchOptions, plan_batch, run_batch
    import obscurance.engine.tilewriters as tilewriters

    monkeypatch.setattr(tilewriters, "MAX_OPEN_OUTPUTS", 2)  # tiles straddle windows of 64

    plan, _ = plan_batch([str(TILES)], MethodOptions(piece_size="16px"),
                         WriteOptions(jobs=2, block_size=64), BatchOptions(str(tmp_path / "o")))
    seen = []
    summary = run_batch(plan, lambda done, total: seen.append((done, total)))
    assert summary.counts == {"written": 4} and seen[-1] == (summary.windows,) * 2
    assert summary.windows > 40 and 1 <= summary.max_open_outputs <= 2


def test_mosaic_reader_evicts_tiles_in_any_order(tmp_path):
    tiles = [describe_dem(str(p)) for p in sorted(TILES.glob("*.tif"))]
    mosaic, _, _ = build_mosaic(tiles)
    full = Window(0, 0, mosaic.info.width, mosaic.info.height)
    with MosaicReader(mosaic) as reader:
        reference = reader.read(full)[0]
    with MosaicReader(mosaic, max_open=1) as reader:  # every read evicts the oldest tile
        for _ in range(2):
            assert np.array_equal(reader.read(full)[0], reference)


# ------------------------------------------------------------------ --product relief
RELIEF_FAST = ["--product", "relief", *FAST]


@pytest.mark.parametrize("lighting", [
    ["--shadows", "--shadow-length", "1.2km", "--light", "290,25"],
    ["--shadows", "--light", "120,15", "--light", "315,45,0.5"],  # default shadow length
    ["--multidirectional", "--ambient", "0.6"],
], ids=["shadow-length", "default-shadow-length", "multidirectional"])
def test_relief_batch_equals_relief_on_mosaic(tmp_path, lighting):
    out = tmp_path / "out"
    result = batch([TILES], out, "--jobs", "1", "--block-size", "96", *RELIEF_FAST, *lighting)
    assert result.exit_code == 0, result.output
    assert not list(out.glob("*_obscurance.tif"))
    reference, transform = merged_run(sorted(TILES.glob("*.tif")), tmp_path, *FAST, *lighting,
                                      command="relief")
    assert_outputs_match(out, reference, transform, 4, suffix="_relief")
    lengths = set()
    for path in out.glob("*_relief.tif"):
        tags = read(path)[1]
        assert tags["descriptions"][0] == "relief"
        assert tags["tags"]["OBSCURANCE_PRODUCT"] == "relief"
        lengths.add(tags["tags"]["OBSCURANCE_SHADOW_LENGTH_M"])
    merged_tags = read(tmp_path / "merged_obscurance.tif")[1]["tags"]
    assert lengths == {merged_tags["OBSCURANCE_SHADOW_LENGTH_M"]}
    if "--shadows" in lighting:
        # shadows reach across tile edges: the halo is longer than a window
        assert float(lengths.pop()) > 96 * 10


def test_relief_batch_jobs_identical(tmp_path):
    args = ["--block-size", "80", *RELIEF_FAST, "--shadows", "--light", "250,20"]
    assert batch([TILES], tmp_path / "j1", "-j", "1", *args).exit_code == 0
    result = batch([TILES], tmp_path / "j2", "-j", "2", *args)
    assert result.exit_code == 0, result.output
    outputs = sorted((tmp_path / "j1").glob("*_relief.tif"))
    assert len(outputs) == 4
    for path in outputs:
        assert np.array_equal(read(tmp_path / "j2" / path.name)[0], read(path)[0]), path.name


def test_mosaic_elevation_range_is_the_merged_range(tmp_path):
    from obscurance.io.mosaic import elevation_range

    tiles = [describe_dem(str(p)) for p in sorted(TILES.glob("*.tif"))]
    mosaic, _, _ = build_mosaic(tiles)
    values = [read(t.path)[0] for t in tiles]
    valid = np.concatenate([v[v != -9999.0] for v in values]).astype(np.float64)
    assert elevation_range(mosaic) == valid.max() - valid.min()
    assert elevation_range(mosaic) >= max(elevation_range(t) for t in tiles)


def test_lighting_options_need_product_relief(tmp_path):
    result = batch([TILES], tmp_path / "o", "--shadows", *FAST)
    assert result.exit_code == 2 and "--product relief" in result.output
    result = batch([TILES], tmp_path / "o", "--preview", tmp_path / "p.png", *FAST)
    assert result.exit_code == 2  # no --preview in batch
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("product", ["obscurance", "relief"])
def test_batch_cog_outputs_are_valid_with_qml(tmp_path, product):
    cogeo = pytest.importorskip("rio_cogeo.cogeo")
    out = tmp_path / "out"
    result = batch([TILES], out, "--product", product, "--cog", "--qml", "-j", "1",
                   "--piece-size", "16px", "-q")
    assert result.exit_code == 0, result.output
    suffix = "_relief" if product == "relief" else "_obscurance"
    outputs = sorted(out.glob(f"*{suffix}.tif"))
    assert len(outputs) == 4
    for path in outputs:
        valid, errors, _ = cogeo.cog_validate(str(path))
        assert valid, (path.name, errors)
        with rasterio.open(path) as dst:
            assert dst.descriptions[0] == product
            assert "STATISTICS_MEAN" in dst.tags(1)
            assert dst.tags()["OBSCURANCE_MOSAIC_TILES"] == "4"
        qml = path.with_suffix(".qml")
        assert qml.exists() and "singlebandgray" in qml.read_text()
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []
    # resuming skips the outputs and leaves their styles alone; --qml without --overwrite
    # refuses nothing that is skipped
    result = batch([TILES], out, "--product", product, "--cog", "--qml", "-j", "1",
                   "--piece-size", "16px")
    assert result.exit_code == 0, result.output
    assert "4 skipped" in result.output


def test_batch_overviews_per_output(tmp_path):
    out = tmp_path / "out"
    result = batch([TILES], out, "--overviews", "-j", "1", "--piece-size", "16px", "-q")
    assert result.exit_code == 0, result.output
    for path in sorted(out.glob("*_obscurance.tif")):
        with rasterio.open(path) as dst:
            assert dst.overviews(1) == [2], path.name
