"""Many adjacent tiles in, one output per tile out, without seams: ``obscurance batch``.

The tiles are read as one virtual mosaic (:class:`~obscurance.io.mosaic.MosaicReader`); each tile's
output has that tile's own grid and is computed with its neighbours' pixels as halo, so
mosaicking the outputs equals ``obscurance run`` on the mosaic of the inputs, pixel for pixel.

* :func:`output_paths` names the outputs (pure; refuses collisions and escapes).
* :func:`build_mosaic` checks that tiles share CRS, pixel size and grid and builds the
  :class:`~obscurance.io.mosaic.MosaicInfo` (vertical units converted to one).
* :func:`plan_batch` checks everything and returns a :class:`BatchPlan` (nothing written).
* :func:`run_batch` computes the windows of the mosaic that hold tiles to do (planned over
  the mosaic, not tile by tile: :mod:`obscurance.engine.batchwindows`), each once, with one pool
  (or
  a dask cluster), and the single writer cuts each window into the tiles it covers and
  writes each output atomically (:mod:`obscurance.engine.tilewriters` in
  :func:`~obscurance.engine.pipeline.compute_and_write`, the loop of ``run``, once per pass).

Reference latitude: for a geographic CRS the default piece size in pixels is derived at the
*mosaic's* centre latitude, so it is the same for every tile of a batch (and equals ``run`` on
the merged mosaic). Give ``--piece-size`` in pixels to make each tile's output independent of
which other tiles are in the batch (except within one halo of an edge that gains or loses a
neighbour, which no choice can avoid).

Relief (``--product relief``): the relief method is resolved against the mosaic too: its
per-row ground pixel widths come from the mosaic's transform (windows are in mosaic pixels)
and the default shadow length from the whole mosaic's elevation range
(:func:`~obscurance.io.mosaic.elevation_limits` of the :class:`~obscurance.io.mosaic.MosaicInfo`:
the tiles'
exact statistics, checked, or the tiles read whole), so all
tiles agree and mosaicking the outputs equals ``obscurance relief`` on the merged mosaic.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace

import rasterio
from rasterio.crs import CRS
from rasterio.errors import RasterioError

from .errors import InputError, ObscuranceError, OutputError, ParameterError
from .io.batch_inputs import (describe_inputs, ensure_output_folder, expand_inputs,
                              output_paths, real_path)
from .encoding import BandStatistics
from .io.geotiff import OutputSpec
from .io.outputpaths import check_not_input, check_output_path, remove_quietly
from .params_sky import SkyOptions
from .planning import WriteOptions, plan_outputs, resolve_product
from .io.mosaic import MosaicInfo
from .io.inputchecks import check_crs, with_z_factor
from .io.reading import GDAL_ENV, DemInfo
from .io.sideoutputs import sidecar_path, write_qml
from .io.vrt import merged_statistics, write_vrt
from .methods import Method
from .params import MethodOptions, ReliefOptions, Resolution, resolve_z_unit
from .engine.batchwindows import BatchWindows, plan_batch_windows, tiles_near
from .engine.pipeline import (ProgressCallback, WindowTask, cache_budget,
                              compute_and_write, plan_windows)
from .engine.tilewriters import OutputBlocks, TileWriters
from .engine.tiling import grid_offset, mosaic_extent, same_pixel_size
from .units import METRES_PER_UNIT

DEFAULT_SUFFIX = "_obscurance"
#: Default output suffix of ``--product relief``.
RELIEF_SUFFIX = "_relief"
#: Default output suffix of ``--product sky``.
SKY_SUFFIX = "_sky"
PRODUCTS = ("obscurance", "relief", "sky")


def default_suffix(product: str) -> str:
    """The output name suffix of a product: ``_obscurance``, ``_relief`` or ``_sky``."""
    if product not in PRODUCTS:
        raise ParameterError(f"unknown product {product!r}; use one of {', '.join(PRODUCTS)}")
    return {"relief": RELIEF_SUFFIX, "sky": SKY_SUFFIX}.get(product, DEFAULT_SUFFIX)


@dataclass(frozen=True)
class BatchOptions:
    """Where batch outputs go and how the batch runs.

    Attributes
    ----------
    out_dir : str
        Output folder; created if missing.
    suffix : str, optional
        Output names are ``NAME + suffix + .tif`` for an input ``NAME.ext``; default
        ``_obscurance``, or ``_relief`` when the batch computes relief shading.
    vrt : str, optional
        Also write a GDAL VRT of all outputs here.
    scheduler : str, optional
        Address of a dask.distributed scheduler to compute on instead of local processes.
    """

    out_dir: str
    suffix: str | None = None
    vrt: str | None = None
    scheduler: str | None = None


@dataclass(frozen=True)
class BatchPlan:
    """Everything a batch needs (see :func:`plan_batch`).

    Attributes
    ----------
    mosaic : MosaicInfo
        The tiles that could be opened.
    method : Method
    outputs : tuple of OutputSpec
        One per mosaic tile.
    todo : tuple of int
        Indices of the tiles to compute; the others are skipped (outputs exist).
    failed : dict
        Inputs that could not join the mosaic: path -> message.
    block_size, jobs, memory_limit :
        As for ``run``: the window edge and the workers within the memory limit.
    options : BatchOptions
    inputs : tuple of str
        Every input, as expanded, in order.
    qml : bool
        Also write a QGIS style beside each output written.
    overwrite : bool
    tasks : tuple of WindowTask
        The windows of the mosaic that compute the tiles to do, each once, with the window
        to read for it (``windows.tasks``).
    windows : BatchWindows
        Those windows and how many of them hold each tile to do (see
        :func:`~obscurance.engine.batchwindows.plan_batch_windows`).
    our_outputs : tuple of str
        Files among the inputs that are outputs of obscurance (by their metadata, or by the
        batch's output name in its output folder): left out, not DEMs.
    """

    mosaic: MosaicInfo
    method: Method
    outputs: tuple[OutputSpec, ...]
    todo: tuple[int, ...]
    failed: dict[str, str]
    block_size: int
    jobs: int
    memory_limit: int
    options: BatchOptions
    inputs: tuple[str, ...] = ()
    qml: bool = False
    overwrite: bool = False
    tasks: tuple[WindowTask, ...] = ()
    windows: BatchWindows | None = None
    our_outputs: tuple[str, ...] = ()


@dataclass
class TileOutcome:
    """What happened to one input: ``written``, ``skipped`` or ``failed``; ``all_nodata``:
    a written output that holds nodata only (its statistics say so)."""

    input: str
    output: str | None
    status: str
    message: str = ""
    all_nodata: bool = False


@dataclass
class BatchSummary:
    """What a batch did."""

    tiles: list[TileOutcome]
    windows: int
    jobs: int
    seconds: float
    vrt: str | None = None
    max_open_outputs: int = 0
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def failed(self) -> list[TileOutcome]:
        """The tiles that failed."""
        return [t for t in self.tiles if t.status == "failed"]


def build_mosaic(tiles: list[DemInfo], z_unit: str | None = None
                 ) -> tuple[MosaicInfo, str, str]:
    """Check that ``tiles`` share a grid and describe them as one mosaic.

    Parameters
    ----------
    tiles : list of DemInfo
        In priority order (the first valid value wins where tiles overlap).
    z_unit : str, optional
        ``--z-unit``: the vertical unit of every tile.

    Returns
    -------
    mosaic : MosaicInfo
    z_unit : str
        The mosaic's vertical unit: the tiles' own if they agree, else metres.
    z_source : str
        Where it came from, for the report.

    Raises
    ------
    InputError
        Tiles with another CRS, pixel size or grid alignment than the first (named).
    """
    first = tiles[0]
    crs = CRS.from_wkt(first.crs_wkt)
    same_crs = {first.crs_wkt: True}  # compared once per distinct WKT, not per tile
    offsets = []
    for tile in tiles:
        same = same_crs.get(tile.crs_wkt)
        if same is None:
            same = same_crs[tile.crs_wkt] = CRS.from_wkt(tile.crs_wkt) == crs
        if not same:
            raise InputError(f"{tile.path}: its CRS differs from {first.path}'s "
                             "(reproject it first, e.g. gdalwarp -t_srs)")
        if not same_pixel_size(tile.transform, first.transform):
            raise InputError(
                f"{tile.path}: pixel size {abs(tile.transform.a):.10g} x "
                f"{abs(tile.transform.e):.10g} differs from {first.path}'s "
                f"{abs(first.transform.a):.10g} x {abs(first.transform.e):.10g} "
                "(no silent resampling: resample it first, e.g. gdalwarp -tr)")
        offset = grid_offset(tile.transform, first.transform)
        if offset is None:
            raise InputError(f"{tile.path}: its pixel grid is not aligned with {first.path}'s "
                             "(origins are not a whole number of pixels apart; "
                             "gdalwarp -tap may help)")
        offsets.append(offset)
    units = [resolve_z_unit(tile, z_unit) for tile in tiles]
    names = [unit for unit, _ in units]
    if len(set(names)) == 1:
        common, source = names[0], units[0][1]
        if len(tiles) > 1:
            source = f"{source}, all tiles"
    else:
        common = "m"
        mixed = ", ".join(sorted(set(names)))
        source = f"tiles in {mixed}: converted to m"
    scales = tuple(METRES_PER_UNIT[u] / METRES_PER_UNIT[common] for u in names)
    row0, col0, height, width = mosaic_extent(offsets, [(t.height, t.width) for t in tiles])
    t = first.transform
    transform = t * t.translation(col0, row0)
    info = DemInfo(path=f"<mosaic of {len(tiles)} tiles>", band=first.band, width=width,
                   height=height, dtype="float32", crs_wkt=first.crs_wkt, transform=transform,
                   nodata=None, uses_mask_band=False, z_unit_from_file=common,
                   area_or_point=first.area_or_point)
    mosaic = MosaicInfo(tiles=tuple(tiles),
                        offsets=tuple((r - row0, c - col0) for r, c in offsets),
                        scales=scales, info=info)
    return mosaic, common, source


def plan_batch(inputs: list[str], method: MethodOptions, write: WriteOptions,
               options: BatchOptions, relief: ReliefOptions | None = None,
               sky: SkyOptions | None = None) -> tuple[BatchPlan, Resolution]:
    """Expand inputs, name outputs, open the tiles and resolve the method (nothing written).

    Inputs that cannot be opened are recorded in ``plan.failed`` and left out of the mosaic.
    With ``relief``, the product is relief shading (resolved against the whole mosaic) instead
    of W; with ``sky``, the sky light S (``obscurance sky``). ``write.cog``, ``write.overviews`` and ``write.qml`` apply to every output;
    ``write.preview`` is refused (one quick-look per batch has no single raster to show).

    Raises
    ------
    ObscuranceError
        No inputs, colliding output names, tiles that do not share a grid, bad parameters.
    """
    suffix = options.suffix
    if suffix is None:
        suffix = default_suffix("relief" if relief is not None else
                                "sky" if sky is not None else "obscurance")
        options = replace(options, suffix=suffix)
    if write.preview:
        raise ParameterError("a preview PNG is for one output; batch writes one per tile "
                             "(use --vrt and gdal_translate for a quick-look of all)")
    outputs = plan_outputs(write)
    out_real = os.path.realpath(options.out_dir)
    folders: dict[str, str] = {}

    def earlier_output(path: str) -> bool:
        name = os.path.splitext(os.path.basename(path))[0]
        return bool(suffix) and name.endswith(suffix) and \
            os.path.dirname(real_path(path, folders)) == out_real

    named_outputs: list[str] = []

    def excluded(path: str) -> bool:
        if earlier_output(path):
            named_outputs.append(path)
            return True
        return False

    candidates = expand_inputs(inputs, exclude=excluded)
    described = describe_inputs(candidates, write.band, write.nodata,
                                check_crs(write.crs) if write.crs is not None else None)
    paths = [path for path, info in zip(candidates, described) if info is not None]
    ours = named_outputs + [path for path, info in zip(candidates, described) if info is None]
    if not paths:
        raise InputError("no input rasters" + (
            f": the {len(ours)} found are obscurance outputs ({os.path.basename(ours[0])}...)"
            if ours else ""))
    outs = output_paths(paths, options.out_dir, suffix)
    tiles: list[DemInfo] = []
    tile_outputs: list[str] = []
    failed: dict[str, str] = {}
    for path, out, info in zip(paths, outs, (info for info in described if info is not None)):
        if isinstance(info, str):
            failed[path] = info
        else:
            tiles.append(with_z_factor(info, method.z_factor))
            tile_outputs.append(out)
    if not tiles:
        raise InputError(f"none of the {len(paths)} inputs can be read "
                         f"(first: {next(iter(failed.values()))})")
    mosaic, z_unit, z_source = build_mosaic(tiles, method.z_unit)
    # The mosaic's grid and elevation range: every tile gets the same method. The tiles'
    # common unit is reported as where it came from (not as if given by --z-unit).
    resolution = replace(resolve_product(replace(method, z_unit=z_unit), relief, mosaic.info,
                                         mosaic, sky), z_unit_source=z_source)
    ensure_output_folder(options.out_dir)
    specs = []
    todo = []
    blocks = OutputBlocks(outputs.creation_options, write.creation_options)
    for index, (tile, out) in enumerate(zip(tiles, tile_outputs)):
        spec = outputs.spec(out, resolution, tile.path,
                            {"OBSCURANCE_MOSAIC_TILES": str(len(tiles))})
        if index == 0:
            first = spec
        specs.append(replace(spec, creation_options=blocks.options(tile.width, tile.height)))
        if os.path.exists(out) and not write.overwrite:
            continue
        check_output_path(out, write.overwrite)
        if write.qml:
            check_output_path(sidecar_path(out, ".qml"), write.overwrite)
        todo.append(index)
    if options.vrt:
        if os.path.splitext(options.vrt)[1].lower() != ".vrt":
            raise ParameterError(f"--vrt {options.vrt}: the mosaic is a GDAL VRT; name it .vrt")
        check_not_input(options.vrt, paths, "VRT")
        vrt_folder = os.path.dirname(os.path.abspath(options.vrt))
        if not os.path.isdir(vrt_folder):
            raise OutputError(f"{options.vrt}: folder {vrt_folder} does not exist")
    block, workers = plan_windows(write.block_size, first, resolution.method,
                                  write.memory_limit, outputs.jobs, mosaic.info.width,
                                  mosaic.info.height)
    jobs = min(outputs.jobs, workers)
    windows = plan_batch_windows(mosaic, resolution.method, todo, block)
    plan = BatchPlan(mosaic=mosaic, method=resolution.method, outputs=tuple(specs),
                     todo=tuple(todo), failed=failed, block_size=block, jobs=jobs,
                     memory_limit=write.memory_limit, options=options, inputs=tuple(paths),
                     qml=write.qml, overwrite=write.overwrite,
                     tasks=windows.tasks, windows=windows, our_outputs=tuple(ours))
    return plan, resolution


def batch_tasks(mosaic: MosaicInfo, method: Method, todo: list[int] | tuple[int, ...],
                block: int) -> list[WindowTask]:
    """The windows computing the tiles ``todo`` (see
    :func:`~obscurance.engine.batchwindows.plan_batch_windows`), each with the window of the mosaic
    to read for it."""
    return list(plan_batch_windows(mosaic, method, todo, block).tasks)


class _Passes:
    """What the passes of a batch wrote and failed (see :func:`_compute_in_passes`)."""

    def __init__(self) -> None:
        self.failed: dict[int, str] = {}
        self.statistics: dict[int, dict[str, str]] = {}
        self.display = BandStatistics()  # every window's, terrain counted
        self.max_open = 0
        self.windows = 0


def _compute_in_passes(plan: BatchPlan, jobs: int, progress: ProgressCallback | None
                       ) -> _Passes:
    """Compute the windows of the plan and write their tiles; a tile found unreadable becomes
    a gap and the tiles that read it are computed again.

    A tile that fails to read (a damaged block met part-way through) is reported failed and
    joins ``mosaic.gaps``: from then on it is read as nodata, as if it had been absent. The
    outputs within one halo of it, and those that shared a window with it (written or failed
    meanwhile), are computed again in another pass, so that every output equals what a batch
    without that tile gives.
    """
    mosaic = plan.mosaic
    windows = plan.windows or plan_batch_windows(mosaic, plan.method, plan.todo,
                                                 plan.block_size)
    done, total = 0, len(windows.tasks)
    passes = _Passes()
    rewrite: set[int] = set()  # outputs this run wrote and must replace
    while windows.tasks:
        specs = {i: (replace(plan.outputs[i], overwrite=True) if i in rewrite
                     else plan.outputs[i]) for i in windows.tiles}
        writers = TileWriters(mosaic, specs, windows.counts, windows.tiles)
        compute_and_write(mosaic, plan.method, list(windows.tasks), {}, jobs,
                          cache_bytes=cache_budget(plan.memory_limit),
                          scheduler=plan.options.scheduler, keep_going=True,
                          progress=progress, done=done, total=total, writers=writers)
        done += len(windows.tasks)
        passes.windows += len(windows.tasks)
        bad = writers.unreadable
        passes.max_open = max(passes.max_open, writers.max_open)
        for key in windows.tiles:
            passes.failed.pop(key, None)
            passes.statistics.pop(key, None)
        passes.failed.update(writers.failed)  # type: ignore[arg-type]
        passes.statistics.update(writers.statistics)  # type: ignore[arg-type]
        passes.display.merge(writers.window_statistics)
        if not bad or set(bad) <= mosaic.gaps:  # (a known gap read again: no new pass helps)
            break
        mosaic.gaps.update(bad)
        for tile, message in bad.items():
            passes.failed[tile] = f"unreadable, treated as a gap: {message}"
            if tile in passes.statistics:  # written before the damage was met: withdraw it
                remove_quietly(plan.outputs[tile].path)
                passes.statistics.pop(tile)
        again = ((tiles_near(mosaic, plan.method, bad) | writers.failed_reading)
                 & set(plan.todo)) - mosaic.gaps
        rewrite |= again & set(passes.statistics)
        windows = plan_batch_windows(mosaic, plan.method, again, plan.block_size)
        total += len(windows.tasks)
    return passes


def _output_statistics(output: str, written: dict[str, str] | None) -> dict[str, str]:
    """An output's STATISTICS_* tags: as written by this run, else read from the file."""
    if written is not None:
        return written
    try:
        with rasterio.Env(**GDAL_ENV), rasterio.open(output) as src:
            return dict(src.tags(1))
    except RasterioError:
        return {}


def run_batch(plan: BatchPlan, progress: ProgressCallback | None = None) -> BatchSummary:
    """Compute and write every tile of ``plan`` that is to do; go on past failing tiles.

    Parameters
    ----------
    plan : BatchPlan
    progress : callable, optional
        ``progress(done_windows, total_windows)`` over all windows of all tiles.

    Returns
    -------
    BatchSummary
        Per input: written, skipped (its output existed) or failed (with the reason).
    """
    start = time.perf_counter()
    jobs = max(1, min(plan.jobs, len(plan.tasks)))
    todo = set(plan.todo)
    mosaic = plan.mosaic
    writers = _compute_in_passes(plan, jobs, progress)
    if plan.qml:
        # one display range for every tile written: from all their terrain's pixels
        shown = writers.display.display_range()
        for key, statistics in writers.statistics.items():
            try:
                write_qml(plan.outputs[key].path, statistics, plan.overwrite, shown)
            except (ObscuranceError, OSError) as exc:
                writers.failed[key] = f"QML style: {exc}"
    outcomes = []
    index_of = {tile.path: i for i, tile in enumerate(mosaic.tiles)}
    for path in plan.inputs or list(plan.failed) + list(index_of):
        if path in plan.failed:
            outcomes.append(TileOutcome(path, None, "failed", plan.failed[path]))
            continue
        i = index_of[path]
        out = plan.outputs[i].path
        if i not in todo:
            outcomes.append(TileOutcome(path, out, "skipped", "output exists"))
        elif i in writers.failed:
            outcomes.append(TileOutcome(path, out, "failed", writers.failed[i]))
        else:
            written = writers.statistics.get(i)
            outcomes.append(TileOutcome(path, out, "written", all_nodata=written is not None
                                        and "STATISTICS_MEAN" not in written))
    vrt = None
    if plan.options.vrt:
        kept = [(t.output, index_of[t.input]) for t in outcomes
                if t.status != "failed" and t.output and os.path.exists(t.output)]
        present = [(path, mosaic.tile_window(i)) for path, i in kept]
        if present:
            parts = [(_output_statistics(path, writers.statistics.get(i)),
                      int(mosaic.tiles[i].width) * int(mosaic.tiles[i].height))
                     for path, i in kept]
            write_vrt(plan.options.vrt, mosaic.info, present, plan.outputs[0].dtype,
                      merged_statistics(parts, mosaic.info.width * mosaic.info.height))
            vrt = plan.options.vrt
    summary = BatchSummary(tiles=outcomes, windows=writers.windows, jobs=jobs,
                           seconds=time.perf_counter() - start, vrt=vrt,
                           max_open_outputs=writers.max_open)
    for t in outcomes:
        summary.counts[t.status] = summary.counts.get(t.status, 0) + 1
    return summary

