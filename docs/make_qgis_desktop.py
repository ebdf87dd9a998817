"""Screenshot of QGIS with the plugin enabled: the Processing Toolbox showing the Obscurance
algorithms and the result of obscurance:relief loaded with its style (docs/img/qgis_desktop.png).

Runs the QGIS desktop application (Debian's `qgis` package) under Xvfb, in a throw-away
profile with the plugin installed and enabled::

    H=$(mktemp -d); P=$H/.local/share/QGIS/QGIS3/profiles/default
    obscurance qgis-plugin $P/python/plugins
    mkdir -p $P/QGIS && printf '[PythonPlugins]\\nobscurance_qgis=true\\n' > $P/QGIS/QGIS3.ini
    env -i HOME=$H PATH=/usr/bin:/bin OBSCURANCE_SHOT=docs/img/qgis_desktop.png \\
        xvfb-run -a -s "-screen 0 1280x1024x24" qgis --nologo --noversioncheck \\
        --code docs/make_qgis_desktop.py
"""

import os
import shutil
from pathlib import Path

import processing
from qgis.core import QgsApplication
from qgis.PyQt.QtCore import QTimer
from qgis.utils import iface, plugins

REPO = Path(os.environ.get("OBSCURANCE_REPO", os.getcwd()))
SHOT = os.environ.get("OBSCURANCE_SHOT", "docs/img/qgis_desktop.png")
OUTPUT = os.path.join(os.environ["HOME"], "jacksboro_relief.tif")


def run_and_show():
    assert QgsApplication.processingRegistry().providerById("obscurance") is not None
    # a copy: QGIS writes .aux.xml statistics beside the rasters it opens
    dem = shutil.copy(REPO / "sample_dems" / "jacksboro.tif", os.environ["HOME"])
    processing.runAndLoadResults("obscurance:relief", {"INPUT": str(dem), "SHADOWS": True,
                                                       "OUTPUT": OUTPUT})
    toolbox = plugins["processing"].toolbox
    toolbox.show()
    toolbox.searchBox.setText("obscurance")
    iface.mainWindow().resize(1280, 800)
    iface.mapCanvas().zoomToFullExtent()
    iface.mapCanvas().refreshAllLayers()
    QTimer.singleShot(4000, save)


def save():
    iface.mainWindow().grab().save(SHOT)
    os._exit(0)


QTimer.singleShot(3000, run_and_show)
