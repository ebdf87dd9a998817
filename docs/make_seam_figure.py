"""Render docs/img/seam.png: tile-by-tile `run` leaves seams at tile edges; `batch` does not.

A developer tool (needs matplotlib). From the repository root::

    python docs/make_seam_figure.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from click.testing import CliRunner  # noqa: E402
from rasterio.merge import merge  # noqa: E402

from obscurance.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TILES = sorted((ROOT / "sample_dems" / "synthetic_tiles").glob("tile_*.tif"))
OPTIONS = ["--piece-size", "24px", "--dtype", "float32", "-q", "-j", "1"]


def mosaic(paths: list[Path]) -> np.ndarray:
    data, _ = merge([str(p) for p in paths], nodata=-9999)
    return np.ma.masked_equal(data[0], -9999)


def main_figure() -> None:
    runner = CliRunner()
    with tempfile.TemporaryDirectory() as tmp:
        alone = []
        for tile in TILES:
            out = Path(tmp) / f"alone_{tile.stem}.tif"
            result = runner.invoke(main, ["run", str(tile), str(out), *OPTIONS])
            assert result.exit_code == 0, result.output
            alone.append(out)
        result = runner.invoke(main, ["batch", *map(str, TILES), "--out-dir", f"{tmp}/batch",
                                      *OPTIONS])
        assert result.exit_code == 0, result.output
        separate = mosaic(alone)
        together = mosaic(sorted(Path(tmp, "batch").glob("*.tif")))
    rows, cols = separate.shape
    r0, c0 = 263 - 90, 301 - 90  # around the corner where the four tiles meet
    view = (slice(r0, r0 + 180), slice(c0, c0 + 180))
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.3))
    panels = [(separate[view], "each tile alone (run)"), (together[view], "batch (one mosaic)"),
              (np.abs(separate - together)[view], "|difference|")]
    for ax, (img, title) in zip(axes, panels):
        cmap = "magma" if "difference" in title else "gray"
        ax.imshow(img, cmap=cmap, vmin=0, vmax=1 if cmap == "gray" else 0.3)
        ax.axhline(90 - 0.5, color="tab:red", lw=0.6, ls=":")
        ax.axvline(90 - 0.5, color="tab:red", lw=0.6, ls=":")
        ax.set_title(title)
        ax.set_axis_off()
    fig.suptitle("sample_dems/synthetic_tiles: the dotted lines are tile edges")
    fig.tight_layout()
    out = ROOT / "docs" / "img" / "seam.png"
    fig.savefig(out, dpi=80)
    print(out)


if __name__ == "__main__":
    main_figure()
