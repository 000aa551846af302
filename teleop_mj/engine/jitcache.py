"""numba's caches for the compiled engine: the loop's, keyed on the sources it reaches, and each block's.

numba's own ``cache=True`` checks only the file of the function it compiles: an edit to a law (which numba
compiles into its caller) would leave a warm cache running the old law. So every cache here is keyed on the
text of the source files its code reaches (``sources``: the functions' files and, through their globals, every
function and module of teleop_mj or of the user's they call):

* the loop (the control callback and its kernels: sensing, channel, ring, checks, log) is cached in a
  directory named by ``KEY``, a hash of ``LOOP_SOURCES``, which is also the source stamp numba's index checks;
  the loop reaches no controller's law (tests/test_jit_cache.py holds ``sources`` of the callback within
  LOOP_SOURCES), so an edit to a law never recompiles it;
* each controller block (teleop_mj.engine.plugin_kernels.compile) is cached in ``blocks_dir()`` under a key
  of its own sources: an edit recompiles only the blocks that reach the edited file.

The directories are under ``NUMBA_CACHE_DIR`` when set, else in teleop_mj/engine/__pycache__ (else
~/.cache/teleop_mj when that is not writable), where the loop's caches of earlier sources are removed.
summary.json's engine entry records ``jit_key`` and each block's key.

Import this module before any ``njit(cache=True)`` of teleop_mj is decorated (teleop_mj.engine.jit does,
first): numba picks a function's cache directory when it is decorated.
"""

from __future__ import annotations

import hashlib
import inspect
import os
import shutil
import sys
import types as pytypes
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]
# the files the compiled loop reaches (no controller's law among them: that is what lets a law's edit leave it)
LOOP_SOURCES = ("control/arrays.py", "control/form.py", "engine/compiled.py", "engine/jit.py", "engine/jitcache.py",
                "engine/kernels.py", "engine/loop.py", "engine/plugin_kernels.py", "engine/step.py",
                "laws/__init__.py", "laws/channel.py", "laws/operator.py", "laws/plant.py", "laws/rig.py")


def digest(files, package: Path = PACKAGE) -> str:
    """sha256 (16 hex digits) of the names and text of ``files`` (paths, or names relative to ``package``)."""
    h = hashlib.sha256()
    for f in files:
        path = package / f if not Path(f).is_absolute() else Path(f)
        name = path.relative_to(package).as_posix() if path.is_relative_to(package) else str(path)
        h.update(f"{name}\0".encode())
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def source_key(package: Path = PACKAGE) -> str:
    """The loop's key: the hash of LOOP_SOURCES."""
    return digest(LOOP_SOURCES, package)


KEY = source_key()


def sources(fn) -> list[Path]:
    """The source files of ``fn`` and of every function and module it reaches through its globals (the
    plugin's file, what it imports from teleop_mj.laws, a helper file of the user's), sorted."""
    seen: set[int] = set()
    files: set[Path] = set()

    def visit(obj):
        obj = getattr(obj, "py_func", obj)  # a numba dispatcher: its Python function
        if id(obj) in seen:
            return
        seen.add(id(obj))
        if isinstance(obj, pytypes.ModuleType):
            f = getattr(obj, "__file__", None)
            if f and not _installed(f):
                files.add(Path(f).resolve())
                for v in list(vars(obj).values()):
                    if isinstance(v, pytypes.FunctionType) or hasattr(v, "py_func"):
                        visit(v)
            return
        if not isinstance(obj, pytypes.FunctionType):
            return
        f = inspect.getsourcefile(obj)
        if f is None or _installed(f):
            return
        files.add(Path(f).resolve())
        code, g = obj.__code__, obj.__globals__
        names = set(code.co_names)
        for const in code.co_consts:  # nested functions and comprehensions
            if isinstance(const, pytypes.CodeType):
                names |= set(const.co_names)
        for name in names:
            if name in g:
                visit(g[name])
        for cell in obj.__closure__ or ():
            try:
                visit(cell.cell_contents)
            except ValueError:  # an empty cell
                pass

    visit(fn)
    return sorted(files)


def _installed(f: str) -> bool:
    """A file of the standard library or of a third-party package (numpy, numba): not the user's code."""
    p = str(Path(f).resolve())
    return "site-packages" in p and "teleop_mj" not in p or p.startswith(sys.base_prefix + "/lib")


def _base() -> Path:
    from numba.core import config

    return Path(config.CACHE_DIR) if config.CACHE_DIR else PACKAGE / "engine" / "__pycache__"


def cache_dir() -> Path:
    """Where the compiled loop's cache of these sources lives (created on first use)."""
    return _base() / f"teleop_mj-jit-{KEY}"


def blocks_dir() -> Path:
    """Where the controllers' blocks are cached, each under its own key (teleop_mj.engine.plugin_kernels)."""
    return _base() / "teleop_mj-blocks"


def install() -> None:
    """Make numba cache teleop_mj's compiled functions in ``cache_dir()``, stamped with ``KEY`` (once)."""
    from numba.core import caching, config

    if any(cls.__name__ == "SourceKeyedLocator" for cls in caching.CacheImpl._locator_classes):
        return

    class SourceKeyedLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
        """numba's cache locator for functions of teleop_mj: directory and freshness stamp from KEY."""

        def __init__(self, py_func, py_file, path):
            self._py_file, self._lineno, self._cache_path = py_file, py_func.__code__.co_firstlineno, str(path)

        def get_cache_path(self):
            return self._cache_path

        def get_source_stamp(self):
            return KEY

        @classmethod
        def from_function(cls, py_func, py_file):
            if not getattr(py_func, "__module__", "").startswith("teleop_mj.") or not os.path.exists(py_file):
                return None
            for path in (cache_dir(), Path.home() / ".cache" / "teleop_mj" / f"jit-{KEY}"):
                self = cls(py_func, py_file, path)
                try:
                    self.ensure_cache_path()
                    return self
                except OSError:  # not writable: the next place, else numba's own locators
                    continue
            return None

    caching.CacheImpl._locator_classes.insert(0, SourceKeyedLocator)
    if not config.CACHE_DIR:  # our own directory in the tree: keep only the cache of the sources as they are
        for old in cache_dir().parent.glob("teleop_mj-jit-*"):
            if old.name != cache_dir().name:
                shutil.rmtree(old, ignore_errors=True)
