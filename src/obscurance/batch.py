"""Many adjacent tiles in, one output per tile out, without seams: ``obscurance batch``.

The tiles are read as one virtual mosaic (:class:`~obscurance.io.MosaicReader`); each tile's
output has that tile's own grid and is computed with its neighbours' pixels as halo, so
mosaicking the outputs equals ``obscurance run`` on the mosaic of the inputs, pixel for pixel.

* :func:`output_paths` names the outputs (pure; refuses collisions and escapes).
* :func:`build_mosaic` checks that tiles share CRS, pixel size and grid and builds the
  :class:`~obscurance.io.MosaicInfo` (vertical units converted to one).
* :func:`plan_batch` checks everything and returns a :class:`BatchPlan` (nothing written).
* :func:`run_batch` computes all windows of all tiles with one pool (or a dask cluster) and
  writes each output atomically (:func:`~obscurance.pipeline.compute_and_write`, the loop of
  ``run``, once per pass).

Reference latitude: for a geographic CRS the default piece size in pixels is derived at the
*mosaic's* centre latitude, so it is the same for every tile of a batch (and equals ``run`` on
the merged mosaic). Give ``--piece-size`` in pixels to make each tile's output independent of
which other tiles are in the batch (except within one halo of an edge that gains or loses a
neighbour, which no choice can avoid).

Relief (``--product relief``): the relief method is resolved against the mosaic too: its
per-row ground pixel widths come from the mosaic's transform (windows are in mosaic pixels)
and the default shadow length from the whole mosaic's elevation range
(:func:`~obscurance.io.elevation_limits` of the :class:`~obscurance.io.MosaicInfo`: the tiles'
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

from .api import WriteOptions
from .errors import InputError, ObscuranceError, OutputError, ParameterError
from .batch_inputs import ensure_output_folder, expand_inputs, output_paths
from .geotiff import OutputSpec
from .outputpaths import check_not_input, check_output_path, remove_quietly
from .planning import plan_outputs, resolve_product
from .mosaic import MosaicInfo
from .reading import GDAL_ENV, DemInfo, describe_dem
from .sideoutputs import sidecar_path, write_qml
from .vrt import merged_statistics, write_vrt
from .methods import Method
from .params import MethodOptions, ReliefOptions, Resolution, resolve_z_unit
from .pipeline import (ProgressCallback, WindowTask, cache_budget, check_engine,
                       compute_and_write, plan_tasks, plan_windows)
from .tiling import grid_offset, mosaic_extent, output_windows, same_pixel_size
from .units import METRES_PER_UNIT

DEFAULT_SUFFIX = "_obscurance"
#: Default output suffix of ``--product relief``.
RELIEF_SUFFIX = "_relief"
PRODUCTS = ("obscurance", "relief")


def default_suffix(product: str) -> str:
    """The output name suffix of a product: ``_obscurance`` or ``_relief``."""
    if product not in PRODUCTS:
        raise ParameterError(f"unknown product {product!r}; use one of {', '.join(PRODUCTS)}")
    return RELIEF_SUFFIX if product == "relief" else DEFAULT_SUFFIX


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
    block_size, jobs, memory_limit, engine :
        As for ``run``: the window edge and the workers within the memory limit.
    options : BatchOptions
    inputs : tuple of str
        Every input, as expanded, in order.
    qml : bool
        Also write a QGIS style beside each output written.
    overwrite : bool
    tasks : tuple of WindowTask
        Every window of the tiles to do, tile by tile (so few outputs are open at once), each
        with the window of the mosaic to read for it (see :func:`batch_tasks`).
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
    engine: str = "threads"
    inputs: tuple[str, ...] = ()
    qml: bool = False
    overwrite: bool = False
    tasks: tuple[WindowTask, ...] = ()


@dataclass
class TileOutcome:
    """What happened to one input: ``written``, ``skipped`` or ``failed``."""

    input: str
    output: str | None
    status: str
    message: str = ""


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
    offsets = []
    for tile in tiles:
        if tile is not first and CRS.from_wkt(tile.crs_wkt) != crs:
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
               options: BatchOptions, relief: ReliefOptions | None = None
               ) -> tuple[BatchPlan, Resolution]:
    """Expand inputs, name outputs, open the tiles and resolve the method (nothing written).

    Inputs that cannot be opened are recorded in ``plan.failed`` and left out of the mosaic.
    With ``relief``, the product is relief shading (resolved against the whole mosaic) instead
    of W. ``write.cog``, ``write.overviews`` and ``write.qml`` apply to every output;
    ``write.preview`` is refused (one quick-look per batch has no single raster to show).

    Raises
    ------
    ObscuranceError
        No inputs, colliding output names, tiles that do not share a grid, bad parameters.
    """
    suffix = options.suffix
    if suffix is None:
        suffix = default_suffix("relief" if relief is not None else "obscurance")
        options = replace(options, suffix=suffix)
    if write.preview:
        raise ParameterError("a preview PNG is for one output; batch writes one per tile "
                             "(use --vrt and gdal_translate for a quick-look of all)")
    outputs = plan_outputs(write)
    out_real = os.path.realpath(options.out_dir)

    def earlier_output(path: str) -> bool:
        name = os.path.splitext(os.path.basename(path))[0]
        return bool(suffix) and name.endswith(suffix) and \
            os.path.dirname(os.path.realpath(path)) == out_real

    paths = expand_inputs(inputs, exclude=earlier_output)
    if not paths:
        raise InputError("no input rasters")
    outs = output_paths(paths, options.out_dir, suffix)
    tiles: list[DemInfo] = []
    tile_outputs: list[str] = []
    failed: dict[str, str] = {}
    for path, out in zip(paths, outs):
        try:
            tiles.append(describe_dem(path, band=write.band, nodata=write.nodata))
            tile_outputs.append(out)
        except InputError as exc:
            failed[path] = str(exc)
    if not tiles:
        raise InputError(f"none of the {len(paths)} inputs can be read "
                         f"(first: {next(iter(failed.values()))})")
    mosaic, z_unit, z_source = build_mosaic(tiles, method.z_unit)
    # The mosaic's grid and elevation range: every tile gets the same method. The tiles'
    # common unit is reported as where it came from (not as if given by --z-unit).
    resolution = replace(resolve_product(replace(method, z_unit=z_unit), relief, mosaic.info,
                                         mosaic), z_unit_source=z_source)
    ensure_output_folder(options.out_dir)
    specs = []
    todo = []
    for index, (tile, out) in enumerate(zip(tiles, tile_outputs)):
        specs.append(outputs.spec(out, resolution, tile.path,
                                  {"OBSCURANCE_MOSAIC_TILES": str(len(tiles))}))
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
    block, workers = plan_windows(write.block_size, specs[0], resolution.method,
                                  write.memory_limit, outputs.jobs, mosaic.info.width,
                                  mosaic.info.height)
    jobs = min(outputs.jobs, workers)
    plan = BatchPlan(mosaic=mosaic, method=resolution.method, outputs=tuple(specs),
                     todo=tuple(todo), failed=failed, block_size=block, jobs=jobs,
                     memory_limit=write.memory_limit, options=options, inputs=tuple(paths),
                     qml=write.qml, overwrite=write.overwrite,
                     engine=check_engine(write.engine),
                     tasks=tuple(batch_tasks(mosaic, resolution.method, todo, block)))
    return plan, resolution


def batch_tasks(mosaic: MosaicInfo, method: Method, todo: list[int] | tuple[int, ...],
                block: int) -> list[WindowTask]:
    """All windows of the tiles ``todo``, tile by tile (so few outputs are open at once), each
    with the window of the mosaic to read for it."""
    tasks = []
    for index in todo:
        tile = mosaic.tiles[index]
        tasks.extend(plan_tasks(mosaic.info, method,
                                output_windows(tile.width, tile.height, block), index,
                                mosaic.offsets[index]))
    return tasks


class _Passes:
    """What the passes of a batch wrote and failed (see :func:`_compute_in_passes`)."""

    def __init__(self) -> None:
        self.failed: dict[int, str] = {}
        self.statistics: dict[int, dict[str, str]] = {}
        self.max_open = 0


def _compute_in_passes(plan: BatchPlan, tasks: list[WindowTask], counts: dict[int, int],
                       jobs: int, progress: ProgressCallback | None) -> _Passes:
    """Compute and write ``tasks``; a tile found unreadable becomes a gap and its neighbours
    are computed again.

    A tile that fails to read (a damaged block met part-way through) is reported failed and
    joins ``mosaic.gaps``: from then on it is read as nodata, as if it had been absent. The
    outputs whose windows read it (written or failed meanwhile) are computed again in another
    pass, so that every output equals what a batch without that tile gives.
    """
    mosaic = plan.mosaic
    done, total = 0, len(tasks)
    passes = _Passes()
    rewrite: set[int] = set()  # outputs this run wrote and must replace
    while tasks:
        keys = sorted({int(task.key) for task in tasks})  # type: ignore[call-overload]
        specs = {i: (replace(plan.outputs[i], overwrite=True) if i in rewrite
                     else plan.outputs[i], mosaic.tiles[i], counts[i]) for i in keys}
        writers = compute_and_write(mosaic, plan.method, tasks, specs, jobs,
                                    engine=plan.engine, cache_bytes=cache_budget(plan.memory_limit),
                                    scheduler=plan.options.scheduler, keep_going=True,
                                    progress=progress, done=done, total=total)
        done += len(tasks)
        bad = writers.unreadable
        passes.max_open = max(passes.max_open, writers.max_open)
        for key in keys:
            passes.failed.pop(key, None)
            passes.statistics.pop(key, None)
        passes.failed.update(writers.failed)  # type: ignore[arg-type]
        passes.statistics.update(writers.statistics)  # type: ignore[arg-type]
        if not bad:
            break
        mosaic.gaps.update(bad)
        for tile, message in bad.items():
            passes.failed[tile] = f"unreadable, treated as a gap: {message}"
            if tile in passes.statistics:  # written before the damage was met: withdraw it
                remove_quietly(plan.outputs[tile].path)
                passes.statistics.pop(tile)
        again = _reading(plan, set(bad)) - mosaic.gaps
        rewrite |= again & set(passes.statistics)
        tasks = [task for task in plan.tasks if task.key in again]
        total += len(tasks)
    return passes


def _reading(plan: BatchPlan, tiles: set[int]) -> set[int]:
    """The outputs to compute whose windows read any of ``tiles``."""
    keys = set()
    for task in plan.tasks:
        if task.key in keys:
            continue
        if any(index in tiles for index, _, _ in plan.mosaic.tile_parts(task.read)):
            keys.add(int(task.key))  # type: ignore[call-overload]
    return keys


def _output_statistics(output: str, written: dict[int, dict[str, str]],
                       index_of: dict[str, int], outcomes: list[TileOutcome]) -> dict[str, str]:
    """An output's STATISTICS_* tags: as written by this run, else read from the file."""
    for outcome in outcomes:
        if outcome.output == output and outcome.input in index_of:
            tags = written.get(index_of[outcome.input])
            if tags is not None:
                return tags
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
    tasks = list(plan.tasks)
    jobs = max(1, min(plan.jobs, len(tasks)))
    counts: dict[int, int] = {}
    for task in tasks:
        counts[task.key] = counts.get(task.key, 0) + 1  # type: ignore[index, call-overload]
    mosaic = plan.mosaic
    writers = _compute_in_passes(plan, tasks, counts, jobs, progress)
    if plan.qml:
        for key, statistics in writers.statistics.items():
            try:
                write_qml(plan.outputs[key].path, statistics, plan.overwrite)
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
        if i not in counts:
            outcomes.append(TileOutcome(path, out, "skipped", "output exists"))
        elif i in writers.failed:
            outcomes.append(TileOutcome(path, out, "failed", writers.failed[i]))
        else:
            outcomes.append(TileOutcome(path, out, "written"))
    vrt = None
    if plan.options.vrt:
        present = [(t.output, mosaic.tile_window(index_of[t.input])) for t in outcomes
                   if t.status != "failed" and t.output and os.path.exists(t.output)]
        if present:
            parts = [(_output_statistics(path, writers.statistics, index_of, outcomes),
                      int(window.width) * int(window.height)) for path, window in present]
            write_vrt(plan.options.vrt, mosaic.info, present, plan.outputs[0].dtype,
                      merged_statistics(parts, mosaic.info.width * mosaic.info.height))
            vrt = plan.options.vrt
    summary = BatchSummary(tiles=outcomes, windows=len(tasks), jobs=jobs,
                           seconds=time.perf_counter() - start, vrt=vrt,
                           max_open_outputs=writers.max_open)
    for t in outcomes:
        summary.counts[t.status] = summary.counts.get(t.status, 0) + 1
    return summary

