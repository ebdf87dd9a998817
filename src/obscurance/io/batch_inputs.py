"""Batch inputs and outputs: which files a batch's INPUTS name, the output folder, and the
outputs' names (never an input)."""

from __future__ import annotations

import glob
import os
from collections.abc import Callable, Iterable

from ..errors import InputError, OutputError, ParameterError
from .reading import DemInfo, is_local

#: Extensions a folder given as batch input is searched for (case-insensitive).
RASTER_EXTENSIONS = (".tif", ".tiff", ".hgt", ".vrt", ".asc", ".img", ".bil", ".flt", ".dem",
                     ".jp2")


def expand_inputs(items: Iterable[str],
                  exclude: Callable[[str], bool] = lambda path: False) -> list[str]:
    """The input paths that files, globs, folders and ``@list`` files name, in order.

    Parameters
    ----------
    items : iterable of str
        A path (kept as given, even if missing: it fails later like any unreadable input);
        a glob (``*.tif``, sorted); a folder (its files with a :data:`RASTER_EXTENSIONS`
        extension, sorted, not recursive); ``@FILE``: one item per line (blank lines and ``#``
        comments ignored, relative paths relative to FILE's folder).
    exclude : callable
        Drops files found through globs and folders (e.g. earlier outputs of the batch).

    Returns
    -------
    list of str
        Without duplicates (the first occurrence is kept).

    Raises
    ------
    InputError
        An unreadable list file, a glob matching nothing, a folder without rasters.
    """
    found: list[str] = []
    for item in items:
        if item.startswith("@"):
            list_path = item[1:]
            try:
                with open(list_path, encoding="utf-8") as handle:
                    lines = [line.strip() for line in handle]
            except OSError as exc:
                raise InputError(f"{item}: cannot read the list ({exc.strerror})") from None
            base = os.path.dirname(list_path)
            entries = [line if os.path.isabs(line) or not is_local(line)
                       else os.path.join(base, line)
                       for line in lines if line and not line.startswith("#")]
            found.extend(expand_inputs(entries, exclude))
        elif any(ch in item for ch in "*?[") and is_local(item):
            matches = sorted(glob.glob(item))
            if not matches:
                raise InputError(f"{item}: matches no file")
            for match in matches:
                if os.path.isdir(match):
                    found.extend(_folder_rasters(match, exclude))
                elif not exclude(match):
                    found.append(match)
        elif is_local(item) and os.path.isdir(item):
            rasters = _folder_rasters(item, exclude)
            if not rasters:
                raise InputError(f"{item}: no rasters ({', '.join(RASTER_EXTENSIONS)}) in folder")
            found.extend(rasters)
        else:
            found.append(item)
    seen: set[str] = set()
    unique = []
    folders: dict[str, str] = {}
    for path in found:
        ident = real_path(path, folders) if is_local(path) else path
        if ident not in seen:
            seen.add(ident)
            unique.append(path)
    return unique


def real_path(path: str, folders: dict[str, str]) -> str:
    """``os.path.realpath(path)``, each folder resolved once (in ``folders``: a batch names
    thousands of files in few folders, and resolving a path costs a call per component)."""
    folder, name = os.path.split(os.path.abspath(path))
    real = folders.get(folder)
    if real is None:
        real = folders[folder] = os.path.realpath(folder)
    joined = os.path.join(real, name)
    if name in ("", ".", "..") or os.path.islink(joined):
        return os.path.realpath(path)
    return joined


def _folder_rasters(folder: str, exclude: Callable[[str], bool]) -> list[str]:
    with os.scandir(folder) as entries:  # the file type from the listing: no stat per file
        names = sorted(entry.name for entry in entries
                       if entry.name.lower().endswith(RASTER_EXTENSIONS)
                       and not entry.name.startswith(".") and entry.is_file())
    paths = [os.path.join(folder, name) for name in names]
    return [path for path in paths if not exclude(path)]


#: Dataset metadata every output of ours carries (see :class:`~obscurance.planning.OutputPlan`).
OUR_OUTPUT_TAGS = ("OBSCURANCE_VERSION", "OBSCURANCE_INPUT")


