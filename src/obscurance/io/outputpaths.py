"""Output paths: the checks before writing, and the temporary files written beside an output
before it is renamed into place."""

from __future__ import annotations

import os
import uuid

from ..errors import OutputError

#: Suffix of every temporary file beside an output (hidden: its name starts with a dot).
PARTIAL_SUFFIX = ".partial"


def temporary_path(path: str) -> str:
    """A hidden, unique temporary name beside ``path``: ``.NAME.XXXXXXXX.partial``.

    Being in the same folder, it is renamed onto ``path`` atomically (same file system).
    """
    folder, name = os.path.split(os.path.abspath(path))
    return os.path.join(folder, f".{name}.{uuid.uuid4().hex[:8]}{PARTIAL_SUFFIX}")


def remove_quietly(*paths: str) -> None:
    """Delete ``paths`` that exist; errors are ignored (cleanup after a failure)."""
    for path in paths:
        try:
            os.unlink(path)
        except OSError:
            pass


def _is_local(path: str) -> bool:
    return not (path.startswith("/vsi") or "://" in path)


def same_file(a: str, b: str) -> bool:
    """Whether paths ``a`` and ``b`` name one file, however spelt: relative, ``./``, ``..``,
    a symbolic link or a hard link to it."""
    if not (_is_local(a) and _is_local(b)):
        return a == b
    try:
        return os.path.samefile(a, b)
    except OSError:  # one does not exist (yet): compare where they lead
        return os.path.realpath(a) == os.path.realpath(b)


def check_not_input(path: str, inputs: tuple[str, ...] | list[str], what: str = "output"
                    ) -> None:
    """Refuse to write ``path`` when it is one of ``inputs`` (``--overwrite`` or not).

    Raises
    ------
    OutputError
    """
    for source in inputs:
        if same_file(path, source):
            raise OutputError(f"{path}: the {what} would replace the input {source}; "
                              "choose another name")


#: Advice for an output that exists, for command-line and Python callers alike.
OVERWRITE_HINT = "use --overwrite, or WriteOptions(overwrite=True) in Python, to replace it"


def check_output_path(path: str, overwrite: bool) -> None:
    """Refuse an existing output without ``overwrite`` and a missing output folder."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise OutputError(f"{path}: output folder {folder} does not exist")
    if os.path.isdir(path):
        raise OutputError(f"{path}: is a folder")
    if os.path.exists(path) and not overwrite:
        raise OutputError(f"{path}: exists ({OVERWRITE_HINT})")
    if not os.access(folder, os.W_OK):
        raise OutputError(f"{path}: output folder {folder} is not writable")
