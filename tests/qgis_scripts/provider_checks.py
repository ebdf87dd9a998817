"""Run by tests/test_qgis.py with QGIS's Python (/usr/bin/python3), never by pytest itself.

    /usr/bin/python3 provider_checks.py SPEC.json RESULT.json

Installs the plugin zip the way QGIS's "Install from ZIP" does, starts it as QGIS starts a
plugin, then runs the spec's algorithm runs (with the progress they report, their log and
their error), a cancelled run, a run loaded into the project as the toolbox does, and the
executable setting. Writes what it saw to RESULT.json; the test judges it.
"""

import json
import os
import sys
import time
import traceback

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from qgis.core import (QgsApplication, QgsProcessingFeedback, QgsProject,  # noqa: E402
                       QgsRasterLayer, QgsSettings)
from qgis.PyQt.QtGui import QImage, QPainter  # noqa: E402

SPEC = json.load(open(sys.argv[1]))
RESULT = {}


def save():
    with open(sys.argv[2], "w") as f:
        json.dump(RESULT, f, indent=1)


class Feedback(QgsProcessingFeedback):
    """Records progress, log lines and errors; cancels at the first progress if asked."""

    def __init__(self, cancel_at_progress=False):
        super().__init__()
        self.progress, self.console, self.errors, self.commands = [], [], [], []
        self.cancel_at_progress = cancel_at_progress
        self.cancelled_at = None
        self.progressChanged.connect(self._progress)

    def _progress(self, value):
        self.progress.append(value)
        if self.cancel_at_progress and value > 0 and self.cancelled_at is None:
            self.cancelled_at = time.monotonic()
            self.cancel()

    def pushConsoleInfo(self, text):  # noqa: N802
        self.console.append(text)

    def pushCommandInfo(self, text):  # noqa: N802
        self.commands.append(text)

    def reportError(self, text, fatal=False):  # noqa: N802
        self.errors.append(text)


def processes_mentioning(text):
    """Command lines of running processes that contain ``text``."""
    found = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmdline = f.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmdline and "provider_checks.py" not in cmdline:
            found.append(cmdline)
    return found


def run(processing, spec):
    feedback = Feedback(cancel_at_progress=spec.get("cancel", False))
    started = time.monotonic()
    record = {"ok": False, "error": None}
    try:
        record["results"] = {k: str(v) for k, v in
                             processing.run(spec["algorithm"], spec["parameters"],
                                            feedback=feedback).items()}
        record["ok"] = True
    except Exception as exc:  # noqa: BLE001 - the test judges the error
        record["error"] = str(exc)
        record["error_type"] = type(exc).__name__
    ended = time.monotonic()
    record.update(seconds=ended - started, progress=feedback.progress,
                  console=feedback.console, errors=feedback.errors,
                  commands=feedback.commands)
    if feedback.cancelled_at is not None:
        record["stop_seconds"] = ended - feedback.cancelled_at
        record["processes_left"] = processes_mentioning(spec["watch"])
    return record


def relief_model():
    """A model (as the graphical modeler saves it): DEM -> obscurance:relief with shadows."""
    from qgis.core import (QgsProcessingModelAlgorithm, QgsProcessingModelChildAlgorithm,
                           QgsProcessingModelChildParameterSource as Source,
                           QgsProcessingModelOutput, QgsProcessingModelParameter,
                           QgsProcessingParameterRasterLayer)

    model = QgsProcessingModelAlgorithm("relief model", "tests")
    model.addModelParameter(QgsProcessingParameterRasterLayer("DEM", "DEM"),
                            QgsProcessingModelParameter("DEM"))
    child = QgsProcessingModelChildAlgorithm("obscurance:relief")
    child.setChildId("relief")
    child.addParameterSources("INPUT", [Source.fromModelParameter("DEM")])
    child.addParameterSources("SHADOWS", [Source.fromStaticValue(True)])
    output = QgsProcessingModelOutput("shaded", "Shaded relief")
    output.setChildOutputName("OUTPUT")
    output.setChildId("relief")
    child.setModelOutputs({"shaded": output})
    model.addChildAlgorithm(child)
    return model


