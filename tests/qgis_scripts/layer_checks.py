"""Run by tests/test_qgis.py with QGIS's Python (/usr/bin/python3), never by pytest itself.

    /usr/bin/python3 layer_checks.py SPEC.json RESULT.json

Opens each output of the spec as QGIS does, records what QGIS sees (validity, CRS, extent,
nodata, band statistics, the style of its .qml) and renders it, pixel for pixel, to a PNG.
The test judges what it recorded against rasterio's view of the same file.
"""

import json
import os
import sys
import traceback

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from qgis.core import (QgsApplication, QgsMapRendererSequentialJob,  # noqa: E402
                       QgsMapSettings, QgsRasterBandStats, QgsRasterLayer)
from qgis.PyQt.QtCore import QSize  # noqa: E402
from qgis.PyQt.QtGui import QColor, QPainter  # noqa: E402

SPEC = json.load(open(sys.argv[1]))
RESULT = {"layers": {}}


def describe(name, spec):
    layer = QgsRasterLayer(spec["path"], name)
    record = {"valid": layer.isValid()}
    RESULT["layers"][name] = record
    if not layer.isValid():
        return
    provider = layer.dataProvider()
    extent = layer.extent()
    stats = provider.bandStatistics(1, QgsRasterBandStats.All)
    record.update(
        crs_authid=layer.crs().authid(), crs_wkt=layer.crs().toWkt(),
        extent=[extent.xMinimum(), extent.yMinimum(), extent.xMaximum(), extent.yMaximum()],
        size=[layer.width(), layer.height()], bands=layer.bandCount(),
        has_nodata=provider.sourceHasNoDataValue(1),
        nodata=provider.sourceNoDataValue(1) if provider.sourceHasNoDataValue(1) else None,
        statistics={"minimum": stats.minimumValue, "maximum": stats.maximumValue,
                    "mean": stats.mean, "count": stats.elementCount},
        overviews=provider.hasPyramids())
    message, ok = layer.loadNamedStyle(spec["qml"])
    record.update(style_loaded=ok, style_message=message, renderer=layer.renderer().type(),
                  multiply=layer.blendMode() == QPainter.CompositionMode_Multiply)
    contrast = layer.renderer().contrastEnhancement()
    record.update(stretch=[contrast.minimumValue(), contrast.maximumValue()])
    # render the layer on its own grid: one image pixel per raster pixel, on white
    settings = QgsMapSettings()
    settings.setLayers([layer])
    settings.setDestinationCrs(layer.crs())
    settings.setExtent(extent)
    settings.setOutputSize(QSize(layer.width(), layer.height()))
    settings.setBackgroundColor(QColor(255, 255, 255))
    job = QgsMapRendererSequentialJob(settings)
    job.start()
    job.waitForFinished()
    image = job.renderedImage()
    record.update(rendered_size=[image.width(), image.height()],
                  rendered=image.save(spec["png"], "PNG"))


def main():
    app = QgsApplication([], False)
    app.initQgis()
    for name, spec in SPEC["layers"].items():
        describe(name, spec)


try:
    main()
    RESULT["finished"] = True
except Exception:  # noqa: BLE001 - reported to the test
    RESULT["traceback"] = traceback.format_exc()
with open(sys.argv[2], "w") as f:
    json.dump(RESULT, f, indent=1)
sys.stdout.flush()
os._exit(0)  # QGIS's own exit can crash at teardown headless
