"""Where numba caches the kernels: a user cache folder, never the package's own.

numba's default for ``cache=True`` is ``__pycache__`` beside the source; for a
package installed into site-packages that is the package folder itself, where pip
neither records nor removes the files, so after ``pip uninstall`` (or the switch to
an editable install) ``site-packages/ase_sheet/`` survives holding only cache files and
imports as an empty namespace package.  This locator puts the cache of the kernels in
this folder under ``$ASE_SHEET_CACHE``, else ``$XDG_CACHE_HOME/ase_sheet``, else
``~/.cache/ase_sheet`` (one subfolder per source folder, so checkouts never share one);
a ``NUMBA_CACHE_DIR`` the user set still wins, and other packages' functions are left
to numba's own locators.  Where the folder cannot be made or written (a variable
naming a plain file, a read-only disk), numba would fall back to ``__pycache__`` in the
package: the kernels then compile without a cache instead (:func:`cache_problem`).
"""

from __future__ import annotations

import os

from numba.core import caching, config

_HERE = os.path.dirname(os.path.abspath(__file__))

# numba's newer releases name these without the underscore
_Base = getattr(caching, "UserProvidedCacheLocator", None) or caching._UserProvidedCacheLocator
_Impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl


def cache_root() -> str:
    """The folder the kernels' compiled code goes to."""
    root = os.environ.get("ASE_SHEET_CACHE")
    if not root:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(
            os.path.expanduser("~"), ".cache")
        root = os.path.join(base, "ase_sheet")
    return os.path.join(root, "numba")


def cache_problem() -> str | None:
    """Why the kernels cannot be cached where the user said (None: they can): the
    folder (``NUMBA_CACHE_DIR``'s, else :func:`cache_root`) cannot be made or written."""
    root = config.CACHE_DIR or cache_root()
    named = ("NUMBA_CACHE_DIR" if config.CACHE_DIR else
             "ASE_SHEET_CACHE" if os.environ.get("ASE_SHEET_CACHE") else
             "XDG_CACHE_HOME" if os.environ.get("XDG_CACHE_HOME") else "the home folder")
    try:
        os.makedirs(root, exist_ok=True)
    except OSError as exc:
        return f"{root} (from {named}) cannot be made: {exc.strerror}"
    if not os.access(root, os.W_OK | os.X_OK):
        return f"{root} (from {named}) is not writable"
    return None


class PackageCacheLocator(_Base):
    """numba's user-provided-folder locator, for this folder's kernels only."""

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = os.path.join(cache_root(), self.get_suitable_cache_subpath(py_file))

    @classmethod
    def from_function(cls, py_func, py_file):
        if config.CACHE_DIR or os.path.dirname(os.path.abspath(py_file)) != _HERE:
            return None  # the user's NUMBA_CACHE_DIR, or not one of ours
        # the source-file mixin's: the file exists and the folder can be written
        return super(_Base, cls).from_function(py_func, py_file)


def install_locator() -> None:
    """Put :class:`PackageCacheLocator` first among numba's locators (once)."""
    classes = _Impl._locator_classes
    if PackageCacheLocator not in classes:
        classes.insert(0, PackageCacheLocator)
