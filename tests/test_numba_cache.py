"""numba's cache keyed on every source a compiled kernel inlines (gebt.sim.numba_cache): found from the import
statements, so a kernel whose inlined module changed is compiled afresh, never loaded stale; numba's internals
checked for the versions gebt was tested with, and caching turned off where they are missing."""

import os
import subprocess
import sys
import textwrap
import time

import numba
import pytest

from gebt.sim import numba_cache
from gebt.sim import kernel as K
from gebt.tasks import get_task


def test_numba_is_a_version_whose_cache_internals_were_checked():
    version = tuple(int(p) for p in numba.__version__.split(".")[:2])
    assert version <= numba_cache.TESTED_UP_TO, (
        f"numba {numba.__version__} is newer than gebt.sim.numba_cache was checked against: check that "
        "`_cache._cache_file._source_stamp` still keys the cache index (this file's tests), then raise "
        "TESTED_UP_TO and pyproject.toml's bound")


def test_the_kernels_dependencies_are_the_modules_it_inlines():
    deps = set(numba_cache.dependencies("gebt.sim.kernel"))
    assert {"gebt.sim.kernel", "gebt.sgba", "gebt.world", "gebt.sim.layout"} <= deps
    # the task modules' hooks are not among them: each task's copy of `_fly` is keyed on its module too (below)
    assert "gebt.tasks.navigation" not in deps
    # every gebt module the kernel's globals hold is among them, and nothing it only imports inside functions
    held = {v.__name__ for v in vars(K).values() if type(v).__name__ == "module" and v.__name__.startswith("gebt")}
    assert held <= deps and "gebt.sim.simulation" not in deps and "gebt" not in deps


@pytest.mark.parametrize("module", ["gebt.sim.kernel", "gebt.sgba", "gebt.tasks.navigation",
                                    "gebt.tasks.wall_following",
                                    "gebt.mapping", "gebt.sim.compile", "gebt.sim.trace", "gebt.analysis"])
def test_every_cached_kernel_is_keyed_on_its_modules_files(module):
    import importlib

    mod = importlib.import_module(module)
    cached = [obj for obj in vars(mod).values()
              if numba_cache._cached(obj) and getattr(obj, "py_func", None) and obj.py_func.__module__ == module]
    assert cached
    for obj in cached:
        assert obj._cache._cache_file._source_stamp == numba_cache.stamp(module)
    for task in ("wall-following", "navigation"):  # a task's copy of the tick loop: on its module's imports too
        t = get_task(task)
        flyer = K._flyer_callback(t.kernel_id, K.CTRL_BT, False, False)
        stamp = flyer._cache._cache_file._source_stamp
        assert stamp == numba_cache.stamp("gebt.sim.kernel", t.hooks.init.py_func.__module__)
        assert {m for m, *_ in stamp} >= {"gebt.sim.kernel", "gebt.sim.layout", t.hooks.init.py_func.__module__}


KERNEL = """
from numba import njit
from gebt.sim import numba_cache
from .constants import SCALE
from . import helper

@njit(cache=True)
def kernel(x):
    return helper.twice(x) * SCALE

numba_cache.key_on_imports(__name__)
"""


def test_an_edit_to_an_inlined_module_alone_recompiles_the_kernel(tmp_path):
    """The kernel's own file unchanged, its helper and its constant edited: the next process computes with
    the new ones (numba alone would load the stale machine code)."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "kernel.py").write_text(KERNEL)
    # no .pyc: Python checks one against its source's whole-second mtime and size, so a same-size edit within
    # the second would run the old bytecode whatever numba does (the failure CI saw on a fast machine)
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin",
           "PYTHONDONTWRITEBYTECODE": "1"}
    script = "from pkg.kernel import kernel; print(kernel(3))"
    edits = [time.time()]

    def result(scale, factor):
        (pkg / "constants.py").write_text(f"SCALE = {scale}\n")
        (pkg / "helper.py").write_text(textwrap.dedent(f"""
            from numba import njit

            @njit(inline="always")
            def twice(x):
                return {factor} * x
            """))
        for f in ("constants.py", "helper.py"):  # each edit a second later, whatever the filesystem's resolution
            edits.append(edits[-1] + 1)
            os.utime(pkg / f, (edits[-1], edits[-1]))
        out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
        return int(out.stdout)

    assert result(1, 2) == 6
    assert any((tmp_path / "cache").rglob("*.nbi"))  # it was cached
    assert result(10, 2) == 60  # the constant's module changed (different size): recompiled
    assert result(10, 3) == 90  # the inlined helper's module changed


def test_a_cache_without_the_internals_is_turned_off_with_a_warning():
    class Dispatcher:
        _cache = object()  # a cache of another numba, without `_cache_file`

    d = Dispatcher()
    with pytest.warns(RuntimeWarning, match="compiled afresh"):
        assert numba_cache.key(d, "gebt.sim.kernel") is False
    assert type(d._cache).__name__ == "NullCache" and not numba_cache._cached(d)
