"""The Processing provider ``obscurance``: its algorithms and its setting (the executable).

Importable without a QGIS interface, so a headless script can register it::

    from obscurance_qgis.provider import ObscuranceProvider
    QgsApplication.processingRegistry().addProvider(ObscuranceProvider())
"""

import os
import shutil

from qgis.core import QgsProcessingProvider
from qgis.PyQt.QtGui import QIcon

from .algorithms import BatchAlgorithm, ObscuranceAlgorithm, ReliefAlgorithm, SkyAlgorithm
from .config import CONFIG

#: The Processing setting (Settings > Options > Processing > Providers > Obscurance).
EXECUTABLE_SETTING = "OBSCURANCE_EXECUTABLE"
_HERE = os.path.dirname(__file__)


def _processing_config():
    """Processing's ProcessingConfig and Setting, or (None, None) outside the Processing
    plugin (a bare ``QgsApplication`` without ``processing`` importable)."""
    try:
        from processing.core.ProcessingConfig import ProcessingConfig, Setting
    except ImportError:
        return None, None
    return ProcessingConfig, Setting


def _is_executable(path):
    return bool(path) and os.path.isfile(path) and os.access(path, os.X_OK)


def executable_candidates():
    """Where to look for ``obscurance``, in order: the provider's setting, the path recorded
    when ``obscurance qgis-plugin`` wrote this plugin, ``obscurance`` on PATH."""
    config, _ = _processing_config()
    setting = (config.getSetting(EXECUTABLE_SETTING) if config is not None else None) or ""
    on_path = shutil.which("obscurance") or ""
    return [str(setting).strip(), CONFIG.get("executable") or "", on_path]


def find_executable():
    """The first existing ``obscurance`` of :func:`executable_candidates`, or None."""
    for candidate in executable_candidates():
        if _is_executable(candidate):
            return candidate
    return None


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
        config, setting = _processing_config()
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
        config, _ = _processing_config()
        if config is not None and EXECUTABLE_SETTING in config.settings:
            config.removeSetting(EXECUTABLE_SETTING)

    def loadAlgorithms(self):  # noqa: N802
        for algorithm in (ObscuranceAlgorithm(), ReliefAlgorithm(), SkyAlgorithm(),
                          BatchAlgorithm()):
            self.addAlgorithm(algorithm)
