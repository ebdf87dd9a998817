"""Render the QGIS dialog of ``obscurance:relief`` to docs/img/qgis_dialog.png (README).

Needs QGIS's Python and an X server (Xvfb)::

    obscurance qgis-plugin /tmp/qgis-plugins --overwrite
    xvfb-run -a -s "-screen 0 1280x1024x24" /usr/bin/python3 docs/make_qgis_dialog.py \\
        /tmp/qgis-plugins docs/img/qgis_dialog.png
"""

import os
import sys
from pathlib import Path

from qgis.core import QgsApplication, QgsProject, QgsRasterLayer


def main(plugins_dir: str, png: str, algorithm_id: str = "obscurance:relief") -> None:
    app = QgsApplication([], True)
    app.initQgis()
    sys.path += [os.path.join(QgsApplication.pkgDataPath(), "python"),
                 os.path.join(QgsApplication.pkgDataPath(), "python", "plugins")]
    from processing.core.Processing import Processing

    Processing.initialize()
    sys.path.insert(0, plugins_dir)
    from obscurance_qgis.provider import ObscuranceProvider
    from processing.gui.AlgorithmDialog import AlgorithmDialog

    registry = QgsApplication.processingRegistry()
    registry.addProvider(ObscuranceProvider())
    dem = Path(__file__).resolve().parents[1] / "sample_dems" / "jacksboro.tif"
    QgsProject.instance().addMapLayer(QgsRasterLayer(str(dem), "jacksboro"))
    dialog = AlgorithmDialog(registry.createAlgorithmById(algorithm_id))
    dialog.resize(1040, 760)
    dialog.show()
    for _ in range(20):
        app.processEvents()
    dialog.grab().save(png)
    print(f"wrote {png}")
    dialog.close()
    dialog.deleteLater()
    app.processEvents()


if __name__ == "__main__":
    main(*sys.argv[1:])
    sys.stdout.flush()
    os._exit(0)  # QGIS's own exit can crash at teardown
