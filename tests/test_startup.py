"""What a command loads, and how: numba's BLAS probe (all of scipy.linalg) is skipped for our
kernels, and scipy.linalg stays importable for the code that needs it (the calibration's
fits); numba loads with the garbage collector off; the package loads no numpy until a
public name is used, and the command line loads numpy with one BLAS thread."""

import os
import subprocess
import sys

SCRIPT = """
import sys
import numpy as np
from obscurance.methods.multiscale import MultiscaleParams, multiscale_obscurance
from obscurance.encoding import encode_with_statistics
w = multiscale_obscurance(np.zeros((40, 40), np.float32), MultiscaleParams(2, 2, 2, 1.0, 1.0,
                          weights=(0.1,) * 13))
encode_with_statistics(w, "uint8")
assert float(np.nanmin(w)) == 1.0, "a plane is fully open"
assert "scipy.linalg" not in sys.modules, "numba's BLAS probe imported scipy.linalg"
from scipy.optimize import least_squares
assert least_squares(lambda x: x - 3.0, [0.0]).x[0] == 3.0
print("ok")
"""


def test_kernels_load_without_scipy_linalg_which_stays_importable():
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


def test_the_command_line_loads_no_compiler_until_a_command_computes():
    """``obscurance --help`` and a usage error stay quick: importing the CLI loads neither
    numba (0.3 s and 60 MB) nor scipy nor pyproj."""
    script = ("import sys, obscurance.cli\n"
              "print(sorted(m for m in ('numba', 'scipy', 'pyproj') if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_horizon_on_an_integer_dem_skips_the_blas_probe_too(tmp_path):
    """Whichever kernel loads numba first (here the horizon's: an integer DEM's reading needs
    no compiled nodata mask, and W is written as float32), scipy.linalg is not imported."""
    script = f"""
import sys
import numpy as np, rasterio
from rasterio.transform import from_origin
from obscurance.api import WriteOptions, obscurance_file
from obscurance.params import MethodOptions
z = (np.add.outer(np.arange(64), np.arange(64)) % 17).astype("int16")
with rasterio.open(r"{tmp_path / 'dem.tif'}", "w", driver="GTiff", width=64, height=64,
                   count=1, dtype="int16", crs="EPSG:32633",
                   transform=from_origin(500000, 5000000, 10, 10)) as dst:
    dst.write(z, 1)
obscurance_file(r"{tmp_path / 'dem.tif'}", r"{tmp_path / 'w.tif'}",
                MethodOptions(method="horizon"), WriteOptions(dtype="float32", jobs=1))
print("scipy.linalg" in sys.modules)
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"


def test_loading_numba_leaves_the_garbage_collector_as_the_process_had_it():
    """numba is loaded with the collector off (its objects are not garbage) and the collector
    comes back on; a process that froze its start-up objects (the command line) has numba's
    frozen too, any other process has nothing frozen on its behalf."""
    script = """
import gc, sys
frozen = sys.argv[1] == "frozen"
if frozen:
    gc.freeze()
import obscurance.io._nodata_kernels
print(gc.isenabled(), gc.get_freeze_count() > 50000 if frozen else gc.get_freeze_count())
"""
    for mode, expected in (("frozen", "True True"), ("plain", "True 0")):
        proc = subprocess.run([sys.executable, "-c", script, mode], capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip() == expected, mode


def test_the_package_loads_no_numpy_until_a_public_name_is_used():
    """Importing ``obscurance`` loads no numpy (so the command line can set up its BLAS
    first, below); the public names still resolve, and are listed."""
    script = """
import sys
import obscurance
assert "numpy" not in sys.modules, "importing the package loaded numpy"
from obscurance import MethodOptions, WriteOptions, obscurance_file, multiscale_obscurance
assert "obscurance_file" in dir(obscurance) and set(obscurance.__all__) >= {"WriteOptions"}
assert obscurance.MethodOptions is MethodOptions
print("ok")
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


def test_the_command_line_keeps_numpy_blas_to_one_thread_unless_the_user_set_it():
    """OpenBLAS's threads spin for about 0.1 s of CPU after numpy loads, and no kernel calls
    BLAS: the command line loads numpy with one BLAS thread, and keeps a user's setting."""
    script = "import os, sys, obscurance.cli\nprint(os.environ.get('OPENBLAS_NUM_THREADS'))"
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    for run_env, expected in ((env, "1"), (dict(env, OPENBLAS_NUM_THREADS="3"), "3")):
        proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              timeout=120, env=run_env)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip() == expected


WARM_RUN = """
import sys
from obscurance.cli import main
sys.argv = ["obscurance", "run", sys.argv[1], sys.argv[2], "--overwrite", "-q"]
try:
    main()
except SystemExit as exc:
    assert not exc.code, exc.code
print(sorted(m for m in ("scipy", "numba.np.arraymath", "numba.typed.typeddict",
                         "numba.np.arrayobj", "numba.cpython.unicode", "yaml")
             if m in sys.modules))
"""


def test_a_warm_run_loads_its_kernels_without_numbas_compiler_set_up(tmp_path):
    """Cached kernels load without numba's registries (its ``refresh``: numba.np.arraymath,
    numba.typed and the rest), without scipy (numba's version check), without PyYAML
    (numba's configuration file, absent) and without the modules of numba's own functions
    compiled into them (numba.np.arrayobj and the unicode support it imports): the output is
    what the compiling path gives (the golden tests), and nothing of the compiler loads."""
    from conftest import REPO

    dem = REPO / "sample_dems" / "synthetic_voids.tif"
    for _ in range(2):  # the first one may compile (then the registries load, in a child)
        proc = subprocess.run([sys.executable, "-c", WARM_RUN, str(dem), str(tmp_path / "w.tif")],
                              capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]", proc.stdout


def test_numbas_registries_add_no_symbol_the_cached_code_could_need():
    """The light load (obscurance._jit) relies on this: every symbol numba puts into LLVM's
    table comes from the target context, the runtime or ``import numba``; filling the
    registries (``refresh``) adds only the hash secrets (which the loader imports where
    cached code names them). A numba whose refresh adds another fails here."""
    script = """
import llvmlite.binding as ll
added = []
original = ll.add_symbol
ll.add_symbol = lambda name, address: (added.append(name), original(name, address))[1]
import numba
from numba.core.registry import cpu_target
from numba.core.runtime import rtsys
context = cpu_target.target_context
rtsys.initialize(context)
before = set(added)
context.refresh()
from obscurance._jit import REGISTRY_SYMBOL_PREFIX
print(sorted(name for name in set(added) - before
             if not name.encode().startswith(REGISTRY_SYMBOL_PREFIX)))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_numbas_configuration_file_is_read_where_there_is_one(tmp_path):
    """PyYAML is not imported with numba unless its configuration file is in the working
    folder, where numba reads it as usual; without one numba still has PyYAML (at its first
    use) for a file that appears before a compile."""
    script = """
import sys
import obscurance._jit
from numba.core import config
print(config.DEBUG_CACHE, config._HAVE_YAML, "yaml" in sys.modules,
      config.yaml.safe_load("a: 1"))
"""
    with_file = tmp_path / "with"
    with_file.mkdir()
    (with_file / ".numba_config.yaml").write_text("DEBUG_CACHE: 1\n")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DEBUG_CACHE"}
    for folder, expected in ((with_file, "1 True True {'a': 1}"),
                             (tmp_path, "0 True False {'a': 1}")):
        proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              timeout=300, cwd=folder, env=env)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip() == expected, folder
