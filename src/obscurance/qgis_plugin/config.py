"""What ``obscurance qgis-plugin`` recorded in ``obscurance.json`` (the executable, the
version, and the command line's options: choices, defaults, help) when it wrote the plugin,
and the executable the algorithms run: the provider's setting, else the recorded one, else PATH."""

import json
import os
import shutil

with open(os.path.join(os.path.dirname(__file__), "obscurance.json"), encoding="utf-8") as _f:
    CONFIG = json.load(_f)


def option(command, flag):
    """The recorded description of ``flag`` (e.g. ``--method``) of ``command`` (``run``,
    ``relief``, ``batch``): a dict with ``default``, ``choices``, ``help``, ``is_flag``."""
    return CONFIG["commands"][command]["options"][flag]


#: The Processing setting (Settings > Options > Processing > Providers > Obscurance).
EXECUTABLE_SETTING = "OBSCURANCE_EXECUTABLE"


def processing_config():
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
    config, _ = processing_config()
    setting = (config.getSetting(EXECUTABLE_SETTING) if config is not None else None) or ""
    on_path = shutil.which("obscurance") or ""
    return [str(setting).strip(), CONFIG.get("executable") or "", on_path]


def find_executable():
    """The first existing ``obscurance`` of :func:`executable_candidates`, or None."""
    for candidate in executable_candidates():
        if _is_executable(candidate):
            return candidate
    return None
