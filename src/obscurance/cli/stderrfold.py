"""Only our one line on stderr: what GDAL, libtiff or other C libraries print on the process's
file descriptor 2 during a command (``_tiffWriteProc: No space left on device.``, once per
failed write) is held back, and folded into our error when the command fails.

:func:`folded_stderr` points descriptor 2 at a temporary file for the command's duration and
Python's ``sys.stderr`` (our report, progress and errors) at a copy of the original
descriptor, so our own lines reach the terminal at once. When the command ends:

* successfully: what was held back is written out, as it would have been;
* with an error (a :class:`click.ClickException`): its distinct lines are folded into the
  error's message (``...; GDAL: _tiffWriteProc: No space left on device``) unless the message
  already says as much, and nothing else is printed.

Only a real process's stderr is redirected (not click's test runner's, nor a stream that has
no descriptor).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator

import click

#: At most this many characters of held-back text are folded into an error message.
MAX_FOLDED = 200


def held_lines(text: str) -> list[str]:
    """The distinct non-empty lines of ``text``, in order, without trailing full stops."""
    seen: list[str] = []
    for line in text.splitlines():
        line = line.strip().rstrip(".")
        if line and line not in seen:
            seen.append(line)
    return seen


def fold_into(message: str, held: str) -> str:
    """``message`` with the held-back lines ``held`` folded in where they add something."""
    lines = [line for line in held_lines(held) if line.lower() not in message.lower()]
    if not lines:
        return message
    extra = "; ".join(lines)
    if len(extra) > MAX_FOLDED:
        extra = extra[:MAX_FOLDED - 3] + "..."
    return f"{message} (GDAL: {extra})"


def _real_stderr_fd() -> int | None:
    """Descriptor 2 if ``sys.stderr`` writes to it, else None (a test runner's stream)."""
    try:
        return 2 if sys.stderr is not None and sys.stderr.fileno() == 2 else None
    except (AttributeError, OSError, ValueError):
        return None


@contextlib.contextmanager
def folded_stderr() -> Iterator[None]:
    """Hold back what C libraries write on descriptor 2 while the block runs (see the module
    docstring)."""
    if _real_stderr_fd() is None:
        yield
        return
    try:
        sys.stderr.flush()
        saved = os.dup(2)
        capture = tempfile.TemporaryFile()
    except OSError:  # no descriptors left, no temporary folder: print as before
        yield
        return
    original = sys.stderr
    ours = open(saved, "w", buffering=1, encoding=getattr(original, "encoding", None) or "utf-8",
                errors="backslashreplace", closefd=False)
    os.dup2(capture.fileno(), 2)
    sys.stderr = ours
    failed: click.ClickException | None = None
    try:
        yield
    except click.ClickException as exc:
        failed = exc
        raise
    finally:
        with contextlib.suppress(OSError, ValueError):
            ours.flush()
        os.dup2(saved, 2)
        sys.stderr = original
        os.close(saved)
        capture.seek(0)
        held = capture.read().decode("utf-8", "backslashreplace")
        capture.close()
        if failed is not None and not isinstance(failed, click.UsageError):
            failed.message = fold_into(failed.message, held)  # type: ignore[misc]
        elif held and failed is None:
            original.write(held)
            original.flush()
