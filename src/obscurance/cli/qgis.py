"""``obscurance qgis-plugin``: write the QGIS plugin ``obscurance_qgis`` (a Processing
provider whose algorithms run this command line), as a folder or as a zip for QGIS's
"Install from ZIP".

The plugin's code is package data (:mod:`obscurance.qgis_plugin`, never imported here: it
needs QGIS). This module adds what only the installation knows: ``metadata.txt`` and
``obscurance.json`` (the path of the ``obscurance`` executable, the version, and each
command's options with their choices, defaults and help, read from the click commands, so the
plugin's defaults are the command line's).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import sys
import tempfile
import zipfile
from importlib import metadata, resources
from pathlib import Path
from typing import Any

import click

from .. import __version__
from ..resolvers import method_entries, method_option_users

PLUGIN_FOLDER = "obscurance_qgis"
#: The template files of the plugin, in :mod:`obscurance.qgis_plugin`.
PLUGIN_FILES = ("__init__.py", "plugin.py", "provider.py", "algorithms.py", "config.py",
                "runner.py", "icon.svg", "icon.png")
#: Commands that become Processing algorithms.
PLUGIN_COMMANDS = ("run", "relief", "sky", "batch")
QGIS_MINIMUM_VERSION = "3.16"
_DEFAULT_RE = re.compile(r"\[default: ([^\]]*)\]")
_FALLBACK_AUTHOR = "obscurance developers"


def _package_metadata() -> dict[str, str]:
    """Author, email and repository from the installed distribution's metadata; the author
    falls back to the project's name for its developers, the others to "" (omitted from the
    plugin's metadata rather than invented: QGIS needs them only to publish a plugin)."""
    meta: Any
    try:
        meta = metadata.metadata("obscurance")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
        meta = None
    author = email = repository = tracker = homepage = ""
    if meta is not None:
        author = meta.get("Author") or ""
        email = meta.get("Author-email") or ""
        match = re.match(r"\s*(.*?)\s*<([^>]+)>", email)
        if match:
            author, email = author or match.group(1), match.group(2)
        elif "@" not in email:
            email = ""
        for url in meta.get_all("Project-URL") or []:
            label, _, address = url.partition(",")
            label = label.strip().lower()
            if label in ("repository", "source", "source code"):
                repository = repository or address.strip()
            elif label in ("issues", "tracker", "bug tracker"):
                tracker = tracker or address.strip()
            elif label in ("homepage", "documentation"):
                homepage = homepage or address.strip()
    return {"author": author or _FALLBACK_AUTHOR, "email": email, "repository": repository,
            "tracker": tracker, "homepage": homepage or repository}


def metadata_text() -> str:
    """The plugin's ``metadata.txt`` (QGIS's plugin metadata, ``[general]`` section)."""
    meta = _package_metadata()
    about = ("Obscurance relief shading of DEMs, after A. V. Smal's \"Illumination model for "
             "landscapes\": the cosine-weighted openness W of the terrain (the paper's O(N) "
             "spline heuristic, the horizon integral, a multi-scale fit), relief shading with "
             "direct light and cast shadows, and seamless batches of tiles. The algorithms "
             "run the obscurance command line (the Python package obscurance), whose path is "
             "recorded when `obscurance qgis-plugin` writes this plugin and can be changed "
             "in Processing's provider settings.")
    fields = {
        "name": "Obscurance",
        "qgisMinimumVersion": QGIS_MINIMUM_VERSION,
        "qgisMaximumVersion": "3.99",
        "description": "Obscurance (ambient-occlusion-like) relief shading of DEMs as "
                       "Processing algorithms",
        "version": __version__,
        "author": meta["author"],
        "email": meta["email"],
        "about": about,
        "repository": meta["repository"],
        "tracker": meta["tracker"],
        "homepage": meta["homepage"],
        "tags": "dem, relief, shading, hillshade, ambient occlusion, obscurance, openness, "
                "terrain, raster, processing",
        "category": "Raster",
        "icon": "icon.png",
        "experimental": "False",
        "deprecated": "False",
        "hasProcessingProvider": "yes",
    }
    return "[general]\n" + "".join(f"{key}={value}\n" for key, value in fields.items() if value)


def _jsonable(value):
    """A default as JSON: None for click's "unset" sentinel or a computed default."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (tuple, list)):
        return None if not value else [_jsonable(v) for v in value]
    return None


def describe_options(command: click.Command) -> dict:
    """Each ``--option`` of ``command``: its default, choices, flag-ness and help."""
    options = {}
    for param in command.params:
        if not isinstance(param, click.Option) or param.hidden:
            continue
        flag = max((opt for opt in param.opts if opt.startswith("--")), key=len, default=None)
        if flag is None:
            continue
        text = param.help or ""
        match = _DEFAULT_RE.search(text)
        default = None if param.multiple else _jsonable(param.default)
        options[flag] = {
            "default": default,
            "default_text": match.group(1) if match else (None if default is None
                                                          else str(default)),
            "choices": list(param.type.choices) if isinstance(param.type, click.Choice) else None,
            "is_flag": bool(param.is_flag),
            "multiple": bool(param.multiple),
            "help": text,
        }
    return options


def find_executable() -> str:
    """The ``obscurance`` executable of this installation: beside this Python, else on PATH,
    else this process's script; empty when none is found (the plugin then looks on PATH)."""
    here = Path(sys.executable).parent
    for name in ("obscurance", "obscurance.exe"):
        candidate = here / name
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    found = shutil.which("obscurance")
    if found:
        return str(Path(found).resolve())
    script = Path(sys.argv[0])
    if script.name.startswith("obscurance") and script.is_file():
        return str(script.resolve())
    return ""


