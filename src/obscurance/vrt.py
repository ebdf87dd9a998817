"""Writing a GDAL VRT that mosaics the outputs of a batch."""

from __future__ import annotations

import os

from rasterio.windows import Window

from .encoding import NODATA
from .errors import OutputError
from .reading import DemInfo
from .outputpaths import remove_quietly, temporary_path


_VRT_TYPES = {"uint8": "Byte", "float32": "Float32"}


def write_vrt(path: str, grid: DemInfo, outputs: list[tuple[str, Window]], dtype: str) -> None:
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
    xml = (f"<VRTDataset rasterXSize=\"{grid.width}\" rasterYSize=\"{grid.height}\">\n"
           f"  <SRS dataAxisToSRSAxisMapping=\"1,2\">{escape(grid.crs_wkt)}</SRS>\n"
           f"  <GeoTransform>{t.c!r}, {t.a!r}, {t.b!r}, {t.f!r}, {t.d!r}, {t.e!r}</GeoTransform>\n"
           f"  <VRTRasterBand dataType={quoteattr(_VRT_TYPES[dtype])} band=\"1\">\n"
           f"    <NoDataValue>{nodata!r}</NoDataValue>\n"
           "    <ColorInterp>Gray</ColorInterp>\n"
           "    <Description>obscurance</Description>\n"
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
