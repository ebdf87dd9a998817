"""Every fenced code block of README.md and docs/*.md runs as written, or says why it is not run.

A block is not run when the line before its fence is ``<!-- not run: REASON -->`` (a reason
is required). Otherwise a ``python`` block runs as a script and an ``sh`` block's commands
run one by one (lines, and ``&&`` chains), from a folder holding the repository's
``sample_dems/``: ``obscurance ...`` and ``rio ...`` through this environment's
executables; the set-up steps of the install commands (a virtual environment, ``pip
install``, ``python -m pytest``) are what ``.ci/run`` does and are not repeated here. Any
other block or command fails this test: mark it.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>```+|~~~+)(?P<info>[^\n`]*)\n(?P<body>.*?)^(?P=indent)(?P=fence)[ \t]*$",
                    re.S | re.M)
_NOT_RUN = re.compile(r"<!--\s*not run:\s*(?P<reason>[^>]*?)\s*-->\s*$")
#: set-up steps of the install commands: what .ci/run does in a fresh environment
_SET_UP = re.compile(r"^(python3? -m venv |\. \S+/bin/activate$|source \S+/bin/activate$|"
                     r"pip install |python3? -m pip install |python3? -m pytest)")
_RUNS = ("obscurance", "rio")


def _blocks():
    """(page, line, language, body, reason not run or None) of every fenced block."""
    found = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for match in _FENCE.finditer(text):
            line = text.count("\n", 0, match.start()) + 1
            before = text[:match.start()].rstrip("\n").rsplit("\n", 1)[-1].strip()
            marker = _NOT_RUN.search(before)
            language = match.group("info").strip().split(" ")[0].lower()
            found.append((page, line, language, match.group("body"),
                          marker.group("reason") if marker else None))
    return found


BLOCKS = _blocks()


def _id(block) -> str:
    page, line = block[0], block[1]
    return f"{page.relative_to(REPO)}:{line}"


def _workdir(tmp_path: Path) -> Path:
    (tmp_path / "sample_dems").symlink_to(REPO / "sample_dems")
    return tmp_path


def _environment() -> dict[str, str]:
    bin_dir = str(Path(sys.executable).parent)
    return {**os.environ, "PATH": bin_dir + os.pathsep + os.environ.get("PATH", "")}


def _commands(body: str) -> list[str]:
    """The commands of an sh block: one per line or ``&&`` part; continuation lines joined."""
    commands = []
    for line in body.replace("\\\n", " ").splitlines():
        line = line.split(" #", 1)[0].strip()
        if not line or line.startswith("#"):
            continue
        commands.extend(part.strip() for part in line.split("&&") if part.strip())
    return commands


def test_every_block_is_run_or_says_why_not():
    assert BLOCKS, "no code blocks found"
    for block in BLOCKS:
        page, line, language, body, reason = block
        if reason is not None:
            assert reason, f"{_id(block)}: 'not run' needs a reason"
            continue
        assert language in ("sh", "bash", "python"), \
            f"{_id(block)}: a ```{language} block is neither run nor marked <!-- not run: ... -->"
        if language != "python":
            for command in _commands(body):
                assert _SET_UP.match(command) or command.split()[0] in _RUNS, \
                    f"{_id(block)}: {command!r} is not run by the tests: mark the block"


def test_indented_code_blocks_are_not_used():
    """Code goes in fenced blocks (the test above sees them): no block indented by four
    spaces after a blank line, outside lists and fences."""
    for page in PAGES:
        text = _FENCE.sub("", page.read_text(encoding="utf-8"))
        previous = ""
        for number, line in enumerate(text.splitlines(), 1):
            if line.startswith("    ") and line.strip() and previous == "":
                pytest.fail(f"{page.relative_to(REPO)}: an indented code block near line "
                            f"{number}: use a fenced block")
            if line.strip() == "" or not line.startswith(" "):
                previous = "" if line.strip() == "" else (
                    "list" if re.match(r"^\s*([*-]|\d+\.) ", line) else "text")
            if re.match(r"^\s*([*-]|\d+\.) ", line):
                previous = "list"


@pytest.mark.parametrize("block", [b for b in BLOCKS if b[4] is None and b[2] == "python"],
                         ids=_id)
def test_python_blocks_run(tmp_path, block):
    done = subprocess.run([sys.executable, "-c", block[3]], cwd=_workdir(tmp_path),
                          capture_output=True, text=True, timeout=600, env=_environment())
    assert done.returncode == 0, f"{_id(block)}\n{done.stderr}"


@pytest.mark.parametrize("block", [b for b in BLOCKS if b[4] is None
                                   and b[2] in ("sh", "bash")
                                   and any(c.split()[0] in _RUNS for c in _commands(b[3]))],
                         ids=_id)
def test_sh_blocks_run(tmp_path, block):
    work = _workdir(tmp_path)
    for command in _commands(block[3]):
        if command.split()[0] not in _RUNS:
            continue
        done = subprocess.run(shlex.split(command), cwd=work, capture_output=True, text=True,
                              timeout=600, env=_environment())
        assert done.returncode == 0, f"{_id(block)}: {command}\n{done.stderr}"
        assert "Traceback" not in done.stderr, f"{_id(block)}: {command}\n{done.stderr}"


def test_the_install_commands_run_the_main_job_on_the_samples():
    """The README's first command installs and runs the main job (run and batch) on
    sample_dems/; the second installs the test tools and runs the tests."""
    readme = [b for b in BLOCKS if b[0].name == "README.md" and b[2] == "sh" and b[4] is None]
    first, second = (" && ".join(_commands(b[3])) for b in readme[:2])
    assert first.startswith("python3 -m venv .venv-run") and "pip install ." in first
    assert "obscurance run sample_dems/" in first and "obscurance batch sample_dems/" in first
    assert "obscurance warm-up" in first
    assert second.startswith("python3 -m venv .venv-test") and "python -m pytest" in second
