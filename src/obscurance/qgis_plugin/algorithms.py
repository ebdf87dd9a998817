"""The Processing algorithms ``obscurance:obscurance``, ``obscurance:relief``,
``obscurance:sky`` and ``obscurance:batch``: each runs the ``obscurance`` executable (``run``,
``relief``, ``sky``, ``batch``).

Parameters mirror the command line's options. Their choices and defaults are the command
line's, as recorded in ``obscurance.json`` when the plugin was written; a parameter left unset,
or at the command line's default, passes no option, so the command line's own default applies.
"""

import os
import re
import shlex
import xml.etree.ElementTree as ET

from qgis.core import (QgsProcessing, QgsProcessingAlgorithm, QgsProcessingContext,
                       QgsProcessingException, QgsProcessingLayerPostProcessorInterface,
                       QgsProcessingOutputRasterLayer, QgsProcessingParameterBand,
                       QgsProcessingParameterBoolean, QgsProcessingParameterDefinition,
                       QgsProcessingParameterEnum, QgsProcessingParameterFolderDestination,
                       QgsProcessingParameterMultipleLayers, QgsProcessingParameterNumber,
                       QgsProcessingParameterRasterDestination,
                       QgsProcessingParameterRasterLayer, QgsProcessingParameterString,
                       QgsRasterLayer)
from qgis.PyQt.QtGui import QIcon

from .config import CONFIG, executable_candidates, find_executable, option
from .runner import CommandCancelled, CommandFailed, run_command

_HERE = os.path.dirname(__file__)
PAPER = "A. V. Smal, \u201cIllumination model for landscapes\u201d"


def methods_help():
    """The methods as the command line registers them (recorded in obscurance.json), one
    clause each, for the algorithms' help."""
    return "; ".join(f"<b>{m['name']}</b>: {m['summary']}" for m in CONFIG.get("methods", []))


