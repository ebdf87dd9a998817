"""Where the compiled kernels go, that stale ones never load, and what the user is told."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO
from obscurance import kernel_cache
from obscurance.qgis_plugin.runner import run_command

PACKAGE = REPO / "src" / "obscurance"
#: one small kernel: compiles in about a second
SMALL_KERNEL = """
import numpy as np
from obscurance.io._nodata_kernels import mask_nodata
data = np.array([[1.0, -5.0], [np.nan, 2.0]], dtype=np.float32)
ok = np.empty(data.shape, dtype=bool)
mask_nodata(data, True, np.float32(-5.0), ok)
assert ok.tolist() == [[True, False], [False, True]], ok
"""


def _package_copy(tmp_path: Path) -> Path:
    """A copy of the package's sources (no caches), importable from the returned folder."""
    root = tmp_path / "src"
    shutil.copytree(PACKAGE, root / "obscurance",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nb[ic]"))
    return root


def _python(code: str, pythonpath: Path, cache: Path | str, **env: str):
    environ = {**os.environ, "PYTHONPATH": str(pythonpath),
               kernel_cache.CACHE_ENV: str(cache), **env}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=environ, timeout=600)


def test_the_key_covers_every_kernel_module_and_only_those(tmp_path):
    root = _package_copy(tmp_path)
    key = "from obscurance.kernel_cache import cache_key; print(cache_key())"
    names = "from obscurance.kernel_cache import kernel_sources; " \
            "print(' '.join(p.name for p in kernel_sources()))"
    listed = _python(names, root, tmp_path / "c").stdout.split()
    assert {"_horizon_bands.py", "_horizon_kernels.py", "_multiscale_kernels.py",
            "_spline_kernels.py", "_relief_kernels.py", "_nodata_kernels.py",
            "_encoding_kernels.py", "_jit.py"} <= set(listed)
    assert "cli.py" not in listed
    before = _python(key, root, tmp_path / "c").stdout.strip()
    assert before.startswith(_python("import obscurance; print(obscurance.__version__)",
                                     root, tmp_path / "c").stdout.strip() + "-")
    with open(root / "obscurance" / "cli.py", "a") as f:  # not a kernel module
        f.write("\n# an edit\n")
    assert _python(key, root, tmp_path / "c").stdout.strip() == before
    with open(root / "obscurance" / "methods" / "_horizon_bands.py", "a") as f:
        f.write("\n# an edit of an inlined helper's module\n")
    assert _python(key, root, tmp_path / "c").stdout.strip() != before


def test_an_edit_of_another_kernel_module_compiles_again_and_nothing_stale_loads(tmp_path):
    """The small kernel compiles once (a notice), loads silently, and compiles again after an
    edit of a different kernel module: the cache is keyed by all kernel sources."""
    root = _package_copy(tmp_path)
    cache = tmp_path / "cache"
    first = _python(SMALL_KERNEL, root, cache)
    assert first.returncode == 0, first.stderr
    assert first.stderr.count("compiling the numba kernels") == 1, first.stderr
    second = _python(SMALL_KERNEL, root, cache)
    assert second.returncode == 0 and second.stderr == "", second.stderr
    with open(root / "obscurance" / "methods" / "_spline_kernels.py", "a") as f:
        f.write("\n# an edit\n")
    third = _python(SMALL_KERNEL, root, cache)
    assert third.returncode == 0, third.stderr
    assert "compiling the numba kernels" in third.stderr
    assert len(list((cache / "numba").iterdir())) == 2  # one folder per key
    assert not list((root / "obscurance").rglob("*.nb[ic]"))  # nothing beside the sources


def test_nothing_writable_compiles_in_memory_with_one_warning(tmp_path):
    """A read-only install with no writable cache or temporary folder: the command runs."""
    root = _package_copy(tmp_path)
    dem = REPO / "sample_dems" / "synthetic_voids.tif"
    code = ("import sys, tempfile; tempfile.tempdir = '/proc/obscurance-none'\n"
            "from obscurance.cli import main\n"
            f"sys.argv = ['obscurance', 'run', {str(dem)!r}, {str(tmp_path / 'w.tif')!r}, "
            "'--method', 'spline', '--dtype', 'float32', '-q']\n"
            "main()\n")
    done = _python(code, root, "/proc/obscurance-none/cache")
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("obscurance: warning: no writable folder")
    assert (tmp_path / "w.tif").exists()


