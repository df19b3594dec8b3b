"""Make ``ase.constraints.dict2constraint`` know MirrorSymmetry, without slowing ASE.

``ase.constraints`` costs ~0.5 s to import (it pulls in spacegroup and SciPy), and ASE
loads our ``ase.ioformats`` entry point on every ``import ase.io``.  So registration
waits: if ``ase.constraints`` is already imported it happens now, otherwise a one-shot
import hook runs it right after ``ase.constraints`` is first imported.  Either way the
class is in place before ASE can read a constraint back from a file.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys


def _register() -> None:
    mod = sys.modules.get("ase_sheet.constraints")
    if mod is not None and not hasattr(mod, "register"):
        return  # it is importing ase.constraints right now and registers at its end
    from .constraints import register

    register()


class _AfterConstraints(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name != "ase.constraints":
            return None
        sys.meta_path.remove(self)  # one shot, and no recursion into ourselves
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        exec_module = spec.loader.exec_module

        def exec_then_register(module):
            exec_module(module)
            _register()

        spec.loader.exec_module = exec_then_register
        return spec


def install() -> None:
    """Register now if ASE's constraints are loaded, else on their first import."""
    if "ase.constraints" in sys.modules:
        _register()
    elif not any(isinstance(f, _AfterConstraints) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterConstraints())