def is_our_output(path: str) -> bool:
    """Whether ``path`` is an output of obscurance (of any product, whatever its name): it
    carries our dataset metadata. False for anything that cannot be opened."""
    import rasterio
    from rasterio.errors import RasterioError

    from .reading import GDAL_ENV

    if is_local(path) and not os.path.isfile(path):
        return False
    try:
        with rasterio.Env(**GDAL_ENV), rasterio.open(path) as src:
            tags = src.tags()
    except (RasterioError, OSError, ValueError):
        return False
    return all(tag in tags for tag in OUR_OUTPUT_TAGS)


#: Threads describing a batch's inputs (GDAL opens files without the GIL).
DESCRIBE_THREADS = 4


def describe_inputs(paths: list[str], band: int = 1,
                    nodata: float | tuple[float, ...] | None = None,
                    crs_wkt: str | None = None, threads: int | None = None
                    ) -> list[DemInfo | str | None]:
    """Describe each of ``paths`` (one open per file, on a few threads): its
    :class:`~obscurance.io.reading.DemInfo`, None for an output of ours
    (:func:`is_our_output`), or why it cannot be read (an :class:`InputError`'s message).

    Parameters
    ----------
    band, nodata, crs_wkt :
        As for :func:`~obscurance.io.reading.describe_unless` (``crs_wkt``: ``--crs``
        checked once).
    threads : int, optional
        Default :data:`DESCRIBE_THREADS`, at most one per 64 files.
    """
    from concurrent.futures import ThreadPoolExecutor

    from .reading import describe_unless

    def ours(tags: dict[str, str]) -> bool:
        return all(tag in tags for tag in OUR_OUTPUT_TAGS)

    def describe(path: str) -> DemInfo | str | None:
        try:
            return describe_unless(path, ours, band, nodata, crs_wkt)
        except InputError as exc:
            return str(exc)

    workers = max(1, min(DESCRIBE_THREADS if threads is None else threads, len(paths) // 64))
    if workers == 1:
        return [describe(path) for path in paths]
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="describe") as pool:
        return list(pool.map(describe, paths, chunksize=16))


def ensure_output_folder(folder: str) -> None:
    """Create ``folder`` (and its parents) if missing; refuse a file or an unwritable folder."""
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise OutputError(f"{folder}: is not a folder")
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot create the output folder ({exc.strerror})") from None
    if not os.access(folder, os.W_OK):
        raise OutputError(f"{folder}: output folder is not writable")


def output_paths(inputs: list[str], out_dir: str, suffix: str) -> list[str]:
    """Output path of each input: ``out_dir/NAME{suffix}.tif``.

    Raises
    ------
    OutputError
        A suffix that would leave ``out_dir``, two inputs with one output name (compared
        case-insensitively, for case-insensitive file systems), an output that is an input.
    """
    if os.sep in suffix or "/" in suffix or (os.altsep and os.altsep in suffix):
        raise ParameterError(f"--suffix {suffix!r}: must not contain a path separator")
    folder = os.path.realpath(out_dir)
    by_name: dict[str, str] = {}
    paths = []
    folders: dict[str, str] = {}
    sources = {real_path(p, folders) for p in inputs if not p.startswith("/vsi")}
    inodes = {_inode(p) for p in inputs if not p.startswith("/vsi")} - {None}
    for path in inputs:
        stem = os.path.splitext(os.path.basename(path.rstrip("/")))[0]
        name = f"{stem}{suffix}.tif"
        out = os.path.join(out_dir, name)
        real = real_path(out, folders)
        if name in ("", ".", "..") or os.path.dirname(real) != folder:
            raise OutputError(f"{path}: its output {out} would be outside {out_dir}")
        other = by_name.get(name.lower())
        if other is not None:
            raise OutputError(f"{other} and {path} would both be written to {out} "
                              "(rename one, or run them in separate batches)")
        if real in sources or (_inode(out) or False) in inodes:
            raise OutputError(f"{path}: its output {out} is an input (use another --out-dir "
                              "or --suffix)")
        by_name[name.lower()] = path
        paths.append(out)
    return paths


def _inode(path: str) -> tuple[int, int] | None:
    """(device, inode) of an existing file (hard links share it), else None."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino
