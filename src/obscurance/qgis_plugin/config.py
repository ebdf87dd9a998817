"""What ``obscurance qgis-plugin`` recorded in ``obscurance.json``: the executable, the
version, and the command line's options (choices, defaults, help) when it wrote the plugin."""

import json
import os

with open(os.path.join(os.path.dirname(__file__), "obscurance.json"), encoding="utf-8") as _f:
    CONFIG = json.load(_f)


def option(command, flag):
    """The recorded description of ``flag`` (e.g. ``--method``) of ``command`` (``run``,
    ``relief``, ``batch``): a dict with ``default``, ``choices``, ``help``, ``is_flag``."""
    return CONFIG["commands"][command]["options"][flag]