def main():
    app = QgsApplication([], False)
    app.initQgis()
    # where QGIS's Python finds Processing and the plugin installer
    sys.path += [os.path.join(QgsApplication.pkgDataPath(), "python"),
                 os.path.join(QgsApplication.pkgDataPath(), "python", "plugins")]
    from processing.core.Processing import Processing

    Processing.initialize()
    import processing
    import qgis.utils
    from pyplugin_installer.installer_data import plugins as installed_plugins
    from pyplugin_installer.unzip import unzip

    # "Install from ZIP": QGIS finds <plugin>/metadata.txt in the zip and unzips it into the
    # profile's plugins folder; its installer reads the metadata as for any plugin.
    plugins_dir = SPEC["plugins_dir"]
    os.makedirs(plugins_dir, exist_ok=True)
    unzip(SPEC["zip"], plugins_dir)
    path = os.path.join(plugins_dir, "obscurance_qgis")
    info = installed_plugins.getInstalledPlugin("obscurance_qgis", path, False)
    RESULT["installer"] = {k: info.get(k) for k in (
        "error", "error_details", "name", "description", "about", "author_name",
        "author_email", "code_repository", "version_installed", "icon")}
    RESULT["icon_is_valid"] = bool(info.get("icon")) and not QImage(info["icon"]).isNull()

    # QGIS starts an installed plugin: import it, classFactory(iface), initGui().
    sys.path.insert(0, plugins_dir)
    qgis.utils.plugin_paths = [plugins_dir]
    qgis.utils.updateAvailablePlugins()
    RESULT["available"] = "obscurance_qgis" in qgis.utils.available_plugins
    RESULT["has_processing_provider"] = qgis.utils.pluginMetadata(
        "obscurance_qgis", "hasProcessingProvider")
    RESULT["started"] = qgis.utils.loadPlugin("obscurance_qgis") and \
        qgis.utils.startPlugin("obscurance_qgis")
    registry = QgsApplication.processingRegistry()
    provider = registry.providerById("obscurance")
    RESULT["provider"] = None if provider is None else {
        "name": provider.name(), "algorithms": sorted(a.id() for a in provider.algorithms())}

    # headless registration without the plugin interface
    qgis.utils.unloadPlugin("obscurance_qgis")
    RESULT["unloaded"] = registry.providerById("obscurance") is None
    from obscurance_qgis.provider import ObscuranceProvider

    RESULT["registered_headless"] = registry.addProvider(ObscuranceProvider())

    RESULT["parameters"] = {}
    for algorithm_id in ("obscurance:obscurance", "obscurance:relief", "obscurance:sky",
                         "obscurance:batch"):
        algorithm = registry.algorithmById(algorithm_id)
        RESULT["parameters"][algorithm_id] = {
            "help": algorithm.shortHelpString(),
            "params": {d.name(): {"type": d.type(), "default": d.defaultValue(),
                                  "options": d.options() if d.type() == "enum" else None,
                                  "optional": bool(d.flags() & d.FlagOptional),
                                  "help": d.help()}
                       for d in algorithm.parameterDefinitions()}}
    save()

    RESULT["runs"] = {}
    for name, spec in SPEC["runs"].items():
        RESULT["runs"][name] = run(processing, spec)
        save()

    # in a model of the graphical modeler: obscurance:relief as a child algorithm
    RESULT["model"] = run(processing, {"algorithm": relief_model(),
                                       "parameters": SPEC["model"]["parameters"]})
    save()

    # as the toolbox does: outputs go to the project, loaded with the post-processor's style
    RESULT["loaded"] = {}
    for name, spec in SPEC["load"].items():
        feedback = Feedback()
        before = set(QgsProject.instance().mapLayers())
        results = processing.runAndLoadResults(spec["algorithm"], spec["parameters"],
                                               feedback=feedback)
        layers = [layer for key, layer in QgsProject.instance().mapLayers().items()
                  if key not in before]
        RESULT["loaded"][name] = {
            "results": {k: str(v) for k, v in results.items()}, "errors": feedback.errors,
            "layers": [{"name": layer.name(), "source": layer.source(),
                        "renderer": layer.renderer().type(),
                        "multiply": layer.blendMode() == QPainter.CompositionMode_Multiply,
                        "minimum": layer.renderer().contrastEnhancement().minimumValue(),
                        "maximum": layer.renderer().contrastEnhancement().maximumValue()}
                       for layer in layers if isinstance(layer, QgsRasterLayer)]}
        save()

    # the provider's setting overrides the recorded executable
    from obscurance_qgis.config import EXECUTABLE_SETTING
    from processing.core.ProcessingConfig import ProcessingConfig

    RESULT["setting_default"] = ProcessingConfig.getSetting(EXECUTABLE_SETTING)
    ProcessingConfig.setSettingValue(EXECUTABLE_SETTING, SPEC["fake_executable"])
    RESULT["setting_run"] = run(processing, SPEC["setting_run"])
    # a stale value (the file was removed since it was set) is skipped
    QgsSettings().setValue(f"Processing/Configuration/{EXECUTABLE_SETTING}",
                           "/nonexistent/obscurance")
    ProcessingConfig.readSettings()
    RESULT["missing_setting_run"] = run(processing, SPEC["setting_run"])
    save()


try:
    main()
    RESULT["finished"] = True
except Exception:  # noqa: BLE001 - reported to the test
    RESULT["traceback"] = traceback.format_exc()
save()
sys.stdout.flush()
os._exit(0)  # QGIS's own exit can crash at teardown headless
