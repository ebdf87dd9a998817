"""obscurance_qgis: a QGIS Processing provider that runs the ``obscurance`` command line.

Written by ``obscurance qgis-plugin DIR`` (the files of this folder, plus ``obscurance.json``:
the path of the executable and the command line's options, choices and defaults when the
plugin was written). Nothing here imports QGIS at import time, so ``obscurance`` itself never
needs it; QGIS calls :func:`classFactory`.
"""


def classFactory(iface):  # noqa: N802 - QGIS's name
    """The plugin QGIS loads (``iface`` may be None, as in ``qgis_process``)."""
    from .plugin import ObscurancePlugin

    return ObscurancePlugin(iface)
