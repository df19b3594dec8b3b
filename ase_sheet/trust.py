"""Which modules a file may name: a state never chooses what code runs.

A ``.traj`` frame or a store row names the module of its scene and of each term, so
that a fresh process can rebuild them.  Importing whatever a file names would run any
code a crafted file points at (a module in the current folder, a standard-library
module with side effects), which plain ``ase.io.read`` of the same file never does.
So a module named by a file is imported only when it is

* one of ase_sheet's own modules that define terms and scenes (:data:`OWN_MODULES`: a
  list, not a prefix; ``ase_sheet.cli.__main__``, say, runs the command line when
  imported, and a file must never make that happen),
* offered by an installed package through an entry point of group
  ``ase_sheet.scenes`` or ``ase_sheet.terms``,
* named by the user: in ``ASE_SHEET_MODULES`` (or ``ASE_SHEET_SCENES``), comma-separated,
  or by :func:`allow_modules` in a script;

and a module the user's process has imported already needs no import at all (its
``register_term`` / ``register_scene`` calls have run).  Anything else is refused with
:class:`UntrustedModule`, whose message says how to allow it.
"""

from __future__ import annotations

import importlib
import os
import sys
from types import ModuleType

#: Environment variables whose comma-separated modules the user trusts.
ENV = ("ASE_SHEET_MODULES", "ASE_SHEET_SCENES")

#: Entry-point groups whose modules installed packages offer.
ENTRY_POINT_GROUPS = ("ase_sheet.scenes", "ase_sheet.terms")

#: ase_sheet's modules that define terms and scenes: the only ones of its own a file may
#: name (``tests/test_untrusted_files.py`` checks the list against the classes defined).
#: Importing any of them only defines and registers classes.
OWN_MODULES = frozenset({
    "ase_sheet.terms",
    "ase_sheet.scenes.crescent.scene",
    "ase_sheet.scenes.ridge",
    "ase_sheet.scenes.dcone",
})

_ALLOWED: set[str] = set()


class UntrustedModule(ValueError):
    """A module a file names that is not imported (the message says why and how)."""


def allow_modules(*names: str) -> None:
    """Trust these modules for the rest of the process: a state or store naming one
    may import it (as ``ASE_SHEET_MODULES`` does from the environment)."""
    for name in names:
        _check_name(name)
        _ALLOWED.add(name)


def env_modules() -> list[str]:
    """The modules the environment variables name (the CLI imports them at start)."""
    out = [m.strip() for var in ENV for m in os.environ.get(var, "").split(",")]
    return [m for m in out if m]


def user_modules() -> list[str]:
    """The modules the user named: the environment variables, then
    :func:`allow_modules`."""
    return env_modules() + sorted(_ALLOWED)


def entry_point_modules() -> set[str]:
    """Modules that installed packages offer through ase_sheet's entry-point groups."""
    from importlib.metadata import entry_points

    return {ep.module for group in ENTRY_POINT_GROUPS for ep in entry_points(group=group)}


def _check_name(name) -> str:
    if not isinstance(name, str) or not all(p.isidentifier() for p in name.split(".")):
        raise UntrustedModule(f"not a module name: {name!r}")
    return name


def is_own(module: str) -> bool:
    """Whether ``module`` is one of :data:`OWN_MODULES`."""
    return module in OWN_MODULES


def trusted(module: str) -> bool:
    """Whether a file naming ``module`` may make this process import it."""
    return is_own(module) or module in user_modules() or module in entry_point_modules()


def named_module(module, what: str) -> ModuleType:
    """The module a file names for ``what`` (e.g. "term 'Tether' in run.traj"): the one
    already imported, or imported now if :func:`trusted`; else :class:`UntrustedModule`.
    An ImportError of a trusted module becomes a ValueError naming it."""
    _check_name(module)
    if module == "__main__":  # a script's class: this process's __main__ is another
        raise UntrustedModule(f"{what} was defined in a script (__main__): put the class "
                              "in a module and import it (or name it in ASE_SHEET_MODULES)")
    loaded = sys.modules.get(module)
    if loaded is not None:
        return loaded
    if not trusted(module):
        raise UntrustedModule(
            f"{what} names the module {module!r}, which is not imported: a file never "
            "chooses what code runs.  If you trust it, import it first (its "
            "register_term/register_scene calls run), name it in ASE_SHEET_MODULES, call "
            "ase_sheet.trust.allow_modules, or offer it by an entry point of group "
            "ase_sheet.terms / ase_sheet.scenes")
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f"{what}: cannot import its module {module!r} ({exc}); make it "
                         "importable (PYTHONPATH) to rebuild it") from exc
