"""numba's on-disk cache keyed on every gebt source a compiled function depends on.

numba keys a cached function on the stamp (modification time and size) of its own file only. gebt's kernels
inline njit functions of other modules and freeze other modules' constants into their machine code, so an
edit there alone would load a stale kernel. `key_on_imports(module)` gives every cached function of `module`
the stamp of its own file and of every gebt module it imports at module level, transitively: found by
parsing the import statements, so a new import is covered without a list to keep.

This writes numba's cache internals (`_cache._cache_file._source_stamp`, numba 0.59 to `TESTED_UP_TO`, checked
by tests/test_numba_cache.py); where a cache does not have them, caching is turned off for that function
(`NullCache`) rather than risk loading a stale kernel.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import sys
import warnings
from functools import lru_cache

TESTED_UP_TO = (0, 68)  # the newest numba whose cache internals this was checked against


def _module_file(name: str) -> str | None:
    spec = importlib.util.find_spec(name)
    return spec.origin if spec is not None and spec.origin not in (None, "built-in", "frozen") else None


def _imports(name: str) -> set[str]:
    """The gebt modules `name` imports at module level (function bodies excluded: those run later, and a
    kernel cannot inline what it imports at call time)."""
    path = _module_file(name)
    if path is None or not path.endswith(".py"):
        return set()
    with open(path, encoding="utf-8") as f:
        tree = ast.parse(f.read(), path)
    package = name if os.path.basename(path) == "__init__.py" else name.rpartition(".")[0]
    found = set()

    def visit(statements):
        for node in statements:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                continue
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = importlib.util.resolve_name("." * node.level + (node.module or ""), package) \
                    if node.level else node.module
                for a in node.names:  # `from . import sgba` names a submodule, `from .world import X` a value
                    sub = f"{base}.{a.name}"
                    if _is_package(base) and importlib.util.find_spec(sub) is not None:
                        found.add(sub)
                    else:
                        found.add(base)
            else:
                for field in ("body", "orelse", "handlers", "finalbody"):
                    visit(getattr(node, field, []) or [])

    visit(tree.body)
    root = name.partition(".")[0]
    return {m for m in found if m == root or m.startswith(root + ".")}


def _is_package(name: str) -> bool:
    spec = importlib.util.find_spec(name)
    return spec is not None and spec.submodule_search_locations is not None


@lru_cache(maxsize=None)
def dependencies(name: str) -> tuple[str, ...]:
    """`name` and every gebt module it imports at module level, transitively, sorted."""
    seen, todo = {name}, [name]
    while todo:
        for m in _imports(todo.pop()):
            if m not in seen:
                seen.add(m)
                todo.append(m)
    return tuple(sorted(seen))


def stamp(*names: str):
    """The stamps (modification time, size) of the files of `dependencies` of every one of `names`; None when
    one is not on disk (a frozen install: nothing to go stale)."""
    modules = sorted(set().union(*(dependencies(name) for name in names)))
    try:
        return tuple((m, os.stat(f).st_mtime, os.stat(f).st_size) for m in modules
                     if (f := _module_file(m)) is not None)
    except OSError:
        return None


def _cached(obj) -> bool:
    return getattr(obj, "_cache", None) is not None and type(obj._cache).__name__ != "NullCache"


def key(obj, name: str, *more: str) -> bool:
    """Key `obj`'s cache (a numba dispatcher or cfunc with caching on) on `stamp(name, *more)` (the kernel's
    copy for a task: on the task module's imports too); False (and its caching turned off) when numba's cache
    lacks the internals this writes."""
    cache_file = getattr(getattr(obj, "_cache", None), "_cache_file", None)
    if cache_file is not None and hasattr(cache_file, "_source_stamp"):
        s = stamp(name, *more)
        if s is not None:
            cache_file._source_stamp = s
        return True
    from numba.core.caching import NullCache

    obj._cache = NullCache()
    warnings.warn(f"numba {_numba_version()}'s cache has changed: {name}'s kernels are compiled afresh each run "
                  "(gebt cannot key them on the files they inline)", RuntimeWarning, stacklevel=3)
    return False


def key_on_imports(name: str) -> None:
    """`key` every cached function defined in module `name` on its dependencies' stamps (one it imported from
    another module is that module's to key)."""
    for obj in list(vars(sys.modules[name]).values()):
        if _cached(obj) and getattr(getattr(obj, "py_func", None), "__module__", None) == name:
            key(obj, name)


def _numba_version() -> str:
    import numba

    return numba.__version__
