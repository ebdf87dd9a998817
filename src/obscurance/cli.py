"""The command line: the ``obscurance`` command group and ``rio obscurance``.

One module per command: :mod:`obscurance.cli_run` (``run``, ``relief``),
:mod:`obscurance.cli_batch` (``batch``), :mod:`obscurance.cli_calibrate` (``calibrate``),
:mod:`obscurance.cli_qgis` (``qgis-plugin``), :mod:`obscurance.cli_warmup` (``warm-up``);
the options they share are in :mod:`obscurance.cli_options`, the option types in
:mod:`obscurance.clitypes`. Each command parses, validates and calls the API.

Errors a user can cause are :class:`~obscurance.errors.ObscuranceError`; they are shown as
one line (``Error: ...``): a bad option value (:class:`~obscurance.errors.ParameterError`) is
a usage error, exit status 2, as click's own; other failures exit with 1. SIGINT and SIGTERM
stop any command at once, leaving no output or temporary file, with exit status 130 / 143.
"""

from __future__ import annotations

import atexit
import gc
import logging
import os
import sys

if "numpy" not in sys.modules:
    # numpy's OpenBLAS starts its threads (one per further core) when it loads, and they
    # spin for about 0.1 s before they sleep: 0.1-0.13 s of CPU time per command (about a
    # tenth of a default run's on a 1000² DEM, measured), taken from our workers when the
    # cores are busy, and from other commands run side by side. No kernel of ours calls
    # BLAS; a user's own setting is kept.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import click  # noqa: E402

from . import __version__  # noqa: E402
from .cli_batch import batch_command  # noqa: E402
from .cli_calibrate import calibrate_command  # noqa: E402
from .cli_qgis import qgis_plugin_command  # noqa: E402
from .cli_run import relief_command, run_command  # noqa: E402
from .cli_warmup import warm_up_command  # noqa: E402
from .signals import exit_status, terminate_as_interrupt  # noqa: E402

__all__ = ["main", "rio_obscurance"]


def _settle_garbage_collector() -> None:
    """The command's process: what is imported stays for its life.

    Frozen, the objects of the modules (numba's alone are hundreds of thousands) are no longer
    traversed by each full collection during the run, nor collected one by one at exit, which
    took about 0.17 s after the output was complete.
    """
    gc.freeze()
    atexit.unregister(gc.freeze)  # once, however often main() runs in one process (tests)
    atexit.register(gc.freeze)


class _Commands(click.Group):
    """The command group; SIGINT and SIGTERM end any command at once (see :meth:`invoke`)."""

    def invoke(self, ctx: click.Context):  # noqa: ANN201 - click's signature
        with terminate_as_interrupt():
            try:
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


@click.group(cls=_Commands, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="obscurance")
def main() -> None:
    """Obscurance relief shading for DEMs (A. V. Smal, "Illumination model for landscapes")."""
    _settle_garbage_collector()
    # GDAL's messages reach Python's logging; unhandled, they would be printed beside our
    # one-line error (e.g. "_tiffWriteProc: No space left on device." for a full disk).
    logging.getLogger("rasterio").addHandler(logging.NullHandler())


main.add_command(run_command)
main.add_command(batch_command)
main.add_command(relief_command)
main.add_command(calibrate_command)
main.add_command(qgis_plugin_command)
main.add_command(warm_up_command)

#: ``rio obscurance``: the same command as ``obscurance run``, as a rasterio CLI plugin.
rio_obscurance = click.Command(
    name="obscurance", callback=run_command.callback, params=run_command.params,
    help=run_command.help, short_help="Obscurance relief shading of a DEM.")
