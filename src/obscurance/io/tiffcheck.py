"""Checking that a GeoTIFF we wrote is whole, from its first directory alone.

GDAL reports a failed write (a full disk) during its compression threads or its flush on
closing only on its own stderr, and closing succeeds. :func:`missing_block` reads the size and
the block offsets and byte counts of the file's first image directory (classic TIFF or
BigTIFF) straight from the file, with no GDAL dataset opened (opening one through rasterio
also builds its CRS: about 1 ms, more than the rest of writing a small output).
"""

from __future__ import annotations

import os
import struct

_IMAGE_WIDTH, _IMAGE_LENGTH = 256, 257
_STRIP_OFFSETS, _STRIP_BYTE_COUNTS = 273, 279
_TILE_WIDTH, _TILE_OFFSETS, _TILE_BYTE_COUNTS = 322, 324, 325
_WANTED = {_IMAGE_WIDTH, _IMAGE_LENGTH, _STRIP_OFFSETS, _STRIP_BYTE_COUNTS, _TILE_WIDTH,
           _TILE_OFFSETS, _TILE_BYTE_COUNTS}
#: TIFF field types: struct code and size of the integer ones.
_TYPES = {1: ("B", 1), 3: ("H", 2), 4: ("I", 4), 16: ("Q", 8)}


class TiffError(OSError):
    """The file is not a TIFF whose first directory can be read."""


def _read(handle, offset: int, size: int) -> bytes:
    handle.seek(offset)
    data = handle.read(size)
    if len(data) != size:
        raise TiffError("the written file is truncated")
    return data


def first_directory(path: str) -> dict[int, tuple[int, ...]]:
    """The integer fields of ``path``'s first image directory that tell its extent and where
    its blocks are: tag -> values.

    Raises
    ------
    TiffError
        Not a TIFF, or truncated.
    """
    with open(path, "rb") as handle:
        head = _read(handle, 0, 16 if os.path.getsize(path) >= 16 else 8)
        order = {b"II": "<", b"MM": ">"}.get(head[:2])
        if order is None:
            raise TiffError("the written file is not a TIFF")
        version = struct.unpack(order + "H", head[2:4])[0]
        if version == 42:
            offset = struct.unpack(order + "I", head[4:8])[0]
            entries_code, count_code, entry, inline = "H", "I", 12, 4
        elif version == 43 and len(head) == 16:
            offset = struct.unpack(order + "Q", head[8:16])[0]
            entries_code, count_code, entry, inline = "Q", "Q", 20, 8
        else:
            raise TiffError("the written file is not a TIFF")
        entries_size = struct.calcsize(entries_code)
        (entries,) = struct.unpack(order + entries_code, _read(handle, offset, entries_size))
        table = _read(handle, offset + entries_size, entries * entry)
        count_size = struct.calcsize(count_code)
        fields: dict[int, tuple[int, ...]] = {}
        for number in range(entries):
            raw = table[number * entry:(number + 1) * entry]
            tag, kind = struct.unpack(order + "HH", raw[:4])
            if tag not in _WANTED or kind not in _TYPES:
                continue
            (count,) = struct.unpack(order + count_code, raw[4:4 + count_size])
            code, size = _TYPES[kind]
            value = raw[4 + count_size:]
            data = (value[:count * size] if count * size <= inline else
                    _read(handle, struct.unpack(order + count_code, value)[0], count * size))
            fields[tag] = struct.unpack(f"{order}{count}{code}", data)
    return fields


def missing_block(path: str, width: int, height: int, sparse: bool = False) -> str | None:
    """Why the TIFF at ``path`` is not a whole ``width`` x ``height`` image (its first
    directory's size, a block not written or lying past the end of the file), or None.

    ``sparse``: blocks left out (offset and byte count 0: nodata only, ``SPARSE_OK``) are
    allowed.

    Raises
    ------
    TiffError
        Not a TIFF, or truncated.
    """
    size = os.path.getsize(path)
    fields = first_directory(path)
    shape = (fields.get(_IMAGE_WIDTH, (0,))[0], fields.get(_IMAGE_LENGTH, (0,))[0])
    if shape != (width, height):
        return f"the written file is {shape[0]} x {shape[1]} px"
    offsets = fields.get(_TILE_OFFSETS) or fields.get(_STRIP_OFFSETS)
    counts = fields.get(_TILE_BYTE_COUNTS) or fields.get(_STRIP_BYTE_COUNTS)
    if not offsets or not counts or len(offsets) != len(counts):
        return "the written file has no blocks"
    tile_width = fields.get(_TILE_WIDTH, (0,))[0]
    across = -(-width // tile_width) if _TILE_OFFSETS in fields and tile_width else 1
    for number, (offset, length) in enumerate(zip(offsets, counts)):
        missing = not offset or not length
        if (missing and not sparse) or (not missing and offset + length > size):
            return (f"block (row {number // across}, column {number % across}) was not "
                    "written")
    return None
