"""Run the ``obscurance`` command line for an algorithm: stream its progress and report, stop
it on Cancel, turn its error into one message. Pure Python (no QGIS), so it is testable alone.
"""

import os
import queue
import re
import signal
import subprocess
import threading

_PROGRESS = re.compile(r"^PROGRESS (\d+) (\d+)\s*$")
#: A status line of the command (e.g. that its kernels compile, once): ``NOTICE <text>``.
_NOTICE = re.compile(r"^NOTICE (.*?)\s*$")
#: Variables of QGIS's own Python and GDAL/PROJ that must not leak into the command's (its
#: rasterio/pyproj wheels bring their own data; QGIS's Windows/macOS builds set these).
_FOREIGN_VARIABLES = ("PYTHONHOME", "PYTHONPATH", "PYTHONSTARTUP", "GDAL_DATA", "GDAL_DRIVER_PATH",
                      "PROJ_LIB", "PROJ_DATA")
#: How long a cancelled command may take to clean up (it removes its temporary output on
#: SIGTERM within about 2 s) before it is killed.
STOP_GRACE_SECONDS = 10.0


class CommandFailed(Exception):
    """The command exited with an error; ``message`` is its one-line error."""

    def __init__(self, message, status):
        super().__init__(message)
        self.message = message
        self.status = status


class CommandCancelled(Exception):
    """The run was cancelled and the command stopped."""


def command_environment(environ=None):
    """``environ`` (default: this process's) without QGIS's Python and GDAL/PROJ variables."""
    env = dict(os.environ if environ is None else environ)
    for name in _FOREIGN_VARIABLES:
        env.pop(name, None)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def error_message(lines, status):
    """The command's one-line error from its output ``lines``: the last ``Error: ...`` line
    (click's form, for our errors and for usage errors), else the last line."""
    for line in reversed(lines):
        if line.startswith("Error: "):
            return line[len("Error: "):].strip()
    for line in reversed(lines):
        if line.strip():
            return line.strip()
    return f"obscurance exited with status {status}"


def _stop(process):
    """SIGTERM (the command removes its temporary file and exits), then kill if it hangs."""
    if process.poll() is not None:
        return
    if os.name == "nt":
        process.terminate()
    else:
        process.send_signal(signal.SIGTERM)
    try:
        process.wait(STOP_GRACE_SECONDS)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def run_command(args, on_progress, on_line, is_cancelled, poll_seconds=0.1, on_notice=None):
    """Run ``args`` to completion, calling ``on_progress(done, total)`` for each ``PROGRESS``
    line, ``on_notice(text)`` (default ``on_line``) for each ``NOTICE <text>`` line and
    ``on_line(text)`` for every other line of its output (stdout and stderr).

    Raises
    ------
    CommandCancelled
        ``is_cancelled()`` became true: the command was stopped (SIGTERM, then kill).
    CommandFailed
        The command exited with a non-zero status.
    """
    creationflags = getattr(subprocess, "CREATE_NO_WINDOW", 0) if os.name == "nt" else 0
    process = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, env=command_environment(),
                               encoding="utf-8", errors="replace", bufsize=1,
                               creationflags=creationflags)
    lines = queue.Queue()

    def read():
        for text in process.stdout:
            lines.put(text.rstrip("\r\n"))
        lines.put(None)

    reader = threading.Thread(target=read, name="obscurance-output", daemon=True)
    reader.start()
    seen = []
    cancelled = False
    finished = False
    while not finished:
        if not cancelled and is_cancelled():
            cancelled = True
            _stop(process)
        try:
            text = lines.get(timeout=poll_seconds)
        except queue.Empty:
            continue
        if text is None:
            finished = True
            continue
        match = _PROGRESS.match(text)
        notice = None if match else _NOTICE.match(text)
        if match:
            on_progress(int(match.group(1)), int(match.group(2)))
        elif notice:
            seen.append(notice.group(1))
            (on_notice or on_line)(notice.group(1))
        else:
            seen.append(text)
            on_line(text)
    status = process.wait()
    reader.join(timeout=1.0)
    process.stdout.close()
    if cancelled:
        raise CommandCancelled()
    if status != 0:
        raise CommandFailed(error_message(seen, status), status)

