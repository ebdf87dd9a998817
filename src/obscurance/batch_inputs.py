"""Batch inputs and the output folder: which files a batch's INPUTS name."""

from __future__ import annotations

import glob
import os
from collections.abc import Callable, Iterable

from .errors import InputError, OutputError
from .reading import is_local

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
    for path in found:
        ident = os.path.realpath(path) if is_local(path) else path
        if ident not in seen:
            seen.add(ident)
            unique.append(path)
    return unique


def _folder_rasters(folder: str, exclude: Callable[[str], bool]) -> list[str]:
    names = sorted(name for name in os.listdir(folder)
                   if name.lower().endswith(RASTER_EXTENSIONS) and not name.startswith("."))
    paths = [os.path.join(folder, name) for name in names]
    return [path for path in paths if os.path.isfile(path) and not exclude(path)]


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