def test_the_roots_follow_the_platform_and_the_settings(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    roots = kernel_cache.candidate_roots({"HOME": "/home/u"})
    assert roots[0] == ("user", Path("/home/u/.cache/obscurance"))
    assert roots[-1][0] == "temp"
    assert kernel_cache.candidate_roots({"HOME": "/home/u", "XDG_CACHE_HOME": "/x"})[0] == \
        ("user", Path("/x/obscurance"))
    assert kernel_cache.candidate_roots({"NUMBA_CACHE_DIR": "/n"})[0] == \
        ("user", Path("/n/obscurance"))
    assert kernel_cache.candidate_roots({"NUMBA_CACHE_DIR": "/n",
                                         kernel_cache.CACHE_ENV: "/o"})[0] == ("user", Path("/o"))
    monkeypatch.setattr(sys, "platform", "darwin")
    assert kernel_cache.candidate_roots({"HOME": "/Users/u"})[0] == \
        ("user", Path("/Users/u/Library/Caches/obscurance"))
    monkeypatch.setattr(sys, "platform", "win32")
    assert kernel_cache.candidate_roots({"LOCALAPPDATA": "C:/Users/u/AppData/Local"})[0] == \
        ("user", Path("C:/Users/u/AppData/Local/obscurance"))


def test_an_unwritable_user_folder_falls_back_to_a_private_temporary_one(tmp_path, monkeypatch):
    monkeypatch.setattr(kernel_cache.tempfile, "tempdir", str(tmp_path))
    location = kernel_cache.cache_location({kernel_cache.CACHE_ENV: "/proc/obscurance-none"})
    assert location.kind == "temp"
    assert location.folder is not None and location.folder.is_dir()
    assert location.folder.is_relative_to(tmp_path)
    assert location.tried[0] == Path("/proc/obscurance-none/numba") / kernel_cache.cache_key()
    if hasattr(os, "getuid"):  # a folder someone else may write is never used
        shared = tmp_path / f"obscurance-{os.getuid()}"
        shared.chmod(0o777)
        refused = kernel_cache.cache_location({kernel_cache.CACHE_ENV: "/proc/obscurance-none"})
        assert refused.folder is None and refused.kind == "memory"


def test_the_notice_in_lines_reaches_the_plugin_as_a_notice(tmp_path):
    """``--progress-format lines`` writes ``NOTICE <text>``; the plugin's runner hands it to
    ``on_notice``, not to the log of other lines."""
    code = ("import sys; sys.stderr.write('NOTICE compiling the kernels once\\n'); "
            "sys.stderr.write('PROGRESS 1 2\\n'); print('a report line')")
    notices, lines, progress = [], [], []
    run_command([sys.executable, "-c", code], lambda d, t: progress.append((d, t)),
                lines.append, lambda: False, on_notice=notices.append)
    assert notices == ["compiling the kernels once"]
    assert lines == ["a report line"] and progress == [(1, 2)]


def test_the_notice_is_one_line_once_and_quiet_drops_it(monkeypatch):
    said = []
    monkeypatch.setattr(kernel_cache, "notice_writer", said.append)
    monkeypatch.setattr(kernel_cache, "_notice_state",
                        {"quiet": False, "lines": True, "done": False})
    kernel_cache.notify_compiling()
    kernel_cache.notify_compiling()
    assert len(said) == 1 and said[0].startswith("NOTICE compiling the numba kernels once")
    assert "\n" not in said[0]
    monkeypatch.setattr(kernel_cache, "_notice_state",
                        {"quiet": True, "lines": False, "done": False})
    kernel_cache.notify_compiling()
    assert len(said) == 1


@pytest.mark.parametrize("args", [["warm-up"], ["warm-up", "-q"]])
def test_warm_up_says_what_it_did(args):
    from click.testing import CliRunner

    from obscurance.cli import main

    done = CliRunner().invoke(main, args)
    assert done.exit_code == 0, done.output
    if "-q" not in args:
        assert "kernels" in done.output


def test_release_files_agree_with_the_package():
    """One version: CITATION.cff and the QGIS plugin say the package's; the long description
    of the wheel renders on a package index (no relative links or images)."""
    import re

    import obscurance

    citation = (REPO / "CITATION.cff").read_text(encoding="utf-8")
    assert re.search(rf"^version: {re.escape(obscurance.__version__)}$", citation, re.M)
    assert "Illumination model for landscapes" in citation
    assert "MIT License" in (REPO / "LICENSE").read_text(encoding="utf-8")
    description = (REPO / "DESCRIPTION.md").read_text(encoding="utf-8")
    for target in re.findall(r"\]\(([^)]+)\)", description):
        assert re.match(r"https?://", target), target
    pyproject = (REPO / "pyproject.toml").read_text(encoding="utf-8")
    project = pyproject.split("\n[project]\n", 1)[1].split("\n[", 1)[0]
    assert 'dynamic = ["version"]' in project and "\nversion =" not in project
    assert 'version = { attr = "obscurance.__version__" }' in pyproject


def test_a_first_run_compiles_in_stages_then_runs_as_a_warm_one(tmp_path):
    """On an empty cache the command says the notice once, compiles in processes that take
    its place one after another (``exec``: one process at a time), then runs again: its
    report once, the output that of a warm run, nothing compiled by the run itself."""
    dem = REPO / "sample_dems" / "synthetic_voids.tif"
    env = {**os.environ, kernel_cache.CACHE_ENV: str(tmp_path / "cache"),
           "NUMBA_DEBUG_CACHE": "1"}
    env.pop("OBSCURANCE_NO_PRECOMPILE", None)
    args = [sys.executable, "-m", "obscurance", "run", str(dem), "--method", "spline",
            "--overwrite"]
    first = subprocess.run([*args, str(tmp_path / "first.tif")], capture_output=True,
                           text=True, env=env, timeout=900)
    assert first.returncode == 0, first.stderr
    assert first.stderr.count("compiling the numba kernels") == 1, first.stderr
    assert first.stderr.count("obscurance 0.") == 1 and "wrote " in first.stderr
    warm = subprocess.run([*args, str(tmp_path / "warm.tif")], capture_output=True,
                          text=True, env=env, timeout=900)
    assert warm.returncode == 0 and "compiling" not in warm.stderr, warm.stderr
    assert "data saved" not in warm.stdout  # nothing left to compile
    assert (tmp_path / "first.tif").read_bytes() == (tmp_path / "warm.tif").read_bytes()
