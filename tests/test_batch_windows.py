"""batch plans its windows over the mosaic: each part computed once, cut into tiles by the
writer; outputs equal ``run`` on the merged mosaic for any tiling."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner
from rasterio.transform import from_origin
from rasterio.windows import Window

from obscurance import MethodOptions, WriteOptions
from obscurance.batch import BatchOptions, plan_batch, run_batch
from obscurance.engine.batchwindows import cuts
from obscurance.cli import main
from obscurance.io.mosaic import TileIndex

from conftest import fractal_terrain, read, write_dem

FAST = ["--piece-size", "8px", "--dtype", "float32", "-q"]
X0, Y0, PX = 500000.0, 5200000.0, 10.0


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def cut_dem(folder: Path, z: np.ndarray, boxes: list[tuple[int, int, int, int]]) -> list[Path]:
    """Tiles of ``z``: one per (row0, col0, row1, col1) box, on the same grid."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for n, (r0, c0, r1, c1) in enumerate(boxes):
        t = from_origin(X0 + c0 * PX, Y0 - r0 * PX, PX, PX)
        paths.append(write_dem(folder / f"t{n:05d}.tif", z[r0:r1, c0:c1], transform=t,
                               nodata=-9999.0))
    return paths


def grid_boxes(rows: int, cols: int, size: int) -> list[tuple[int, int, int, int]]:
    return [(r, c, min(r + size, rows), min(c + size, cols))
            for r in range(0, rows, size) for c in range(0, cols, size)]


def reference(tmp_path: Path, z: np.ndarray, boxes, *extra, command="run") -> np.ndarray:
    """``command`` on the merged mosaic: ``z`` where some box covers it, nodata elsewhere,
    over the boxes' extent."""
    r0, c0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
    r1, c1 = max(b[2] for b in boxes), max(b[3] for b in boxes)
    merged = np.full((r1 - r0, c1 - c0), -9999.0, dtype=np.float32)
    for b in boxes:
        merged[b[0] - r0:b[2] - r0, b[1] - c0:b[3] - c0] = z[b[0]:b[2], b[1]:b[3]]
    dem = write_dem(tmp_path / "merged.tif", merged, nodata=-9999.0,
                    transform=from_origin(X0 + c0 * PX, Y0 - r0 * PX, PX, PX))
    out = tmp_path / "merged_out.tif"
    result = invoke(command, dem, out, "--overwrite", *extra)
    assert result.exit_code == 0, result.output
    return read(out)[0]


def assert_tiles_equal(out_dir: Path, paths: list[Path], boxes, expected: np.ndarray,
                       suffix="_obscurance") -> None:
    r0, c0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
    for path, (b0, b1, b2, b3) in zip(paths, boxes):
        data = read(out_dir / f"{path.stem}{suffix}.tif")[0]
        assert np.array_equal(data, expected[b0 - r0:b2 - r0, b1 - c0:b3 - c0]), path.name
    assert not [p for p in out_dir.iterdir() if p.name.startswith(".")]


# ------------------------------------------------------------------ planning, pure
def test_cuts_follow_tile_edges_and_skip_gaps():
    assert cuts([(0, 64), (64, 128), (128, 192)], 128) == [0, 128, 192]
    assert cuts([(0, 64), (64, 128), (128, 192)], 100) == [0, 100, 192]  # fewest pieces
    assert cuts([(0, 1000), (1000, 2000)], 512) == [0, 512, 1000, 1512, 2000]
    assert cuts([(0, 30), (500, 530)], 64) == [0, 30, 500, 530]
    assert cuts([(0, 13 * n + 13) for n in range(6)], 32) == [0, 26, 52, 78]


def test_tile_index_finds_what_a_scan_finds():
    rng = np.random.default_rng(3)
    boxes = []
    for _ in range(300):
        r, c = (int(v) for v in rng.integers(0, 500, 2))
        h, w = (int(v) for v in rng.integers(1, 40, 2))
        boxes.append((r, c, r + h, c + w))
    boxes.append((0, 0, 600, 600))  # a large one, kept aside
    index = TileIndex(boxes)
    for _ in range(200):
        r, c = (int(v) for v in rng.integers(-20, 560, 2))
        h, w = (int(v) for v in rng.integers(1, 120, 2))
        scan = [i for i, (a, b, p, q) in enumerate(boxes)
                if a < r + h and p > r and b < c + w and q > c]
        assert index.query(r, c, r + h, c + w) == scan


def _plan(tmp_path, paths, **write):
    return plan_batch([str(p) for p in paths], MethodOptions(piece_size="8px"),
                      WriteOptions(jobs=1, dtype="float32", **write),
                      BatchOptions(str(tmp_path / "out")))[0]


