"""Reading what earlier versions wrote: every upgrade of a stored record in one place.

A store row of 0.1.0 before scenes were named carries no ``scene`` key and no
``data["scene"]`` record: its scene is the crescent and its parameters are
``data["measurements"]["scene"]``; its held quantity's trials are
``data["amplitude_search"]``.  ``tests/test_compat.py`` reads such a row, written by
that version (``tests/data/store_before_scenes.db``).
"""

from __future__ import annotations

from typing import Any

#: The one scene there was before scenes were named.
FIRST_SCENE = "crescent"


def row_scene(row) -> dict[str, Any]:
    """``{"name", "module", "parameters"}`` of a stored state's scene (module None for
    the package's own scenes)."""
    rec = row.data.get("scene")
    if isinstance(rec, dict) and "parameters" in rec:
        return {"name": rec.get("name", FIRST_SCENE), "module": rec.get("module"),
                "parameters": dict(rec["parameters"])}
    return {"name": row.get("scene", FIRST_SCENE), "module": None,
            "parameters": dict(row.data["measurements"]["scene"])}


def row_search(row) -> list[dict]:
    """The held quantity's trials of a stored point ([] if none)."""
    return list(row.data.get("search") or row.data.get("amplitude_search") or [])
