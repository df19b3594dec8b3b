"""Adaptive sheets: relax, refine where the scene's measurements say, relax again.

A scene that offers :meth:`~.base.Scene.refined` (the same physical scene on a sheet
finer where the state just measured needs it, or None) and whose
:meth:`~.base.Scene.prolong` carries a state from the coarser sheet onto the finer one
can be resolved adaptively: :func:`adapt` relaxes it, measures, asks for the next
sheet, prolongs, relaxes, and stops when the chosen measurements (any numbers of
:meth:`~.base.Scene.record`, and the energy) change by less than ``tol`` between two
levels, or when the scene offers no finer sheet.  Every level is reported, so that a
result comes with the evidence that it no longer depends on the spacing.
"""

from __future__ import annotations

import math
import time
from typing import Any

from ase import Atoms

from ..convergence import DEFAULT_FMAX
from ..relaxation import relax
from .base import Scene
from .multilevel import cold_relax


def _changes(new: dict, old: dict) -> dict:
    """Relative change of every shared quantity, |new / old - 1|."""
    return {k: abs(new[k] / old[k] - 1.0) if old[k] else math.inf
            for k in new if k in old}


def adapt(scene: Scene, atoms: Atoms | None = None, quantities=("energy",),
          tol: float = 1e-2, max_levels: int = 4, measure_options: dict | None = None,
          log=None, **relax_options) -> tuple[Atoms, Scene, list[dict]]:
    """Resolve ``scene`` adaptively (module docstring).

    ``atoms``: a relaxed state of ``scene`` to start from (None: :func:`cold_relax`).
    ``quantities``: keys of :meth:`Scene.record` (and "energy") whose relative change
    between two levels must fall below ``tol``; ``max_levels`` bounds the refinements;
    ``measure_options`` go to :meth:`Scene.measure` (hold them fixed across levels, e.g.
    a crescent's ``row_spacing``); ``relax_options`` to :func:`relax`.

    Returns ``(atoms, scene, levels)``: the finest state and its scene, and one dict per
    level (its scene parameters, nodes, wall time, Newton steps, fmax, the quantities,
    their changes from the level before, its measurements, and why the loop stopped on
    the last)."""
    options = dict(measure_options or {})
    relax_options = {"fmax": DEFAULT_FMAX, "log": None, **relax_options}
    levels: list[dict] = []
    t = time.perf_counter()
    if atoms is None:
        atoms, result, check, _, _ = cold_relax(scene, **relax_options)
    else:
        result = relax(atoms, prelude=None, **relax_options)
        check = scene.check(atoms)
    while True:
        wall = time.perf_counter() - t
        m = scene.measure(atoms, **options)
        ok = check.ok and scene.ok(m)
        values = {"energy": float(result.energy)}
        if ok:
            record = scene.record(m)
            values.update({k: float(record[k]) for k in quantities if k != "energy"})
        level: dict[str, Any] = {"scene": scene.todict(), "nodes": len(atoms), "wall_time": wall,
                 "steps": result.steps, "fmax": result.fmax, "converged": result.converged,
                 "ok": ok, "values": values,
                 "measurements": {k: v for k, v in m.items() if not k.startswith("_")}}
        if levels:
            level["changes"] = _changes(values, levels[-1]["values"])
        levels.append(level)
        if log is not None:
            ch = level.get("changes", {})
            log.write(f"level {len(levels) - 1}: {len(atoms)} nodes, {wall:.1f} s, "
                      + ", ".join(f"{k} {v:.6g}" + (f" ({ch[k]:.1e})" if k in ch else "")
                                  for k, v in values.items()) + "\n")
            log.flush()
        if not ok:
            why = check.message if not check.ok else m.get("flags", {}).get(
                "measurement_error", "the scene's measurements say it is not measurable")
            level["stopped"] = f"not measurable: {why}"
            return atoms, scene, levels
        if "changes" in level and all(level["changes"].get(k, math.inf) < tol
                                      for k in quantities):
            level["stopped"] = f"every quantity changed by < {tol:g}"
            return atoms, scene, levels
        if len(levels) > max_levels:
            level["stopped"] = f"{max_levels} refinements made, not yet within {tol:g}"
            return atoms, scene, levels
        finer = scene.refined(m)
        if finer is None:
            level["stopped"] = "the scene offers no finer sheet"
            return atoms, scene, levels
        t = time.perf_counter()
        atoms = finer.prolong(atoms)
        scene = finer
        result = relax(atoms, prelude=None, **relax_options)
        check = scene.check(atoms)
