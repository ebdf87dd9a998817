"""Where the compiled kernels are kept, and what a user is told when they compile.

numba compiles each kernel the first time it runs (10-30 s for a command's kernels) and keeps
the machine code on disk. By default numba writes it next to the sources (``__pycache__``),
which a system or container install cannot write, and it checks only the source file of the
function it loads, so a kernel that inlines another module's function (``_horizon_kernels``
uses ``_horizon_bands``) kept stale compiled code after an edit of that other module.

Here the cache is one folder per *key*: the package version and a hash of the sources of all
kernel modules together (every module of the package that compiles with numba), so an edit
of any kernel module, or a new version, starts a new folder and stale code is never loaded.
The folder is the first writable one of:

1. ``$OBSCURANCE_CACHE_DIR`` (if set), else ``$NUMBA_CACHE_DIR/obscurance`` (if set), else
   the per-user cache folder of the platform: ``$XDG_CACHE_HOME/obscurance`` or
   ``~/.cache/obscurance`` (Linux and other Unix), ``~/Library/Caches/obscurance`` (macOS),
   ``%LOCALAPPDATA%\\obscurance`` (Windows);
2. a per-user folder in the system's temporary folder (``obscurance-<user id>``, only if it
   belongs to this user and no one else can write it: compiled code is loaded from it);

followed by ``numba/<version>-<hash>``. When neither can be written the kernels compile in
memory for the one process, with one warning line. Folders of other keys unused for 30 days
are removed when a new key's folder is made.

This module does not import numba: :mod:`obscurance._jit` installs the locator that points
numba here, and the listener that prints the notice.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from . import __version__

__all__ = ["CACHE_ENV", "CacheLocation", "cache_key", "cache_location", "candidate_roots",
           "compiled_in_this_process", "configure_notice", "kernel_sources", "notify_compiling"]

#: Environment variable naming the cache's root folder (the key's folder goes inside).
CACHE_ENV = "OBSCURANCE_CACHE_DIR"
#: Folders of other keys are removed once unused for this long (when a new key starts).
STALE_AFTER_SECONDS = 30 * 24 * 3600
_KERNEL_SOURCE = re.compile(rb"_jit import|njit\(")
_PACKAGE = Path(__file__).resolve().parent


def kernel_sources() -> list[Path]:
    """The package's modules that compile with numba (import :mod:`obscurance._jit` or call
    ``njit``), and ``_jit.py`` itself, sorted by path."""
    found = []
    for path in sorted(_PACKAGE.rglob("*.py")):  # every subpackage (methods/, io/, ...)
        try:
            text = path.read_bytes()
        except OSError:
            continue
        if path.name == "_jit.py" or (path.name != "kernel_cache.py"
                                      and _KERNEL_SOURCE.search(text)):
            found.append(path)
    return found


def cache_key() -> str:
    """``<version>-<hash>``: the package version and the SHA-256 (first 16 hex digits) of all
    kernel modules' names and sources."""
    digest = hashlib.sha256()
    for path in kernel_sources():
        digest.update(path.relative_to(_PACKAGE).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return f"{__version__}-{digest.hexdigest()[:16]}"


def _user_cache_root(environ: dict[str, str]) -> Path | None:
    """The platform's per-user cache folder for obscurance (None without a home)."""
    if sys.platform == "win32":
        base = environ.get("LOCALAPPDATA")
        return Path(base) / "obscurance" if base else None
    if sys.platform == "darwin":
        home = environ.get("HOME")
        return Path(home) / "Library" / "Caches" / "obscurance" if home else None
    xdg = environ.get("XDG_CACHE_HOME")
    if xdg and os.path.isabs(xdg):
        return Path(xdg) / "obscurance"
    home = environ.get("HOME") or os.path.expanduser("~")
    return Path(home) / ".cache" / "obscurance" if home and home != "~" else None


def _temporary_root() -> Path:
    user = os.getuid() if hasattr(os, "getuid") else os.environ.get("USERNAME", "user")
    return Path(tempfile.gettempdir()) / f"obscurance-{user}"


def candidate_roots(environ: dict[str, str] | None = None) -> list[tuple[str, Path]]:
    """The cache roots to try, in order, as ``(kind, folder)``: kind ``"user"`` or ``"temp"``."""
    environ = dict(os.environ if environ is None else environ)
    roots: list[tuple[str, Path]] = []
    if environ.get(CACHE_ENV):
        roots.append(("user", Path(environ[CACHE_ENV]).expanduser()))
    elif environ.get("NUMBA_CACHE_DIR"):
        roots.append(("user", Path(environ["NUMBA_CACHE_DIR"]).expanduser() / "obscurance"))
    else:
        root = _user_cache_root(environ)
        if root is not None:
            roots.append(("user", root))
    try:  # Python falls back to the working folder when no temporary folder is writable,
        # and raises when none is (not even the working folder: a full disk)
        temporary = Path(tempfile.gettempdir())
        if temporary.resolve() != Path.cwd().resolve():
            roots.append(("temp", _temporary_root()))
    except OSError:
        pass
    return roots


def _private_enough(root: Path) -> bool:
    """A folder in a shared place: ours alone (compiled code is loaded from it)."""
    if not hasattr(os, "getuid"):
        return True
    try:
        st = root.lstat()
    except OSError:
        return False
    return (not root.is_symlink() and st.st_uid == os.getuid()
            and not st.st_mode & 0o022)


def _writable_folder(folder: Path, root: Path, kind: str) -> bool:
    try:
        if kind == "temp":
            root.mkdir(mode=0o700, exist_ok=True)
            if not _private_enough(root):
                return False
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def _remove_stale_siblings(folder: Path) -> None:
    """Remove other keys' folders beside ``folder`` unused for :data:`STALE_AFTER_SECONDS`."""
    now = time.time()
    try:
        siblings = list(folder.parent.iterdir())
    except OSError:
        return
    for sibling in siblings:
        try:
            if (sibling != folder and sibling.is_dir() and not sibling.is_symlink()
                    and now - sibling.stat().st_mtime > STALE_AFTER_SECONDS):
                shutil.rmtree(sibling, ignore_errors=True)
        except OSError:
            continue


@dataclass(frozen=True)
class CacheLocation:
    """Where this process's compiled kernels are kept.

    Attributes
    ----------
    folder : pathlib.Path or None
        The key's folder; None when nothing could be written (compiled in memory).
    kind : str
        ``"user"`` (the per-user or configured folder), ``"temp"`` (the temporary folder's)
        or ``"memory"``.
    tried : tuple of pathlib.Path
        The folders tried, in order.
    """

    folder: Path | None
    kind: str
    tried: tuple[Path, ...]


_location: CacheLocation | None = None
_location_lock = threading.Lock()


def cache_location(environ: dict[str, str] | None = None, refresh: bool = False) -> CacheLocation:
    """The first writable of :func:`candidate_roots` (created), with the key's folder; found
    once per process unless ``refresh`` (or another ``environ``)."""
    global _location
    with _location_lock:
        if _location is not None and not refresh and environ is None:
            return _location
        try:
            key = cache_key()
            roots = candidate_roots(environ)
        except OSError:  # the sources cannot be read: nothing can be keyed, compile in memory
            key, roots = "", []
        tried = []
        found = CacheLocation(None, "memory", ())
        for kind, root in roots:
            folder = root / "numba" / key
            tried.append(folder)
            existed = folder.is_dir()
            if _writable_folder(folder, root, kind):
                if not existed:
                    _remove_stale_siblings(folder)
                else:
                    try:
                        os.utime(folder)
                    except OSError:
                        pass
                found = CacheLocation(folder, kind, ())
                break
        found = CacheLocation(found.folder, found.kind, tuple(tried))
        if environ is None:
            _location = found
        return found


# -- the notice ----------------------------------------------------------------------------

#: what the notice says, by cache kind
_COMPILING = ("compiling the numba kernels once (about 10-60 s; later runs load them from "
              "the cache; `obscurance warm-up` compiles all of them ahead)")
_IN_MEMORY = ("warning: no writable folder for the compiled kernels (tried {tried}; set "
              f"{CACHE_ENV} to a writable folder): compiling them in memory for this run "
              "only (about 10-60 s)")
#: set by :mod:`obscurance.precompile` in a command it runs again: the notice was said
NOTICE_SAID_ENV = "OBSCURANCE_COMPILE_NOTICE_SAID"
_notice_state = {"quiet": False, "lines": False, "done": False}
_notice_lock = threading.Lock()
#: where the notice goes: a function of one line (tests may replace it)
notice_writer: Callable[[str], None] | None = None


def configure_notice(*, quiet: bool | None = None, lines: bool | None = None) -> None:
    """How the command line wants the notice: ``quiet`` drops it (not the warning that the
    kernels compile in memory), ``lines`` writes it as ``NOTICE <text>``, the form the QGIS
    plugin reads beside the ``PROGRESS`` lines (``--progress-format lines``)."""
    with _notice_lock:
        if quiet is not None:
            _notice_state["quiet"] = quiet
        if lines is not None:
            _notice_state["lines"] = lines


def _write_stderr(line: str) -> None:
    try:
        sys.stderr.write(line + "\n")
        sys.stderr.flush()
    except (OSError, ValueError, AttributeError):  # no stderr (a GUI) or a closed one
        pass


def compiled_in_this_process() -> bool:
    """Whether a kernel of this package compiled (was not in the cache) in this process."""
    with _notice_lock:
        return bool(_notice_state["done"])


def notify_compiling() -> None:
    """Say once per process that the kernels compile (numba's first compile of a kernel not
    in the cache calls this, from whichever thread compiles)."""
    with _notice_lock:
        if _notice_state["done"]:
            return
        _notice_state["done"] = True
        location = cache_location()
        if location.folder is not None and os.environ.get(NOTICE_SAID_ENV):
            return  # before this process was started again, by the same command
        if location.folder is None:
            tried = ", ".join(str(path) for path in location.tried)
            text = _IN_MEMORY.format(tried=tried)
        elif _notice_state["quiet"]:
            return
        else:
            text = _COMPILING
        line = f"NOTICE {text}" if _notice_state["lines"] else f"obscurance: {text}"
    (notice_writer or _write_stderr)(line)