def test_each_part_of_the_mosaic_is_computed_once(tmp_path):
    z = fractal_terrain(64, 64, seed=2)
    boxes = grid_boxes(64, 64, 8)  # 64 tiles of 8 px
    paths = cut_dem(tmp_path / "in", z, boxes)
    plan = _plan(tmp_path, paths, block_size=64)
    assert len(plan.tasks) == 1  # one window for the 64 tiles, not one per tile
    assert plan.tasks[0].target == Window(0, 0, 64, 64)
    summary = run_batch(plan)
    assert summary.windows == 1 and summary.counts == {"written": 64}
    assert summary.max_open_outputs == 1  # each tile finished within its window


def test_windows_partition_the_tiles_to_do(tmp_path):
    z = fractal_terrain(70, 90, seed=4)
    boxes = grid_boxes(70, 90, 13)
    paths = cut_dem(tmp_path / "in", z, boxes)
    plan = _plan(tmp_path, paths, block_size=32)
    painted = np.zeros((70, 90), dtype=int)
    for task in plan.tasks:
        w = task.target
        painted[int(w.row_off):int(w.row_off + w.height),
                int(w.col_off):int(w.col_off + w.width)] += 1
        assert w.width <= 32 and w.height <= 32
    assert (painted == 1).all()
    assert len(plan.tasks) == 3 * 3  # as few windows as 32 px allows


def test_regular_tiles_are_cut_between_tiles(tmp_path):
    z = fractal_terrain(60, 100, seed=4)
    paths = cut_dem(tmp_path / "in", z, grid_boxes(60, 100, 10))
    plan = _plan(tmp_path, paths, block_size=32)
    assert set(plan.windows.counts.values()) == {1}  # no tile straddles two windows


def test_windows_skip_empty_space_and_finished_tiles(tmp_path):
    z = fractal_terrain(40, 400, seed=5)
    boxes = [(0, 0, 20, 20), (20, 0, 40, 20), (0, 380, 40, 400)]  # far apart (>> the halo)
    paths = cut_dem(tmp_path / "in", z, boxes)
    plan = _plan(tmp_path, paths, block_size=512)
    area = sum(int(t.target.width) * int(t.target.height) for t in plan.tasks)
    assert area == 40 * 20 + 40 * 20
    run_batch(plan)
    (tmp_path / "out" / f"{paths[1].stem}_obscurance.tif").unlink()
    again = _plan(tmp_path, paths, block_size=512)
    assert again.todo == (1,)
    assert [t.target for t in again.tasks] == [Window(0, 20, 20, 20)]


# ------------------------------------------------------------------ equality with run
@pytest.mark.parametrize("rows, cols, size", [(9, 13, 1), (23, 31, 2), (61, 47, 7),
                                              (90, 71, 13), (97, 89, 32), (310, 305, 300)])
def test_any_tile_size_equals_run(tmp_path, rows, cols, size):
    z = fractal_terrain(rows, cols, seed=size)
    boxes = grid_boxes(rows, cols, size)
    paths = cut_dem(tmp_path / "in", z, boxes)
    expected = reference(tmp_path, z, boxes, *FAST)
    result = invoke("batch", tmp_path / "in", "--out-dir", tmp_path / "out", "-j", "2",
                    "--block-size", "48", *FAST)
    assert result.exit_code == 0, result.output
    assert_tiles_equal(tmp_path / "out", paths, boxes, expected)


def irregular_boxes() -> list[tuple[int, int, int, int]]:
    """Rows of tiles of different heights, each row cut at other columns, a gap, overlaps."""
    boxes = []
    row = 0
    for height, widths in ((17, (30, 11, 40, 19)), (9, (7, 50, 43)), (23, (25, 25, 25, 25))):
        col = 0
        for w in widths:
            boxes.append((row, col, row + height, col + w))
            col += w
        row += height
    del boxes[5]  # a gap in the middle row
    boxes.append((5, 20, 30, 45))  # overlapping others (lower priority: last)
    return boxes


@pytest.mark.parametrize("product", ["obscurance", "relief"])
def test_irregular_gapped_overlapping_tiling_equals_run(tmp_path, product):
    z = fractal_terrain(49, 100, seed=9, relief=300.0)
    boxes = irregular_boxes()
    paths = cut_dem(tmp_path / "in", z, boxes)
    extra = ["--product", "relief", "--shadows"] if product == "relief" else []
    expected = reference(tmp_path, z, boxes, *FAST,
                         *(["--shadows"] if product == "relief" else []),
                         command="relief" if product == "relief" else "run")
    result = invoke("batch", *paths, "--out-dir", tmp_path / "out", "-j", "2",
                    "--block-size", "32", *extra, *FAST)
    assert result.exit_code == 0, result.output
    suffix = "_relief" if product == "relief" else "_obscurance"
    assert_tiles_equal(tmp_path / "out", paths, boxes, expected, suffix)


