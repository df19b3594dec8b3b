"""The studies ``ase-sheet study NAME`` runs: entry points of group ``ase_sheet.studies``.

Each names a factory ``f(side=...)`` returning a study with ``run(url, executor)``,
``write_report(url, out, times)``, ``scene()`` (what one worker relaxes), ``label()``
and ``all_series()``; a package of one's own adds studies in its ``pyproject.toml``.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import EntryPoint, entry_points

GROUP = "ase_sheet.studies"


def registered_studies() -> dict[str, EntryPoint]:
    """Name -> entry point of every installed study (not imported)."""
    return {ep.name: ep for ep in entry_points(group=GROUP)}


def study_factory(name: str) -> Callable:
    """The factory of study ``name``; KeyError listing the installed ones."""
    studies = registered_studies()
    if name not in studies:
        raise KeyError(f"no study {name!r}; installed: {', '.join(sorted(studies)) or 'none'}")
    return studies[name].load()