def plugin_config(group: click.Group, executable: str) -> dict:
    """The content of ``obscurance.json``."""
    return {
        "version": __version__,
        "executable": executable,
        "commands": {name: {"help": group.commands[name].help or "",
                            "options": describe_options(group.commands[name])}
                     for name in PLUGIN_COMMANDS},
        "method_option_users": {flag: list(users)
                                for flag, users in method_option_users().items()},
        "methods": [{"name": entry.name, "summary": entry.summary}
                    for entry in method_entries()],
    }


def plugin_files(group: click.Group, executable: str) -> dict[str, bytes]:
    """The plugin's files, by path relative to its folder."""
    templates = resources.files("obscurance.qgis_plugin")
    files = {name: templates.joinpath(name).read_bytes() for name in PLUGIN_FILES}
    files["metadata.txt"] = metadata_text().encode("utf-8")
    config = plugin_config(group, executable)
    files["obscurance.json"] = (json.dumps(config, indent=1) + "\n").encode("utf-8")
    return files


def write_folder(parent: Path, files: dict[str, bytes], overwrite: bool) -> Path:
    """Write ``parent/obscurance_qgis/`` atomically (a sibling temporary folder, renamed)."""
    target = parent / PLUGIN_FOLDER
    if target.exists() and not overwrite:
        raise click.ClickException(f"{target} exists (use --overwrite to replace it)")
    parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{PLUGIN_FOLDER}.", suffix=".partial", dir=parent))
    staging.chmod(0o755)
    old = None
    try:
        for name, data in files.items():
            (staging / name).write_bytes(data)
        if target.exists():
            old = target.with_name(staging.name.replace(".partial", ".old"))
            target.rename(old)
        staging.rename(target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        if old is not None and not target.exists():
            old.rename(target)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return target


def write_zip(path: Path, files: dict[str, bytes], overwrite: bool) -> Path:
    """Write the plugin as ``path`` (entries ``obscurance_qgis/...``), atomically."""
    if path.exists() and not overwrite:
        raise click.ClickException(f"{path} exists (use --overwrite to replace it)")
    if path.suffix.lower() != ".zip":
        raise click.ClickException(f"{path}: the plugin zip's name must end in .zip")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, staging = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(staging, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(zipfile.ZipInfo(f"{PLUGIN_FOLDER}/"), b"")
            for name, data in sorted(files.items()):
                info = zipfile.ZipInfo(f"{PLUGIN_FOLDER}/{name}", date_time=(2024, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                archive.writestr(info, data)
        os.replace(staging, path)
    except BaseException:
        Path(staging).unlink(missing_ok=True)
        raise
    return path


@click.command(name="qgis-plugin")
@click.argument("directory", metavar="DIR", required=False,
                type=click.Path(file_okay=False, path_type=Path))
@click.option("--zip", "zip_path", metavar="FILE.zip", type=click.Path(dir_okay=False,
                                                                       path_type=Path),
              help="Write the plugin as a zip for QGIS's Plugins > Install from ZIP.")
@click.option("--executable", metavar="PATH",
              help="The obscurance executable the plugin runs. [default: this installation's]")
@click.option("--overwrite", is_flag=True, help="Replace an existing plugin folder or zip.")
@click.option("--warm-up/--no-warm-up", "warm", default=True, show_default=True,
              help="Then compile the kernels (obscurance warm-up), so that the plugin's first "
                   "run does not wait for them.")
def qgis_plugin_command(directory: Path | None, zip_path: Path | None,
                        executable: str | None, overwrite: bool, warm: bool) -> None:
    """Write the QGIS plugin DIR/obscurance_qgis (a Processing provider: the algorithms
    obscurance:obscurance, obscurance:relief, obscurance:sky and obscurance:batch run this
    command line).

    DIR may be a QGIS profile's python/plugins folder (then enable "Obscurance" in Plugins >
    Manage and Install Plugins). The plugin records the path of this obscurance executable
    (changeable in Settings > Options > Processing > Providers > Obscurance).
    """
    if directory is None and zip_path is None:
        raise click.UsageError("give DIR, --zip FILE.zip, or both")
    if executable is not None:
        executable = str(Path(executable).expanduser().resolve())
        if not Path(executable).is_file():
            raise click.ClickException(f"--executable {executable}: no such file")
    group = click.get_current_context().find_root().command  # the commands the plugin runs
    if not isinstance(group, click.Group):
        raise click.UsageError("qgis-plugin runs as a command of the obscurance group")
    files = plugin_files(group, executable if executable is not None else find_executable())
    recorded = json.loads(files["obscurance.json"])["executable"] or "(none: PATH at run time)"
    if directory is not None:
        folder = write_folder(directory, files, overwrite)
        click.echo(f"wrote {folder} (runs {recorded})", err=True)
    if zip_path is not None:
        archive = write_zip(zip_path, files, overwrite)
        click.echo(f"wrote {archive} (runs {recorded})", err=True)
    if warm:
        from .warmup import report_warm_up

        report_warm_up()