class CliOption:
    """One option of the command line as a Processing parameter.

    ``kind`` is ``text`` (a string with its unit, as on the command line: ``500m``), ``int``,
    ``float``, ``choice``, ``flag`` or ``lights`` (repeatable ``--light``, ``;``-separated).
    """

    def __init__(self, name, flag, kind, label, advanced=False, minimum=None):
        self.name, self.flag, self.kind, self.label = name, flag, kind, label
        self.advanced, self.minimum = advanced, minimum

    def choices(self, command):
        """The enum's entries; a choice without a default starts with a "default" entry."""
        recorded = option(command, self.flag)
        if recorded["default"] is None:
            return [f"default: {recorded['default_text'] or 'as the command line'}"] + \
                recorded["choices"]
        return list(recorded["choices"])

    def parameter(self, command):
        """The Processing parameter for this option of ``command``."""
        recorded = option(command, self.flag)
        default = recorded["default"]
        label = self.label
        text = recorded["default_text"]
        if default is None and self.kind not in ("choice", "flag") and text:
            # the CLI's own words (the whole of them in the tooltip's help)
            label += f"; unset: {text if len(text) <= 32 else 'as the command line'}"
        if self.kind == "choice":
            choices = self.choices(command)
            index = 0 if default is None else choices.index(default)
            param = QgsProcessingParameterEnum(self.name, label, choices,
                                               defaultValue=index)
        elif self.kind == "flag":
            param = QgsProcessingParameterBoolean(self.name, label,
                                                  defaultValue=bool(default))
        elif self.kind in ("int", "float"):
            number = (QgsProcessingParameterNumber.Integer if self.kind == "int"
                      else QgsProcessingParameterNumber.Double)
            param = QgsProcessingParameterNumber(self.name, label, number,
                                                 defaultValue=default,
                                                 optional=default is None)
            if self.minimum is not None:
                param.setMinimum(self.minimum)
        else:
            param = QgsProcessingParameterString(self.name, label, defaultValue=None,
                                                 optional=True)
        param.setHelp(recorded["help"])
        if self.advanced:
            param.setFlags(param.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        return param

    def arguments(self, algorithm, command, parameters, context):
        """The command-line arguments for the parameter's value: none when it is unset or
        the command line's default."""
        recorded = option(command, self.flag)
        default = recorded["default"]
        if self.kind == "choice":
            index = algorithm.parameterAsEnum(parameters, self.name, context)
            choices = self.choices(command)
            if default is None and index == 0:
                return []
            value = choices[index]
            return [] if value == default else [self.flag, value]
        if self.kind == "flag":
            value = algorithm.parameterAsBoolean(parameters, self.name, context)
            return [self.flag] if value and not default else []
        if self.kind in ("int", "float"):
            if parameters.get(self.name) in (None, ""):
                return []
            value = (algorithm.parameterAsInt if self.kind == "int"
                     else algorithm.parameterAsDouble)(parameters, self.name, context)
            return [] if value == default else [self.flag, repr(value)]
        text = (algorithm.parameterAsString(parameters, self.name, context) or "").strip()
        if self.kind == "lights":  # "315,45; 45, 30, 0.5": one --light each, spaces dropped
            lights = ("".join(light.split()) for light in re.split(r"[;\n]", text))
            return [arg for light in lights if light for arg in (self.flag, light)]
        return [self.flag, text] if text else []


METHOD_OPTIONS = [
    CliOption("METHOD", "--method", "choice", "Method"),
    CliOption("PIECE_SIZE", "--piece-size", "text",
              "Piece size (32px, 500m, 1600ft, 0.01deg; number: pixels)"),
    CliOption("OFFSET", "--offset", "text",
              "Offset C (-2m; number: vertical unit)"),
    CliOption("DECAY", "--decay", "text",
              "Decay rate k (0.05/m, 0.015/ft; number: per vertical unit)"),
    CliOption("DIRECTIONS", "--directions", "int", "Horizon: directions",
              minimum=1),
    CliOption("RADIUS", "--radius", "text",
              "Horizon: search radius (100m, 64px; number: pixels)"),
    CliOption("Z_UNIT", "--z-unit", "choice", "Vertical unit of the DEM"),
    CliOption("Z_FACTOR", "--z-factor", "float",
              "Z factor (vertical exaggeration: heights multiplied before anything)",
              minimum=0.0),
]
RELIEF_OPTIONS = [
    CliOption("LIGHTS", "--light", "lights",
              "Lights: AZIMUTH,ALTITUDE[,INTENSITY] in degrees (several: a; b)"),
    CliOption("MULTIDIRECTIONAL", "--multidirectional", "flag",
              "Multidirectional (gdaldem's: azimuths 225, 270, 315, 360 weighted by aspect)"),
    CliOption("AMBIENT", "--ambient", "float", "Ambient weight (of W)",
              minimum=0.0),
    CliOption("DIFFUSE", "--diffuse", "float", "Diffuse weight (of direct light)",
              minimum=0.0),
    CliOption("SHADOWS", "--shadows", "flag", "Cast shadows"),
    CliOption("SHADOW_LENGTH", "--shadow-length", "text",
              "Shadow length (2km, 500m, 100px; number: pixels)"),
    CliOption("SUN_SIZE", "--sun-size", "float",
              "Soft shadows: sun disc diameter (degrees; 0: hard shadows)", minimum=0.0),
    CliOption("SKY", "--sky", "choice", "Sky lighting the ambient term"),
]
SKY_OPTIONS = [
    CliOption("MODEL", "--model", "choice", "Sky model"),
    CliOption("SUN", "--sun", "text", "Clear sky's sun: AZIMUTH,ALTITUDE in degrees"),
    CliOption("DIRECTIONS", "--directions", "int", "Horizon: directions", minimum=1),
    CliOption("RADIUS", "--radius", "text", "Horizon: search radius (100m; number: pixels)"),
    CliOption("Z_UNIT", "--z-unit", "choice", "Vertical unit of the DEM"),
]
OUTPUT_OPTIONS = [
    CliOption("DTYPE", "--dtype", "choice", "Output data type"),
    CliOption("JOBS", "--jobs", "int", "Workers", minimum=1),
    CliOption("MEMORY_LIMIT", "--memory-limit", "text", "Working memory (e.g. 512MB, 2GB)",
              advanced=True),
    CliOption("BLOCK_SIZE", "--block-size", "int", "Processing window edge (pixels)",
              advanced=True, minimum=16),
    CliOption("COG", "--cog", "flag", "Write a Cloud-Optimized GeoTIFF", advanced=True),
    CliOption("OVERVIEWS", "--overviews", "flag", "Build internal overviews", advanced=True),
]


class StyleOnLoad(QgsProcessingLayerPostProcessorInterface):
    """Applies the ``.qml`` style the command wrote (and the mosaic's stretch for a VRT) to
    the layer Processing loads when the algorithm ran from the toolbox."""

    #: Processing keeps only a C++ pointer to the post-processor: keep the Python objects.
    _alive = []

    def __init__(self, qml, minimum=None, maximum=None):
        super().__init__()
        self.qml, self.minimum, self.maximum = qml, minimum, maximum

    @classmethod
    def attach(cls, context, layer_path, qml, minimum=None, maximum=None):
        if not context.willLoadLayerOnCompletion(layer_path) or not os.path.exists(qml):
            return
        processor = cls(qml, minimum, maximum)
        cls._alive.append(processor)
        context.layerToLoadOnCompletionDetails(layer_path).setPostProcessor(processor)

    def postProcessLayer(self, layer, context, feedback):  # noqa: N802 - QGIS's name
        message, ok = layer.loadNamedStyle(self.qml)
        if not ok:
            feedback.reportError(f"could not apply the style {self.qml}: {message}")
            return
        if self.minimum is not None and layer.renderer() is not None:
            contrast = layer.renderer().contrastEnhancement()
            if contrast is not None:
                contrast.setMinimumValue(self.minimum)
                contrast.setMaximumValue(self.maximum)
        layer.triggerRepaint()


class CliAlgorithm(QgsProcessingAlgorithm):
    """An algorithm that runs one command of the ``obscurance`` executable."""

    command = ""
    options = ()
    help_text = ""

    def createInstance(self):  # noqa: N802 - QGIS's names from here on
        return type(self)()

    def icon(self):
        return QIcon(os.path.join(_HERE, "icon.svg"))

    def svgIconPath(self):
        return os.path.join(_HERE, "icon.svg")

    def shortHelpString(self):
        method = option(self.command, "--method")["default"]
        return (self.help_text + f"<p>Default method: {method}. Runs <code>obscurance "
                f"{self.command}</code> (obscurance {CONFIG.get('version', '')}); every "
                "parameter's help is the command line's.</p>")

    def add_options(self):
        for cli_option in self.options:
            self.addParameter(cli_option.parameter(self.command))

    def option_arguments(self, parameters, context):
        self.check_method_parameters(parameters, context)
        return [arg for cli_option in self.options
                for arg in cli_option.arguments(self, self.command, parameters, context)]

    def check_method_parameters(self, parameters, context):
        """Refuse a parameter the chosen method does not use, naming the parameter (as the
        command line refuses its option)."""
        users = CONFIG.get("method_option_users", {})
        by_name = {cli_option.name: cli_option for cli_option in self.options}
        method_option = by_name.get("METHOD")
        if method_option is None:
            return
        method = option(self.command, "--method")["default"]
        if parameters.get("METHOD") not in (None, ""):
            index = self.parameterAsEnum(parameters, "METHOD", context)
            choices = method_option.choices(self.command)
            if not choices[index].startswith("default:"):
                method = choices[index]
        for cli_option in self.options:
            takers = users.get(cli_option.flag)
            if not takers or method in takers:
                continue
            if cli_option.arguments(self, self.command, parameters, context):
                raise QgsProcessingException(
                    f"{cli_option.label} ({cli_option.name}) is used by method "
                    f"{' or '.join(takers)} only, not by method {method}: clear it, or set "
                    f"Method (METHOD) to {' or '.join(takers)}")

    def raster_path(self, layer, name):
        """The file (GDAL dataset name) of the raster layer ``layer``."""
        if layer is None:
            raise QgsProcessingException(f"{name}: not a raster layer or file")
        if layer.providerType() != "gdal":
            raise QgsProcessingException(
                f"{layer.name()}: obscurance reads GDAL rasters (files); this layer comes "
                f"from the {layer.providerType()!r} provider")
        return layer.source()

    def execute(self, arguments, feedback):
        """Run ``obscurance`` with ``arguments``; progress, log, Cancel and errors to QGIS."""
        executable = find_executable()
        if executable is None:
            tried = ", ".join(c for c in executable_candidates() if c) or "nothing"
            raise QgsProcessingException(
                "the obscurance executable was not found (tried: " + tried + "); install "
                "obscurance, or set its path in Settings > Options > Processing > Providers "
                "> Obscurance")
        args = [executable, self.command, *arguments, "--progress-format", "lines"]
        feedback.pushCommandInfo(" ".join(shlex.quote(arg) for arg in args))

        def progress(done, total):
            feedback.setProgress(100.0 * done / max(total, 1))

        def notice(text):  # e.g. the kernels compile (once): shown while the bar waits
            feedback.setProgressText(text)
            feedback.pushInfo(text)

        try:
            run_command(args, progress, feedback.pushConsoleInfo, feedback.isCanceled,
                        on_notice=notice)
        except CommandCancelled:
            raise QgsProcessingException(
                "cancelled: obscurance was stopped and wrote no output") from None
        except CommandFailed as exc:
            raise QgsProcessingException(exc.message) from None
        except OSError as exc:
            raise QgsProcessingException(f"cannot run {executable}: {exc}") from None


class _SingleRasterAlgorithm(CliAlgorithm):
    """``obscurance run`` / ``obscurance relief``: one DEM to one GeoTIFF."""

    output_label = ""

    def initAlgorithm(self, config=None):
        self.addParameter(QgsProcessingParameterRasterLayer("INPUT", "DEM"))
        band = QgsProcessingParameterBand("BAND", "Band", option(self.command, "--band")["default"],
                                          "INPUT", optional=True)
        band.setHelp(option(self.command, "--band")["help"])
        self.addParameter(band)
        self.add_options()
        self.addParameter(QgsProcessingParameterRasterDestination("OUTPUT", self.output_label))

    def processAlgorithm(self, parameters, context, feedback):
        layer = self.parameterAsRasterLayer(parameters, "INPUT", context)
        source = self.raster_path(layer, "INPUT")
        output = self.parameterAsOutputLayer(parameters, "OUTPUT", context)
        if os.path.splitext(output)[1].lower() not in (".tif", ".tiff"):
            raise QgsProcessingException(f"OUTPUT must be a GeoTIFF (.tif): {output}")
        band = (self.parameterAsInt(parameters, "BAND", context)
                if parameters.get("BAND") is not None else None)
        arguments = [source, output]
        if band and band != option(self.command, "--band")["default"]:
            arguments += ["--band", str(band)]
        arguments += self.option_arguments(parameters, context)
        self.execute(arguments + ["--qml", "--overwrite"], feedback)
        StyleOnLoad.attach(context, output, os.path.splitext(output)[0] + ".qml")
        return {"OUTPUT": output}


class ObscuranceAlgorithm(_SingleRasterAlgorithm):
    command = "run"
    options = METHOD_OPTIONS + OUTPUT_OPTIONS
    output_label = "Obscurance"
    help_text = (
        "<p>The obscurance W of a DEM, after " + PAPER + ": the cosine-weighted average "
        "of \u03c1(L) = 1 \u2212 exp(\u2212kL) over the hemisphere around the surface "
        "normal, L the distance to the terrain in each direction. 1 is open, 0 closed: "
        "valleys and pits darken, an ambient-occlusion-like relief shading for maps.</p>"
        "<p>" + methods_help() + ". The output has the DEM's grid, CRS and geotransform, "
        "with band statistics; it loads grey, stretched, with multiply blending.</p>")

    def name(self):
        return "obscurance"

    def displayName(self):  # noqa: N802
        return "Obscurance (W)"


class ReliefAlgorithm(_SingleRasterAlgorithm):
    command = "relief"
    options = METHOD_OPTIONS + RELIEF_OPTIONS + OUTPUT_OPTIONS
    output_label = "Relief shading"
    help_text = (
        "<p>Relief shading after the illumination model of " + PAPER + ": I = ambient "
        "\u00d7 W + diffuse \u00d7 direct light. W is the obscurance (as the Obscurance "
        "algorithm computes it); the direct light is Lambertian (Horn's gradient in ground "
        "units, like gdaldem hillshade) from one or more lights, or gdaldem's "
        "multidirectional set, optionally with cast shadows. The output has the DEM's grid "
        "and loads grey, stretched, with multiply blending.</p>")

    def name(self):
        return "relief"

    def displayName(self):  # noqa: N802
        return "Relief shading"


class SkyAlgorithm(_SingleRasterAlgorithm):
    command = "sky"
    options = SKY_OPTIONS + OUTPUT_OPTIONS
    output_label = "Sky light"
    help_text = (
        "<p>The sky light S of a DEM: the sky each pixel sees above its horizon and its "
        "tangent plane, weighted by the sky's radiance and the cosine to the surface normal, "
        "relative to a flat open plain under the same sky (open flat ground is 1). Skies: "
        "uniform, the CIE standard overcast sky (brighter towards the zenith) or the CIE "
        "clear sky (brightest around the sun: sun-facing slopes exceed 1). The horizon is "
        "searched as by the horizon method (directions, radius). The output has the DEM's "
        "grid and loads grey, stretched, with multiply blending.</p>")

    def name(self):
        return "sky"

    def displayName(self):  # noqa: N802
        return "Sky light"

    def shortHelpString(self):
        return (self.help_text + f"<p>Runs <code>obscurance sky</code> (obscurance "
                f"{CONFIG.get('version', '')}); every parameter's help is the command "
                "line's.</p>")


class BatchAlgorithm(CliAlgorithm):
    command = "batch"
    options = ([CliOption("PRODUCT", "--product", "choice", "Product"),
                CliOption("MODEL", "--model", "choice", "Sky model (product sky)"),
                CliOption("SUN", "--sun", "text", "Clear sky's sun (product sky)")]
               + METHOD_OPTIONS + RELIEF_OPTIONS + OUTPUT_OPTIONS
               + [CliOption("SUFFIX", "--suffix", "text", "Output name suffix"),
                  CliOption("OVERWRITE", "--overwrite", "flag",
                            "Overwrite existing outputs (else they are skipped)"),
                  CliOption("BAND", "--band", "int", "Band", minimum=1)])
    help_text = (
        "<p>Obscurance (or relief shading) of many adjacent DEM tiles without seams, after "
        + PAPER + ": one output per tile in the output folder. The tiles are read as one "
        "mosaic, so each output (on its tile's grid) uses its neighbours' pixels at the "
        "edges: mosaicking the outputs equals the single-raster algorithm on the mosaic. "
        "Existing outputs are skipped unless Overwrite; a failing tile is reported and the "
        "others go on. VRT writes mosaic.vrt of all outputs in the folder and loads it.</p>"
        "<p>The lighting parameters need Product relief; the sky model and sun, Product "
        "sky.</p>")

    def name(self):
        return "batch"

    def displayName(self):  # noqa: N802
        return "Batch of tiles"

    def initAlgorithm(self, config=None):
        self.addParameter(QgsProcessingParameterMultipleLayers(
            "INPUTS", "DEM tiles (layers or files)", QgsProcessing.TypeRaster))
        self.add_options()
        vrt = QgsProcessingParameterBoolean("VRT", "Write (and load) mosaic.vrt of all outputs",
                                            defaultValue=False)
        vrt.setHelp(option(self.command, "--vrt")["help"])
        self.addParameter(vrt)
        self.addParameter(QgsProcessingParameterFolderDestination("OUTPUT", "Output folder"))
        self.addOutput(QgsProcessingOutputRasterLayer("VRT_LAYER", "Mosaic of the outputs"))

    def processAlgorithm(self, parameters, context, feedback):
        layers = self.parameterAsLayerList(parameters, "INPUTS", context)
        if not layers:
            raise QgsProcessingException("INPUTS: no raster layers or files")
        sources = [self.raster_path(layer, "INPUTS") for layer in layers
                   if isinstance(layer, QgsRasterLayer) or layer is None]
        if len(sources) != len(layers):
            raise QgsProcessingException("INPUTS: only raster layers or files")
        out_dir = self.parameterAsFileOutput(parameters, "OUTPUT", context)
        vrt = (os.path.join(out_dir, "mosaic.vrt")
               if self.parameterAsBoolean(parameters, "VRT", context) else None)
        arguments = [*sources, "--out-dir", out_dir, "--qml"]
        arguments += ["--vrt", vrt] if vrt else []
        self.execute(arguments + self.option_arguments(parameters, context), feedback)
        if vrt:
            self._load_vrt(context, vrt)
        return {"OUTPUT": out_dir, "VRT_LAYER": vrt}

    @staticmethod
    def _load_vrt(context, vrt):
        """Load the mosaic when run from the toolbox, styled as its tiles, stretched over
        all of them."""
        if context.project() is None:
            return
        qmls, lows, highs = [], [], []
        for source in ET.parse(vrt).getroot().iter("SourceFilename"):
            path = source.text or ""
            if source.get("relativeToVRT") == "1":
                path = os.path.join(os.path.dirname(vrt), path)
            qml = os.path.splitext(path)[0] + ".qml"
            if os.path.exists(qml):
                qmls.append(qml)
                ce = ET.parse(qml).getroot().find(".//contrastEnhancement")
                if ce is not None:
                    lows.append(float(ce.findtext("minValue")))
                    highs.append(float(ce.findtext("maxValue")))
        context.addLayerToLoadOnCompletion(vrt, QgsProcessingContext.LayerDetails(
            "Mosaic of the outputs", context.project(), "VRT_LAYER"))
        if qmls:
            StyleOnLoad.attach(context, vrt, qmls[0], min(lows) if lows else None,
                               max(highs) if highs else None)
