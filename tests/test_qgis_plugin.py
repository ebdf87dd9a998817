"""``obscurance qgis-plugin`` and what the plugin relies on, without QGIS: the files it writes,
``--progress-format lines``, and the plugin's command runner (pure Python)."""

from __future__ import annotations

import json
import sys
import time
import zipfile

import pytest
from click.testing import CliRunner

from obscurance.cli import main
from obscurance.qgis_plugin.runner import (CommandCancelled, CommandFailed, command_environment,
                                           error_message, run_command)


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_writes_the_folder_and_refuses_to_clobber_it(tmp_path):
    assert invoke("qgis-plugin").exit_code == 2
    done = invoke("qgis-plugin", tmp_path)
    assert done.exit_code == 0, done.output
    folder = tmp_path / "obscurance_qgis"
    names = {p.name for p in folder.iterdir()}
    assert {"__init__.py", "metadata.txt", "provider.py", "algorithms.py", "runner.py",
            "icon.png", "obscurance.json"} <= names
    (folder / "stale.txt").write_text("from an older plugin")
    again = invoke("qgis-plugin", tmp_path)
    assert again.exit_code == 1 and "exists" in again.output and "--overwrite" in again.output
    assert (folder / "stale.txt").exists()
    replaced = invoke("qgis-plugin", tmp_path, "--overwrite")
    assert replaced.exit_code == 0, replaced.output
    assert not (folder / "stale.txt").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["obscurance_qgis"]  # no staging left


def test_zip_holds_the_folder(tmp_path):
    done = invoke("qgis-plugin", tmp_path / "dir", "--zip", tmp_path / "plugin.zip")
    assert done.exit_code == 0, done.output
    with zipfile.ZipFile(tmp_path / "plugin.zip") as archive:
        assert archive.testzip() is None
        files = {n.split("/", 1)[1]: archive.read(n) for n in archive.namelist()
                 if not n.endswith("/")}
    folder = tmp_path / "dir" / "obscurance_qgis"
    assert files == {p.name: p.read_bytes() for p in folder.iterdir()}
    assert invoke("qgis-plugin", "--zip", tmp_path / "plugin.zip").exit_code == 1
    wrong = invoke("qgis-plugin", "--zip", tmp_path / "plugin.tar")
    assert wrong.exit_code == 1 and ".zip" in wrong.output
    missing = invoke("qgis-plugin", tmp_path / "x", "--executable", tmp_path / "nothing")
    assert missing.exit_code == 1 and "no such file" in missing.output
    assert not (tmp_path / "x").exists()


def test_records_the_cli_options_and_executable(tmp_path):
    fake = tmp_path / "my-obscurance"
    fake.write_text("#!/bin/sh\n")
    assert invoke("qgis-plugin", tmp_path, "--executable", fake).exit_code == 0
    recorded = json.loads((tmp_path / "obscurance_qgis" / "obscurance.json").read_text())
    assert recorded["executable"] == str(fake.resolve())
    for name in ("run", "relief", "batch"):
        options = recorded["commands"][name]["options"]
        for param in main.commands[name].params:
            flag = max((o for o in param.opts if o.startswith("--")), key=len, default=None)
            if flag is None or getattr(param, "hidden", False):
                continue
            assert options[flag]["help"] == (param.help or "")
            if isinstance(param.default, (str, int, float, bool)) and not param.multiple:
                assert options[flag]["default"] == param.default, flag
            else:
                assert options[flag]["default"] is None, flag
    assert recorded["commands"]["run"]["options"]["--method"]["choices"] == \
        list(next(p for p in main.commands["run"].params if p.name == "method").type.choices)


def test_progress_lines(tmp_path, dem_path):
    done = CliRunner().invoke(main, ["run", str(dem_path), str(tmp_path / "o.tif"), "-q",
                                     "--block-size", "64", "--progress-format", "lines"])
    assert done.exit_code == 0, done.output
    lines = [line.split() for line in done.stderr.splitlines()]
    assert lines and all(word == "PROGRESS" for word, _, _ in lines)
    counts = [(int(d), int(t)) for _, d, t in lines]
    total = counts[0][1]
    assert total >= 12  # 203 x 317 px in 64 px windows: about 4 x 5
    assert counts == [(i, total) for i in range(1, total + 1)]
    plain = CliRunner().invoke(main, ["run", str(dem_path), str(tmp_path / "p.tif"), "-q"])
    assert plain.exit_code == 0 and "PROGRESS" not in plain.output


SCRIPT = """
import signal, sys, time
signal.signal(signal.SIGTERM, lambda *a: (print("stopped cleanly", flush=True), sys.exit(3)))
print("obscurance 0: starting", flush=True)
for i in range(1, 4):
    print(f"PROGRESS {i} 3", file=sys.stderr, flush=True)
if sys.argv[1] == "fail":
    print("Usage: obscurance run", file=sys.stderr)
    print("Error: --piece-size: cannot read 'x'", file=sys.stderr, flush=True)
    sys.exit(2)
if sys.argv[1] == "hang":
    time.sleep(60)
"""


def _run(mode, cancel_after=None):
    progress, lines = [], []

    def cancelled():
        return cancel_after is not None and len(progress) >= cancel_after

    run_command([sys.executable, "-c", SCRIPT, mode], lambda d, t: progress.append((d, t)),
                lines.append, cancelled, poll_seconds=0.02)
    return progress, lines


def test_runner_streams_progress_and_lines():
    progress, lines = _run("ok")
    assert progress == [(1, 3), (2, 3), (3, 3)]
    assert lines == ["obscurance 0: starting"]


def test_runner_turns_an_error_into_its_message():
    with pytest.raises(CommandFailed) as failed:
        _run("fail")
    assert failed.value.message == "--piece-size: cannot read 'x'" and failed.value.status == 2
    assert error_message(["Traceback", "boom", ""], 1) == "boom"
    assert error_message([], 7) == "obscurance exited with status 7"


def test_runner_stops_the_command_on_cancel():
    started = time.monotonic()
    lines = []
    with pytest.raises(CommandCancelled):
        run_command([sys.executable, "-c", SCRIPT, "hang"], lambda d, t: None, lines.append,
                    lambda: time.monotonic() - started > 0.5, poll_seconds=0.02)
    assert time.monotonic() - started < 5.0
    assert "stopped cleanly" in lines  # SIGTERM, so the command could clean up


def test_runner_environment_drops_qgis_python_and_gdal_variables():
    env = command_environment({"PATH": "/bin", "PYTHONHOME": "/qgis", "PYTHONPATH": "/qgis/py",
                               "GDAL_DATA": "/qgis/gdal", "PROJ_LIB": "/qgis/proj", "HOME": "/h"})
    assert env == {"PATH": "/bin", "HOME": "/h", "PYTHONUNBUFFERED": "1"}


def test_records_the_registered_methods_for_the_algorithms_help(tmp_path):
    """The plugin's method list (choices and the help's summaries) is the registry's."""
    from obscurance.resolvers import method_entries

    assert invoke("qgis-plugin", tmp_path, "--no-warm-up").exit_code == 0
    recorded = json.loads((tmp_path / "obscurance_qgis" / "obscurance.json").read_text())
    assert [m["name"] for m in recorded["methods"]] == \
        recorded["commands"]["run"]["options"]["--method"]["choices"] == \
        ["multiscale", "spline", "horizon"]
    assert [m["summary"] for m in recorded["methods"]] == [e.summary for e in method_entries()]
