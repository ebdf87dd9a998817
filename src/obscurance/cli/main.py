"""The command line: the ``obscurance`` command group and ``rio obscurance``.

One module per command: :mod:`obscurance.cli.run` (``run``, ``relief``),
:mod:`obscurance.cli.sky` (``sky``), :mod:`obscurance.cli.batch` (``batch``),
:mod:`obscurance.cli.calibrate` (``calibrate``), :mod:`obscurance.cli.qgis` (``qgis-plugin``),
:mod:`obscurance.cli.warmup` (``warm-up``);
the options they share are in :mod:`obscurance.cli.options`, the option types in
:mod:`obscurance.cli.types`. Each command parses, validates and calls the API.

Errors a user can cause are :class:`~obscurance.errors.ObscuranceError`; they are shown as
one line (``Error: ...``): a bad option value (:class:`~obscurance.errors.ParameterError`) is
a usage error, exit status 2, as click's own; other failures exit with 1. SIGINT and SIGTERM
stop any command at once, leaving no output or temporary file, with exit status 130 / 143.
"""

from __future__ import annotations

import atexit
import gc
import importlib
import logging
import os
import sys
import warnings
from collections.abc import Iterator, MutableMapping

if "numpy" not in sys.modules:
    # numpy's OpenBLAS starts its threads (one per further core) when it loads, and they
    # spin for about 0.1 s before they sleep: 0.1-0.13 s of CPU time per command (about a
    # tenth of a default run's on a 1000² DEM, measured), taken from our workers when the
    # cores are busy, and from other commands run side by side. No kernel of ours calls
    # BLAS; a user's own setting is kept.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import click  # noqa: E402

from .. import __version__  # noqa: E402
from ..engine.signals import exit_status, terminate_as_interrupt  # noqa: E402
from .stderrfold import folded_stderr  # noqa: E402

__all__ = ["main", "rio_obscurance"]  # noqa: F822 - made on first use (__getattr__)


def _settle_garbage_collector() -> None:
    """The command's process: what is imported stays for its life.

    Frozen, the objects of the modules (numba's alone are hundreds of thousands) are no longer
    traversed by each full collection during the run, nor collected one by one at exit, which
    took about 0.17 s after the output was complete.
    """
    gc.freeze()
    atexit.unregister(gc.freeze)  # once, however often main() runs in one process (tests)
    atexit.register(gc.freeze)


#: The commands, by name: the module and the name of each, imported when the command is used
#: (``obscurance --version`` loads no command; ``obscurance run`` only ``cli.run``'s modules).
COMMAND_MODULES = {
    "run": ("run", "run_command"),
    "batch": ("batch", "batch_command"),
    "relief": ("run", "relief_command"),
    "sky": ("sky", "sky_command"),
    "calibrate": ("calibrate", "calibrate_command"),
    "qgis-plugin": ("qgis", "qgis_plugin_command"),
    "warm-up": ("warmup", "warm_up_command"),
}


class _LazyCommands(MutableMapping):
    """The group's commands, each imported from its module on first use."""

    def __init__(self, modules: dict[str, tuple[str, str]]) -> None:
        self._modules = dict(modules)
        self._loaded: dict[str, click.Command] = {}

    def __getitem__(self, name: str) -> click.Command:
        if name not in self._loaded:
            if name not in self._modules:
                raise KeyError(name)
            module, attribute = self._modules[name]
            command = getattr(importlib.import_module(f".{module}", __package__), attribute)
            self._loaded[name] = command
        return self._loaded[name]

    def __setitem__(self, name: str, command: click.Command) -> None:
        self._loaded[name] = command

    def __delitem__(self, name: str) -> None:
        found = self._modules.pop(name, None) is not None
        if self._loaded.pop(name, None) is None and not found:
            raise KeyError(name)

    def __iter__(self) -> Iterator[str]:
        return iter(dict.fromkeys([*self._modules, *self._loaded]))

    def __len__(self) -> int:
        return len(set(self._modules) | set(self._loaded))


class _Commands(click.Group):
    """The command group; SIGINT and SIGTERM end any command at once (see :meth:`invoke`)."""

    _from_command_line = False

    def main(self, args=None, *more, **options):  # noqa: ANN001, ANN002, ANN003, ANN201
        """As click's; notes whether the arguments are this process's own (``args`` None:
        ``sys.argv``), which lets a first run start the process again after compiling
        (:func:`obscurance.cli.options.compile_kernels_first`)."""
        self._from_command_line = args is None
        try:
            return super().main(args, *more, **options)
        finally:
            self._from_command_line = False

    def invoke(self, ctx: click.Context):  # noqa: ANN201 - click's signature
        if self._from_command_line:
            ctx.meta["obscurance.command_line"] = True  # cli.options.COMMAND_LINE
        with terminate_as_interrupt():
            try:
                with folded_stderr():
                    return super().invoke(ctx)
            except KeyboardInterrupt as exc:  # Interrupted: cleanup has run on the way here
                status = exit_status(exc)
        name = "SIGTERM" if status == 143 else "SIGINT" if status == 130 else "a signal"
        click.echo(f"Interrupted ({name}): no partial output left", err=True)
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        # Worker threads may still be inside a long compiled kernel; their results are not
        # wanted, and waiting for them would hold the exit back: end the process now.
        os._exit(status)


@click.group(cls=_Commands, commands=_LazyCommands(COMMAND_MODULES),
             context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="obscurance")
def main() -> None:
    """Obscurance relief shading for DEMs (A. V. Smal, "Illumination model for landscapes")."""
    _settle_garbage_collector()
    quiet_gdal()


def quiet_gdal() -> None:
    """GDAL's messages reach Python's logging, and rasterio warns when a raster has no
    geotransform; unhandled, they would be printed beside our one-line error (which says
    what is wrong with the input: no CRS, no geotransform, truncated). Called when a command
    runs (``--version`` loads no rasterio)."""
    logging.getLogger("rasterio").addHandler(logging.NullHandler())
    from rasterio.errors import NotGeoreferencedWarning

    warnings.filterwarnings("ignore", category=NotGeoreferencedWarning)


class _RioCommand(click.Command):
    """``rio obscurance``: GDAL quietened and C libraries' messages folded into the error, as
    for ``obscurance``."""

    def invoke(self, ctx: click.Context):  # noqa: ANN201 - click's signature
        quiet_gdal()
        with folded_stderr():
            return super().invoke(ctx)




def __getattr__(name: str) -> click.Command:
    """``rio_obscurance`` (``rio obscurance``: the same command as ``obscurance run``, as a
    rasterio CLI plugin), made when rasterio's CLI first asks for it."""
    if name != "rio_obscurance":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    run_command = main.commands["run"]
    command = _RioCommand(
        name="obscurance", callback=run_command.callback, params=run_command.params,
        help=run_command.help, short_help="Obscurance relief shading of a DEM.",
        context_settings={"help_option_names": ["-h", "--help"]})
    globals()["rio_obscurance"] = command
    return command
