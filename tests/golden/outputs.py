"""The default outputs of ``sample_dems/`` and their checksums (``checksums.json``).

Shared by ``tests/test_golden.py`` (which compares) and ``tests/golden/regenerate.py``
(which writes ``checksums.json``, deliberately, after an intended change of a default).
Each output is made by the command line exactly as a user runs it, with no options but
``--quiet`` and ``--jobs 1``/``--jobs 2`` (the output does not depend on the job count):
``obscurance run`` (the default method), ``run --method spline``, ``run --method horizon``
and ``obscurance relief``; the checksum is the sha256 of the output band's bytes (uint8,
row-major) as read back, plus its shape, so nothing but the pixel values counts (not the
metadata, compression or GDAL version).
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_dems"
CHECKSUMS = Path(__file__).resolve().parent / "checksums.json"
REGENERATE = "python tests/golden/regenerate.py"

#: name -> the command line's arguments before INPUT OUTPUT, and after
PRODUCTS = {
    "run": (["run"], []),
    "spline": (["run"], ["--method", "spline"]),
    "horizon": (["run"], ["--method", "horizon"]),
    "relief": (["relief"], []),
}


def sample_dems() -> list[Path]:
    """The committed sample DEMs (every GeoTIFF under sample_dems/), sorted."""
    return sorted(p for p in SAMPLES.rglob("*.tif"))


def key(dem: Path, product: str) -> str:
    return f"{dem.relative_to(SAMPLES).as_posix()}:{product}"


def output_digest(dem: Path, product: str, workdir: Path) -> str:
    """``shape sha256`` of the default byte output of ``product`` for ``dem``."""
    import numpy as np
    import rasterio
    from click.testing import CliRunner

    from obscurance.cli import main

    before, after = PRODUCTS[product]
    out = workdir / f"{dem.stem}_{product}.tif"
    result = CliRunner().invoke(main, [*before, str(dem), str(out), *after, "-q", "--jobs", "2",
                                       "--overwrite"])
    if result.exit_code != 0:
        raise RuntimeError(f"{product} on {dem}: {result.output}")
    with rasterio.open(out) as f:
        band = f.read(1)
    band = np.ascontiguousarray(band, dtype=np.uint8)
    return f"{band.shape[0]}x{band.shape[1]} {hashlib.sha256(band.tobytes()).hexdigest()}"


def compute_all(products=tuple(PRODUCTS)) -> dict[str, str]:
    with tempfile.TemporaryDirectory() as tmp:
        return {key(dem, product): output_digest(dem, product, Path(tmp))
                for dem in sample_dems() for product in products}


def load() -> dict[str, str]:
    return json.loads(CHECKSUMS.read_text())["outputs"]


def save(digests: dict[str, str]) -> None:
    CHECKSUMS.write_text(json.dumps({
        "about": "sha256 of the default byte outputs of sample_dems/ (tests/golden/outputs.py);"
                 f" regenerate deliberately with `{REGENERATE}` and say why in the commit",
        "outputs": dict(sorted(digests.items()))}, indent=1) + "\n")
