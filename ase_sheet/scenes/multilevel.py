"""A multilevel cold start: relax the same physical scene on coarser lattices first.

A scene that offers :meth:`~.base.Scene.coarser` (a similar scene on a lattice of twice
the spacing) and :meth:`~.base.Scene.prolong` (its state carried onto the finer
lattice) can start cold from the coarsest level: each level costs a fraction of the
next (a quarter of the nodes), and the finer level starts from the coarser one's
shape instead of a guess.  The coarse states are starts, never results: the caller
relaxes the sheet this returns, and a coarse state that fails its scene's check (the
sheet on another branch) is dropped for the scene's own cold start.
:func:`cold_relax` does the whole cold start (the CLI's, every study's): the coarse
levels, the relaxation, the check, and the scene's own start again when the state
reached from a coarse level fails the check (seen on the d-cone at R = 12: no lifted
sector).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

from ase import Atoms

from ..outputs import check_output
from ..relaxation import Prelude, Recording, RelaxResult, relax
from .base import Scene, SceneCheck, scene_of

#: Force tolerance (k a) of the coarser levels: a start needs no more (measured on the
#: standard crescent: the same final state as with 1e-9, 310 coarse Newton steps
#: instead of 312).
COARSE_FMAX = 1e-6


#: Newton options of every coarse level, before the scene's own ``coarse_options``: a
#: coarse level starts far from its minimum (the cone, or a prolongation), where the
#: first factorisation's shift ramp is long (SheetNewton's ``shift_bound``).
COARSE_OPTIONS = {"shift_bound": True}


class ColdStartStopped(RuntimeError):
    """A coarse level's state escaped its scene (neither the scene's state nor another
    branch of it): the finer sheet, the same physical scene from the same start, would
    end the same way (``report``: :func:`multilevel_start`'s, ``check``: the level's)."""

    def __init__(self, message: str, report: list, check: SceneCheck):
        super().__init__(message)
        self.report, self.check = report, check


def levels_of(scene: Scene, levels: int, at_most: bool = False) -> list[Scene]:
    """``[scene, scene.coarser(), ...]`` with ``levels`` coarser scenes; when the scene
    offers fewer, ValueError naming how many (``at_most``: the ones it offers)."""
    if isinstance(levels, bool) or not isinstance(levels, int) or levels < 0:
        raise ValueError(f"levels must be an int >= 0, got {levels!r}")
    chain = [scene]
    for _ in range(levels):
        coarser = chain[-1].coarser()
        if coarser is None and at_most:
            break
        if coarser is None:
            raise ValueError(f"{scene.name}: this scene offers {len(chain) - 1} coarser "
                             f"level(s), not {levels}")
        chain.append(coarser)
    return chain


def multilevel_start(scene: Scene, levels: int, start: str | None = None,
                     fmax: float = COARSE_FMAX, log=None, stop_on_escape: bool = False
                     ) -> tuple[Atoms, list[dict]]:
    """A start for ``scene``: its ``levels`` coarser scenes relaxed in turn from the
    coarsest one's ``start`` (Newton with relax()'s L-BFGS prelude on the coarsest,
    plain Newton after each prolongation, each with the level's ``coarse_options``) to
    ``fmax``, the last prolonged onto ``scene``'s sheet.  ``levels = 0`` is
    ``scene.build(start)``.

    Returns ``(atoms, report)``: the unrelaxed sheet of ``scene`` and one dict per
    coarse level (nodes, status, energy, steps, wall time, the check's verdict).  When
    a level's state fails its scene's check, the report says so and ``atoms`` is
    ``scene.build(start)`` instead: a coarse branch must not choose the fine one.
    With ``stop_on_escape``, a coarsest level that escaped (its check neither ok nor a
    branch) raises :class:`ColdStartStopped` instead: it is the similar scene from the
    same start, within the range its :meth:`~.base.Scene.coarser` keeps faithful, so
    the finer sheet would escape too (``ase-sheet crescent --side 120`` ran 8 min so).
    """
    chain = levels_of(scene, levels)
    if levels == 0:
        return scene.build(start), []
    report: list[dict] = []
    atoms = chain[-1].build(start)
    for depth, level in enumerate(reversed(chain[1:])):
        t0 = time.perf_counter()
        if depth:
            atoms = level.prolong(atoms)
        options = {**COARSE_OPTIONS, **level.coarse_options}
        # a coarse state is a start, not a result: no verdict
        result = relax(atoms, fmax=fmax, net_tol=fmax, log=log,
                       prelude=Prelude() if depth == 0 else None, certify=False, **options)
        check = level.check(atoms)
        report.append({
            "level": levels - depth, "nodes": len(atoms), "status": result.status,
            "energy": result.energy, "fmax": result.fmax,
            "steps": [(s["method"], s["steps"]) for s in result.stages],
            "wall_time": time.perf_counter() - t0, "check": check.message, "ok": check.ok,
        })
        if log is not None:
            log.write(f"level {levels - depth} ({len(atoms)} nodes): {result.status}, "
                      f"E {result.energy:.10e}, {check.message}, "
                      f"{report[-1]['wall_time']:.1f} s\n")
        if not check.ok and not check.branch and stop_on_escape and depth == 0:
            raise ColdStartStopped(
                f"the cold start stopped at level {levels - depth} ({len(atoms)} nodes, "
                f"{report[-1]['wall_time']:.1f} s): {check.message}; the finer sheet is the "
                "same scene from the same start and would end so too", report, check)
        if not check.ok:
            report[-1]["dropped"] = True
            if log is not None:
                log.write("the coarse state fails the scene's check: cold start instead\n")
            return scene.build(start), report
    return scene.prolong(atoms), report


def cold_relax(scene: Scene, levels: int | None = None, start: str | None = None, *,
               prepare=None, check_options: dict | None = None, log=None,
               stop_on_escape: bool = False, **relax_options
               ) -> tuple[Atoms, RelaxResult, SceneCheck, list[dict], Any]:
    """Relax ``scene`` from scratch: from ``levels`` coarser levels (None: the scene's
    default :attr:`~.base.Scene.coarse_levels`, at most what it offers; 0: from
    ``start``), without the L-BFGS prelude after a prolongation (measured on the
    standard crescent: 42 s in all without it, 49 s with it, the same state).
    ``prepare(atoms)``, if given, runs before the relaxation (e.g. holding a quantity)
    and its return value is passed back; ``relax_options`` go to :func:`relax`,
    ``check_options`` to the scene's check, ``log`` (a stream, None: quiet) gets every
    level's progress; ``stop_on_escape``: :func:`multilevel_start`'s.

    Returns ``(atoms, result, check, coarse, prepared)``; ``coarse`` is
    :func:`multilevel_start`'s report, its last entry with ``"fine_check"`` when the
    state reached from it failed the check and the relaxation was done again from
    ``start``.  ValueError for more levels than the scene offers.
    """
    if levels is None:
        levels = len(levels_of(scene, scene.coarse_levels, at_most=True)) - 1
    rec = relax_options.get("trajectory")
    if rec is not None:  # checked before the first level, not after it
        rec = Recording(rec) if isinstance(rec, str) else rec
        if not rec.checked:
            check_output(rec.path, rec.overwrite)
        relax_options["trajectory"] = replace(rec, checked=True)
    atoms, coarse = multilevel_start(scene, levels, start, log=log,
                                     stop_on_escape=stop_on_escape)
    from_coarse = bool(coarse) and not coarse[-1].get("dropped")

    def once(atoms, prelude, **again):
        prepared = prepare(atoms) if prepare is not None else None
        result = relax(atoms, prelude=prelude, log=log, **{**relax_options, **again})
        return result, scene_of(atoms).check(atoms, **(check_options or {})), prepared

    result, check, prepared = once(atoms, None if from_coarse else Prelude())
    if from_coarse and not check.ok:
        coarse[-1]["fine_check"] = check.message
        if log is not None:
            log.write(f"the state relaxed from the coarser level fails the check "
                      f"({check.message}): again from the start state\n")
        atoms = scene.build(start)
        # the first try's trajectory is this call's own (wherever it went): the retry
        # replaces it
        again = {} if rec is None else {"trajectory": replace(
            relax_options["trajectory"], path=result.trajectory, overwrite=True)}
        result, check, prepared = once(atoms, Prelude(), **again)
    return atoms, result, check, coarse, prepared
