"""The QGIS plugin: it only registers the Processing provider (the toolbox shows its
algorithms; they also run from the modeler, batch mode and ``processing.run``)."""

from qgis.core import QgsApplication

from .provider import ObscuranceProvider


class ObscurancePlugin:
    """Adds :class:`ObscuranceProvider` to the Processing registry while enabled."""

    def __init__(self, iface):
        self.iface = iface
        self.provider = None

    def initProcessing(self):  # noqa: N802 - QGIS's name (called by qgis_process too)
        if self.provider is None:
            self.provider = ObscuranceProvider()
            QgsApplication.processingRegistry().addProvider(self.provider)

    def initGui(self):  # noqa: N802 - QGIS's name
        self.initProcessing()

    def unload(self):
        if self.provider is not None:
            QgsApplication.processingRegistry().removeProvider(self.provider)
            self.provider = None
