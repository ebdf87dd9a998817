"""Writing a GDAL VRT that mosaics the outputs of a batch."""

from __future__ import annotations

import math
import os

from rasterio.windows import Window

from ..encoding import NODATA
from ..errors import OutputError
from .reading import DemInfo
from .outputpaths import remove_quietly, temporary_path


_VRT_TYPES = {"uint8": "Byte", "float32": "Float32"}


def merged_statistics(parts: list[tuple[dict[str, str], int]], cells: int) -> dict[str, str]:
    """GDAL's STATISTICS_* of a mosaic from each output's (tags, pixel count); ``cells`` is
    the mosaic's pixel count. Outputs without statistics (all nodata) add nothing."""
    count = total = total_sq = 0.0
    low, high = math.inf, -math.inf
    for tags, size in parts:
        if not tags or "STATISTICS_MEAN" not in tags:
            continue
        n = float(tags.get("STATISTICS_VALID_PERCENT", 100.0)) / 100.0 * size
        mean, std = float(tags["STATISTICS_MEAN"]), float(tags["STATISTICS_STDDEV"])
        count += n
        total += mean * n
        total_sq += (std * std + mean * mean) * n
        low = min(low, float(tags["STATISTICS_MINIMUM"]))
        high = max(high, float(tags["STATISTICS_MAXIMUM"]))
    if count <= 0:
        return {}
    mean = total / count
    return {"STATISTICS_MINIMUM": f"{low:.10g}", "STATISTICS_MAXIMUM": f"{high:.10g}",
            "STATISTICS_MEAN": f"{mean:.10g}",
            "STATISTICS_STDDEV": f"{max(total_sq / count - mean * mean, 0.0) ** 0.5:.10g}",
            "STATISTICS_VALID_PERCENT": f"{min(100.0, 100.0 * count / max(cells, 1)):.6g}"}


def write_vrt(path: str, grid: DemInfo, outputs: list[tuple[str, Window]], dtype: str,
              statistics: dict[str, str] | None = None) -> None:
    """Write a GDAL VRT mosaicking ``outputs`` on ``grid``, atomically.

    Parameters
    ----------
    path : str
        The VRT; replaced if it exists (it only indexes the outputs).
    grid : DemInfo
        The mosaic's size, transform and CRS.
    outputs : list of (str, Window)
        Each output file and its extent as a window of ``grid``; sources are relative to the
        VRT's folder. Where outputs overlap, the first listed wins.
    dtype : str
        The outputs' dtype (``uint8`` or ``float32``).
    statistics : dict, optional
        The band's STATISTICS_* metadata (see :func:`merged_statistics`), which QGIS reads
        to stretch the layer without scanning every tile.
    """
    from xml.sax.saxutils import escape, quoteattr  # (it imports urllib: 30 ms at start-up)

    folder = os.path.dirname(os.path.abspath(path))
    t = grid.transform
    nodata = NODATA[dtype]
    sources = []
    for source, window in reversed(outputs):  # later sources are drawn over earlier ones
        rel = os.path.relpath(os.path.abspath(source), folder)
        w, h = int(window.width), int(window.height)
        sources.append(
            "    <SimpleSource>\n"
            f"      <SourceFilename relativeToVRT=\"1\">{escape(rel)}</SourceFilename>\n"
            "      <SourceBand>1</SourceBand>\n"
            f"      <SourceProperties RasterXSize=\"{w}\" RasterYSize=\"{h}\" "
            f"DataType=\"{_VRT_TYPES[dtype]}\" BlockXSize=\"{min(w, 512)}\" "
            f"BlockYSize=\"{min(h, 512)}\"/>\n"
            f"      <SrcRect xOff=\"0\" yOff=\"0\" xSize=\"{w}\" ySize=\"{h}\"/>\n"
            f"      <DstRect xOff=\"{int(window.col_off)}\" yOff=\"{int(window.row_off)}\" "
            f"xSize=\"{w}\" ySize=\"{h}\"/>\n"
            "    </SimpleSource>\n")
    metadata = ""
    if statistics:
        metadata = ("    <Metadata>\n"
                    + "".join(f"      <MDI key={quoteattr(k)}>{escape(v)}</MDI>\n"
                              for k, v in statistics.items())
                    + "    </Metadata>\n")
    xml = (f"<VRTDataset rasterXSize=\"{grid.width}\" rasterYSize=\"{grid.height}\">\n"
           f"  <SRS dataAxisToSRSAxisMapping=\"1,2\">{escape(grid.crs_wkt)}</SRS>\n"
           f"  <GeoTransform>{t.c!r}, {t.a!r}, {t.b!r}, {t.f!r}, {t.d!r}, {t.e!r}</GeoTransform>\n"
           f"  <VRTRasterBand dataType={quoteattr(_VRT_TYPES[dtype])} band=\"1\">\n"
           f"    <NoDataValue>{nodata!r}</NoDataValue>\n"
           "    <ColorInterp>Gray</ColorInterp>\n"
           "    <Description>obscurance</Description>\n"
           + metadata
           + "".join(sources) +
           "  </VRTRasterBand>\n</VRTDataset>\n")
    temp = temporary_path(path)
    try:
        with open(temp, "w", encoding="utf-8") as handle:
            handle.write(xml)
        os.replace(temp, path)
    except OSError as exc:
        remove_quietly(temp)
        raise OutputError(f"{path}: cannot write the VRT ({exc.strerror})") from None
