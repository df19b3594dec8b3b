"""The crescent's levels: the coarser similar scene of a cold start, a coarse state
carried onto a finer sheet, and one more tip level about a measured tip (lattice
units; each length of the coarser scene is half the finer one's)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from ase import Atoms

from ...constraints import MirrorSymmetry
from ...mesh.lattice import Topology
from ...mesh.shapes import interpolate
from ..base import ParameterError, scene_of
from .measure import curvature_profile
from .report import LATTICE_WIDTH
from .transfer import prolong

#: A CrescentScene: the scene module imports this one, which names its class only in
#: words (no import back, not even for type hints).
CrescentScene = Any

#: Smallest potential range (a) a coarser level may have: at xi = 0.25 a (side 15 below
#: the standard scene) the sheet slipped past the centres between its nodes and the
#: relaxed state held no crescent (E 7e-10); at xi = 0.5 a (side 30) it held.
MIN_COARSE_XI = 0.5

#: Smallest side a coarser level may have: the small test scene's coarser level (side
#: 10, S = 5 a, xi = 0.5 a) escaped its potentials (the check failed and the start fell
#: back to the cone); the standard scene's (side 30) held.  Sides between: not measured.
MIN_COARSE_SIDE = 30

#: Innermost tip disc of an adaptive refinement (:meth:`CrescentScene.refined`), in
#: units of S: 20 a at S = 30 a.  A closure ring near the tip biases the width: a/2
#: discs of 7, 10, 14 a gave the side-120 width to -1.9..+1.5 %, an a/4 ring at 14 a
#: -0.7 %; with every ring at 20 a or beyond, a/2 and a/4 sheets agree with the
#: uniform ones to 0.15 % (docs/results/graded_crescent.md).
ADAPT_RADIUS = 20.0 / 30.0

#: Radial gap between successive levels' rings of an adaptive refinement, in units of
#: S (4 a at S = 30 a): each new level goes inside the innermost ring, the coarser
#: rings move out by this much.
ADAPT_GAP = 4.0 / 30.0

#: Amplitude factor of the coarser level (:meth:`CrescentScene.coarser`): with every
#: length halved in lattice units (xi too), A d^-8 sums over a quarter of the nodes,
#: so A / 256 makes the potential energy, like the stretching (k fixed) and bending
#: (J ~ h^2) energies, a quarter of the finer scene's.  Measured: the standard scene's
#: coarser level relaxes to 1.8664e-3 = 0.2503 of 7.4581e-3.
COARSER_AMPLITUDE = 1.0 / 256.0


def coarser(scene: CrescentScene) -> CrescentScene | None:
    """The next level of a cold start.  A graded scene's is the uniform sheet of its
    spacing.  A uniform scene's is the similar scene on a lattice of twice the
    spacing (side, h, S, xi and span halved in lattice units, A times
    :data:`COARSER_AMPLITUDE`) with a disc of :data:`ADAPT_RADIUS` S around the tip
    at this scene's spacing (the graded scene's coarser level is then that similar
    scene uniform); None when the side is odd or the similar scene would have side <
    :data:`MIN_COARSE_SIDE` or xi < :data:`MIN_COARSE_XI`."""
    if scene.tip_radius:
        return scene.replace(tip_radius=0.0, tip_levels=1, tip_at=None, tip_inner=None)
    if scene.side % 2 or scene.side // 2 < MIN_COARSE_SIDE or scene.xi / 2 < MIN_COARSE_XI:
        return None
    similar = scene.replace(
        side=scene.side // 2, thickness=scene.thickness / 2,
        separation=scene.separation / 2, amplitude=scene.amplitude * COARSER_AMPLITUDE,
        xi=scene.xi / 2, span=None if scene.span is None else scene.span / 2)
    # The tip crawls node by node (docs/benchmarks/cold_start.md): relaxed on the fine lattice
    # the crawl costs ~90 Newton steps of the whole sheet; on the coarse lattice
    # with the tip disc at the fine spacing it costs the same steps on a third of
    # the nodes, and the fine sheet then needs ~10 (benchmarks/bench_relax.py
    # --start cold, docs/benchmarks/relax_cold.md)
    try:
        return similar.replace(tip_radius=round(ADAPT_RADIUS * similar.separation, 2))
    except ParameterError:
        return similar


def prolong_onto(scene: CrescentScene, coarse: Atoms) -> Atoms:
    """This scene's sheet with the positions of ``coarse`` (a state of
    :func:`coarser`) carried over: coarse nodes kept, edge midpoints interpolated
    (:func:`~.transfer.prolong`), lengths doubled, or quadratically
    (:func:`~ase_sheet.mesh.shapes.interpolate` order 2) where the coarse lattice
    resolves the crescent (width >= LATTICE_WIDTH spacings); from or onto a graded
    sheet (the same side, or half it), quadratically; the mirror pin as
    ``coarse``'s."""
    source: CrescentScene = scene_of(coarse)
    pinned = any(isinstance(c, MirrorSymmetry) and c.pin is not None
                 for c in coarse.constraints)
    atoms = scene.build(pin=pinned)
    if scene.tip_radius or source.tip_radius:
        # a quadratic through the source's nearest nodes (exact on the nodes they
        # share: the tip disc of a coarser level lies on the finer lattice); the
        # standard scene onto its a/2 disc: 7 Newton steps from it, 19 from linear
        # (docs/benchmarks/prolongation.md)
        if scene.side not in (source.side, 2 * source.side):
            raise ValueError(f"prolong: a sheet of side {scene.side} cannot take a "
                             f"state of side {source.side} (same side or half)")
        scale = scene.side / source.side  # lengths in the target's lattice units
        flat = source.sheet()
        # through the constraint: images are their masters' reflections (the
        # nearest nodes of a point on y = 0 tie, so a fit alone is 4e-3 a off)
        atoms.set_positions(interpolate(scale * flat.positions[:, :2],
                                        Topology.from_atoms(flat).triangles,
                                        scale * coarse.positions,
                                        scene.sheet().positions[:, :2], order=2))
        return atoms
    if not _resolved(coarse):
        atoms.positions = prolong(coarse.positions, source.side)
        return atoms
    # a crescent the coarse lattice resolves: a quadratic through its nodes starts
    # 36x closer in energy (side 60 -> 120: 10 Newton steps instead of 27, the same
    # state; docs/results/graded_mesh.md).  An unresolved one (the standard scene's side-30
    # level, 2.8 spacings wide) keeps the midpoints: there the tip's crawl sets the
    # count; the crawl runs on the coarse level's tip disc, and this branch serves
    # scenes whose disc does not fit
    flat = source.sheet()
    atoms.set_positions(interpolate(2.0 * flat.positions,
                                    Topology.from_atoms(flat).triangles,
                                    2.0 * coarse.positions, scene.sheet().positions,
                                    order=2))
    return atoms


