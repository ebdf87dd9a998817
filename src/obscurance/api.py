"""The file-to-file Python API: what ``obscurance run`` does, callable from Python.

Example
-------
>>> from obscurance import MethodOptions, WriteOptions, obscurance_file
>>> summary = obscurance_file("dem.tif", "obscurance.tif",
...                           MethodOptions(method="spline", piece_size="500m", decay="0.05/m"),
...                           WriteOptions(dtype="float32", jobs=2))   # doctest: +SKIP
"""

from __future__ import annotations

import os

from .io.outputpaths import check_not_input, check_output_path, same_file
from .planning import (DTYPES, WriteOptions, check_dtype, default_jobs, plan_outputs,
                       resolve_product)
from .io.inputchecks import with_z_factor
from .io.reading import describe_dem
from .io.sideoutputs import sidecar_path, write_preview, write_qml
from .params import MethodOptions, ReliefOptions, Resolution
from .params_sky import SkyOptions
from .errors import OutputError, ParameterError
from .engine.pipeline import ProgressCallback, RunPlan, RunSummary, plan_run, run

__all__ = ["DTYPES", "GEOTIFF_EXTENSIONS", "WriteOptions", "check_dtype", "check_extra_outputs",
           "check_output_extension", "default_jobs", "obscurance_file", "plan_file",
           "relief_file", "run_planned", "sky_file", "write_extra_outputs"]


def plan_file(input_path: str, output_path: str, method: MethodOptions,
              write: WriteOptions, relief: ReliefOptions | None = None,
              sky: SkyOptions | None = None) -> tuple[RunPlan, Resolution]:
    """Check the input, output and parameters and return the plan of a run (nothing written).

    With ``relief``, the product is relief shading (:class:`ReliefMethod` wrapping the W
    method) instead of W; the pipeline treats both alike.

    Raises
    ------
    ObscuranceError
        For any bad input, parameter or output.
    """
    outputs = plan_outputs(write)
    check_output_extension(output_path, write)
    check_output_path(output_path, write.overwrite)
    check_not_input(output_path, [input_path])
    check_extra_outputs(output_path, write, [input_path])
    info = with_z_factor(describe_dem(input_path, band=write.band, nodata=write.nodata,
                                      crs=write.crs),
                         method.z_factor)
    resolution = resolve_product(method, relief, info, sky=sky)
    spec = outputs.spec(output_path, resolution, input_path)
    plan = plan_run(info, resolution.method, spec, block_size=write.block_size,
                    jobs=outputs.jobs, memory_limit=write.memory_limit)
    return plan, resolution


def obscurance_file(input_path: str, output_path: str, method: MethodOptions | None = None,
                    write: WriteOptions | None = None,
                    progress: ProgressCallback | None = None) -> RunSummary:
    """Compute obscurance of a DEM file and write it as a GeoTIFF with the input's grid.

    Parameters
    ----------
    input_path, output_path : str
    method : MethodOptions, optional
        Method and its parameters as text with units; defaults when omitted.
    write : WriteOptions, optional
    progress : callable, optional
        ``progress(done, total)`` after each window.

    Returns
    -------
    RunSummary
    """
    write = write or WriteOptions()
    plan, _ = plan_file(input_path, output_path, method or MethodOptions(), write)
    return run_planned(plan, write, progress)[0]


def relief_file(input_path: str, output_path: str, method: MethodOptions | None = None,
                relief: ReliefOptions | None = None, write: WriteOptions | None = None,
                progress: ProgressCallback | None = None) -> RunSummary:
    """Relief shading (W combined with direct light) of a DEM file, written as a GeoTIFF.

    Parameters
    ----------
    input_path, output_path : str
    method : MethodOptions, optional
        The method giving W.
    relief : ReliefOptions, optional
        Lights, weights and shadows.
    write : WriteOptions, optional
    progress : callable, optional

    Returns
    -------
    RunSummary
    """
    write = write or WriteOptions()
    plan, _ = plan_file(input_path, output_path, method or MethodOptions(), write,
                        relief or ReliefOptions())
    return run_planned(plan, write, progress)[0]


def sky_file(input_path: str, output_path: str, sky: SkyOptions | None = None,
             method: MethodOptions | None = None, write: WriteOptions | None = None,
             progress: ProgressCallback | None = None) -> RunSummary:
    """The sky light S of a DEM file (``obscurance sky``), written as a GeoTIFF.

    Parameters
    ----------
    input_path, output_path : str
    sky : SkyOptions, optional
        The sky model and its sun.
    method : MethodOptions, optional
        The horizon's ``directions``, ``radius``, ``horizon_algorithm`` and ``z_unit``.
    write : WriteOptions, optional
    progress : callable, optional

    Returns
    -------
    RunSummary
    """
    write = write or WriteOptions()
    plan, _ = plan_file(input_path, output_path, method or MethodOptions(), write, None,
                        sky or SkyOptions())
    return run_planned(plan, write, progress)[0]


def run_planned(plan: RunPlan, write: WriteOptions, progress: ProgressCallback | None = None
                ) -> tuple[RunSummary, list[str]]:
    """Run a plan from :func:`plan_file`, then write its side outputs (QML, preview).

    Returns
    -------
    summary : RunSummary
    extras : list of str
        Paths of the side outputs written.
    """
    summary = run(plan, progress)
    return summary, write_extra_outputs(summary, write)


#: File name extensions of a GeoTIFF output (none at all is accepted too, as GDAL does).
GEOTIFF_EXTENSIONS = (".tif", ".tiff")


def check_output_extension(output_path: str, write: WriteOptions) -> None:
    """Refuse an OUTPUT whose extension is not GeoTIFF's and a preview that is not ``.png``.

    Raises
    ------
    ParameterError
    """
    ext = os.path.splitext(output_path)[1].lower()
    if ext and ext not in GEOTIFF_EXTENSIONS:
        hint = (f" (for a PNG quick-look add --preview {output_path})" if ext == ".png"
                else " (convert afterwards with gdal_translate for other formats)")
        raise ParameterError(f"OUTPUT {output_path}: outputs are GeoTIFFs; name it "
                             f"{os.path.splitext(output_path)[0]}.tif{hint}")
    if write.preview and os.path.splitext(write.preview)[1].lower() != ".png":
        raise ParameterError(f"--preview {write.preview}: the preview is a PNG; name it .png")


def check_extra_outputs(output_path: str, write: WriteOptions,
                        inputs: list[str] | tuple[str, ...] = ()) -> None:
    """Refuse existing (without overwrite) or impossible QML / preview paths up front, and
    any that would replace an input."""
    if write.qml:
        qml = sidecar_path(output_path, ".qml")
        if same_file(qml, output_path):
            raise OutputError(f"{output_path}: the QML style would replace the output")
        check_output_path(qml, write.overwrite)
        check_not_input(qml, inputs, "QML style")
    if write.preview:
        if same_file(write.preview, output_path):
            raise OutputError(f"{write.preview}: the preview would replace the output")
        check_output_path(write.preview, write.overwrite)
        check_not_input(write.preview, inputs, "preview")


def write_extra_outputs(summary: RunSummary, write: WriteOptions) -> list[str]:
    """After a run: the QGIS style and the preview PNG, if asked for; returns their paths."""
    written = []
    if write.qml:
        written.append(write_qml(summary.output, summary.statistics, write.overwrite))
    if write.preview:
        write_preview(summary.output, write.preview, write.overwrite)
        written.append(write.preview)
    return written
