"""The Processing provider ``obscurance``: its algorithms and its setting (the executable).

Importable without a QGIS interface, so a headless script can register it::

    from obscurance_qgis.provider import ObscuranceProvider
    QgsApplication.processingRegistry().addProvider(ObscuranceProvider())
"""

import os

from qgis.core import QgsProcessingProvider
from qgis.PyQt.QtGui import QIcon

from .algorithms import BatchAlgorithm, ObscuranceAlgorithm, ReliefAlgorithm, SkyAlgorithm
from .config import CONFIG, EXECUTABLE_SETTING, processing_config

_HERE = os.path.dirname(__file__)


class ObscuranceProvider(QgsProcessingProvider):
    """Obscurance relief shading (A. V. Smal, "Illumination model for landscapes") as
    Processing algorithms that run the ``obscurance`` command line."""

    def id(self):  # noqa: A003 - QGIS's name
        return "obscurance"

    def name(self):
        return "Obscurance"

    def longName(self):  # noqa: N802
        return f"Obscurance {CONFIG.get('version', '')} (relief shading of DEMs)".replace("  ", " ")

    def icon(self):
        return QIcon(os.path.join(_HERE, "icon.svg"))

    def svgIconPath(self):  # noqa: N802
        return os.path.join(_HERE, "icon.svg")

    def versionInfo(self):  # noqa: N802
        return CONFIG.get("version", "")

    def supportedOutputRasterLayerExtensions(self):  # noqa: N802
        return ["tif", "tiff"]

    def defaultRasterFileExtension(self):  # noqa: N802
        return "tif"

    def load(self):
        config, setting = processing_config()
        if config is not None:
            config.settingIcons[self.name()] = self.icon()
            config.addSetting(setting(
                self.name(), EXECUTABLE_SETTING, "obscurance executable",
                CONFIG.get("executable") or "", valuetype=setting.FILE,
                placeholder="empty: the one recorded by `obscurance qgis-plugin`, else PATH"))
            config.readSettings()
        self.refreshAlgorithms()
        return True

    def unload(self):
        config, _ = processing_config()
        if config is not None and EXECUTABLE_SETTING in config.settings:
            config.removeSetting(EXECUTABLE_SETTING)

    def loadAlgorithms(self):  # noqa: N802
        for algorithm in (ObscuranceAlgorithm(), ReliefAlgorithm(), SkyAlgorithm(),
                          BatchAlgorithm()):
            self.addAlgorithm(algorithm)