def test_few_open_outputs_when_tiles_straddle_windows(tmp_path, monkeypatch):
    import obscurance.engine.tilewriters as tilewriters

    monkeypatch.setattr(tilewriters, "MAX_OPEN_OUTPUTS", 2)
    z = fractal_terrain(60, 60, seed=6)
    boxes = grid_boxes(60, 60, 20)
    paths = cut_dem(tmp_path / "in", z, boxes)
    expected = reference(tmp_path, z, boxes, *FAST)
    plan = _plan(tmp_path, paths, block_size=16)  # windows of 16 px: every tile straddles
    assert max(plan.windows.counts.values()) > 1
    summary = run_batch(plan)
    assert summary.counts == {"written": 9} and summary.max_open_outputs <= 2
    assert_tiles_equal(tmp_path / "out", paths, boxes, expected)


# ------------------------------------------------------------------ interruption, resume
def test_resume_after_an_interruption_mid_window(tmp_path):
    z = fractal_terrain(60, 60, seed=7)
    boxes = grid_boxes(60, 60, 20)
    paths = cut_dem(tmp_path / "in", z, boxes)
    expected = reference(tmp_path, z, boxes, *FAST)
    plan = _plan(tmp_path, paths, block_size=16)  # tiles straddle windows: some left open

    def stop(done, total):
        if done == total // 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_batch(plan, stop)
    out = tmp_path / "out"
    written = sorted(p.name for p in out.iterdir())
    assert 0 < len(written) < 9 and not [n for n in written if n.startswith(".")]
    for name in written:  # whole, and as they will be
        stem = name.replace("_obscurance.tif", "")
        b = boxes[[p.stem for p in paths].index(stem)]
        assert np.array_equal(read(out / name)[0], expected[b[0]:b[2], b[1]:b[3]])
    again = _plan(tmp_path, paths, block_size=16)
    assert len(again.todo) == 9 - len(written)
    assert len(again.tasks) < len(plan.tasks)  # windows of finished tiles not computed
    summary = run_batch(again)
    assert summary.counts == {"written": 9 - len(written), "skipped": len(written)}
    assert_tiles_equal(out, paths, boxes, expected)


# ------------------------------------------------------------------ a failing tile
def _tile_failing_part_way(tmp_path):
    """2 x 3 tiles of 30 px, the second with a readable header and a damaged block; the
    paths, the good tiles' boxes and their expected outputs (run on the mosaic without it)."""
    z = fractal_terrain(60, 90, seed=8)
    boxes = grid_boxes(60, 90, 30)  # 2 x 3 tiles
    paths = cut_dem(tmp_path / "in", z, boxes)
    bad = paths[1]
    with rasterio.open(bad) as src:  # readable header, an unreadable block
        profile = src.profile
    profile.update(tiled=True, blockxsize=16, blockysize=16, compress="deflate")
    with rasterio.open(bad, "w", **profile) as dst:
        dst.write(z[0:30, 30:60].astype(profile["dtype"]), 1)
    data = bytearray(bad.read_bytes())
    with rasterio.open(bad) as src:
        offset = int(src.get_tag_item("BLOCK_OFFSET_1_1", "TIFF", bidx=1))
        size = int(src.get_tag_item("BLOCK_SIZE_1_1", "TIFF", bidx=1))
    data[offset:offset + size] = bytes(range(256)) * (size // 256) + bytes(size % 256)
    bad.write_bytes(bytes(data))
    others = [b for p, b in zip(paths, boxes) if p != bad]
    expected = reference(tmp_path, z, others, *FAST)
    return paths, bad, others, expected


@pytest.mark.parametrize("where", ["jobs", "dask"])
def test_tile_failing_part_way_is_a_gap_for_its_neighbours(tmp_path, request, where):
    paths, bad, others, expected = _tile_failing_part_way(tmp_path)
    engine = (["--scheduler", request.getfixturevalue("dask_scheduler")] if where == "dask"
              else ["-j", "2"])
    result = invoke("batch", *paths, "--out-dir", tmp_path / "out", *engine,
                    "--block-size", "64", *FAST[:-1])
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert "5 written, 0 skipped, 1 failed" in result.output, result.output
    assert not (tmp_path / "out" / f"{bad.stem}_obscurance.tif").exists()
    assert_tiles_equal(tmp_path / "out", [p for p in paths if p != bad], others, expected)