def refined(scene: CrescentScene, m: dict) -> CrescentScene | None:
    """One tip level more, all discs centred on the measured tip (its triangle's
    flat x), every ring kept :data:`ADAPT_RADIUS` S or more from it: the innermost
    disc stays at that radius, the coarser rings move out by :data:`ADAPT_GAP` S a
    level.  None when the discs would leave the sheet or nothing was measured."""
    x = m.get("width", {}).get("tip_flat_x")
    if x is None or not math.isfinite(x):
        return None
    levels = scene.tip_levels + 1 if scene.tip_radius else 1
    inner = round(ADAPT_RADIUS * scene.separation, 2)
    outer = round(inner + ADAPT_GAP * scene.separation * (levels - 1), 2)
    try:
        return scene.replace(tip_radius=outer, tip_levels=levels,
                             tip_inner=inner if levels > 1 else None,
                             tip_at=round(abs(float(x)), 2))
    except ParameterError:
        return None


def _resolved(atoms: Atoms) -> bool:
    """Whether a uniform state holds a crescent its lattice resolves: a tip curvature
    profile whose width is at least LATTICE_WIDTH spacings (the analysis's flag)."""
    try:
        return curvature_profile(atoms).width >= LATTICE_WIDTH
    except (ValueError, np.linalg.LinAlgError, KeyError):
        return False
