"""Each command loads only what it needs: ``--version`` and ``--help`` of the group load no
numpy, rasterio or numba; a command loads its own module, not the other commands'."""

from __future__ import annotations

import subprocess
import sys

from click.testing import CliRunner

from obscurance.cli.main import COMMAND_MODULES
from obscurance.cli import main


def _modules_after(code: str) -> set[str]:
    script = f"import sys\n{code}\nprint(' '.join(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    return set(done.stdout.split())


def test_version_loads_no_numpy_rasterio_or_numba():
    loaded = _modules_after("from obscurance.cli import main\n"
                            "try:\n    main(['--version'])\nexcept SystemExit:\n    pass")
    assert not {"numpy", "rasterio", "numba", "pyproj"} & loaded
    assert not {f"obscurance.{module}" for module, _ in COMMAND_MODULES.values()} & loaded


def test_a_command_loads_its_module_only():
    loaded = _modules_after("from obscurance.cli import main\n"
                            "try:\n    main(['warm-up', '--help'])\nexcept SystemExit:\n    pass")
    assert "obscurance.cli.warmup" in loaded
    assert not {"obscurance.cli.batch", "obscurance.cli.calibrate", "obscurance.cli.qgis"} & loaded
    assert "numba" not in loaded


def test_every_command_is_listed_and_found():
    assert sorted(main.commands) == sorted(COMMAND_MODULES)
    for name in COMMAND_MODULES:
        assert main.commands[name].name == name
    listing = CliRunner().invoke(main, ["--help"]).output
    for name in COMMAND_MODULES:
        assert name in listing


def test_rio_obscurance_is_obscurance_run():
    import obscurance.cli as cli

    assert cli.rio_obscurance.params == main.commands["run"].params
