"""The README's code blocks run as written (from a folder with the repository's sample DEMs)."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

README = (REPO / "README.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"^```(\w*)\n(.*?)^```", README, flags=re.S | re.M)


def _workdir(tmp_path: Path) -> Path:
    (tmp_path / "sample_dems").symlink_to(REPO / "sample_dems")
    return tmp_path


@pytest.mark.parametrize("index", [i for i, (lang, _) in enumerate(BLOCKS) if lang == "python"])
def test_python_blocks_run(tmp_path, index):
    code = BLOCKS[index][1]
    if re.search(r"^import processing", code, flags=re.M):
        pytest.skip("a QGIS Python console snippet: QGIS runs the provider in tests/test_qgis.py")
    proc = subprocess.run([sys.executable, "-c", code], cwd=_workdir(tmp_path),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr


def _sample_commands() -> list[str]:
    """The ``obscurance`` commands of the sh blocks that work on the committed sample DEMs
    (the set-up steps before them, venv and pip, are what CI runs)."""
    commands = []
    for lang, code in BLOCKS:
        if lang != "sh":
            continue
        for line in code.splitlines():
            for part in line.split("&&"):
                part = part.strip().rstrip("&").strip()
                if part.startswith("obscurance ") and "sample_dems" in part \
                        and "--scheduler" not in part:
                    commands.append(part)
    return commands


def test_the_sample_commands_exist():
    assert len(_sample_commands()) >= 2


@pytest.mark.parametrize("command", _sample_commands())
def test_sh_sample_commands_run(tmp_path, command):
    args = shlex.split(command)
    proc = subprocess.run([sys.executable, "-m", "obscurance", *args[1:]],
                          cwd=_workdir(tmp_path), capture_output=True, text=True, timeout=300,
                          env={**os.environ})
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
