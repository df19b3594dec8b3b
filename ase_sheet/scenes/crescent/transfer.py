"""Moving a crescent state between lattices: prolongation onto half the spacing,
restriction onto twice it, and the similar scene on the new lattice (paper Sec. IV.A's
lattice check)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from ase import Atoms

from ...mesh.lattice import rest_positions
from ..base import scene_of


def prolong(coarse_positions: np.ndarray, coarse_side: int) -> np.ndarray:
    """Positions on a hexagonal sheet of side 2*coarse_side from one of coarse_side.

    The fine lattice has half the spacing: a fine node is a coarse node or the
    midpoint of a coarse edge, and takes that node's (or the edge's mean) position,
    doubled so that lengths stay in the fine lattice's units.
    """
    sc, sf = int(coarse_side), 2 * int(coarse_side)
    cidx = -np.ones((2 * sc + 1, 2 * sc + 1), dtype=np.int64)
    n = 0
    for J in range(-sc, sc + 1):
        for I in range(-sc, sc + 1):
            if abs(I + J) <= sc:
                cidx[I + sc, J + sc] = n
                n += 1
    if n != len(coarse_positions):
        raise ValueError(f"{len(coarse_positions)} positions do not form a sheet of side {sc}")
    fine = []
    for j in range(-sf, sf + 1):
        for i in range(-sf, sf + 1):
            if abs(i + j) > sf:
                continue
            if i % 2 == 0 and j % 2 == 0:
                a = b = cidx[i // 2 + sc, j // 2 + sc]
            elif j % 2 == 0:  # along a1
                a, b = cidx[(i - 1) // 2 + sc, j // 2 + sc], cidx[(i + 1) // 2 + sc, j // 2 + sc]
            elif i % 2 == 0:  # along a2
                a, b = cidx[i // 2 + sc, (j - 1) // 2 + sc], cidx[i // 2 + sc, (j + 1) // 2 + sc]
            else:  # along a2 - a1
                a = cidx[(i + 1) // 2 + sc, (j - 1) // 2 + sc]
                b = cidx[(i - 1) // 2 + sc, (j + 1) // 2 + sc]
            fine.append((a, b))
    ab = np.array(fine)
    return coarse_positions[ab[:, 0]] + coarse_positions[ab[:, 1]]  # 2 * mean


def restrict(fine_positions: np.ndarray, fine_side: int) -> np.ndarray:
    """Positions on a hexagonal sheet of side fine_side/2 from one of fine_side: every
    other node (twice the spacing), lengths halved to stay in the coarse lattice's
    units.  The inverse of :func:`prolong` on the nodes both lattices share."""
    sf = int(fine_side)
    if sf % 2:
        raise ValueError(f"restrict needs an even side, got {sf}")

    def codes(side: int, scale: int) -> np.ndarray:
        flat = rest_positions({"lattice": "hexagonal", "side": side, "spacing": 1.0})
        j = np.rint(flat[:, 1] / (math.sqrt(3) / 2)).astype(np.int64)
        i = np.rint(flat[:, 0] - j / 2).astype(np.int64)
        return (scale * i + sf) * (2 * sf + 1) + (scale * j + sf)

    fine, coarse = codes(sf, 1), codes(sf // 2, 2)
    if len(fine_positions) != len(fine):
        raise ValueError(f"{len(fine_positions)} positions do not form a sheet of side {sf}")
    order = np.argsort(fine)
    return fine_positions[order[np.searchsorted(fine[order], coarse)]] / 2.0


#: Amplitude factor per doubling of the sheet in lattice units at fixed xi (see
#: :func:`similar_scene`).
SIMILARITY_AMPLITUDE = 512.0


def similar_scene(atoms: Atoms, factor: float, amplitude: float | None = None) -> Atoms:
    """The same physical scene on a lattice ``factor`` (2 or 1/2) times finer: side, h
    and S times ``factor`` in lattice units, positions prolonged or restricted from
    ``atoms`` (the same shape in units of h), A times 512 per doubling unless given.

    Why 512 (the paper's Sec. IV.A check, halving a): at fixed xi the push of a centre
    on a sheet at distance d sums A d^-8 over the nodes near it, whose density is fixed
    in units of a, so doubling d costs 2^8; and the force needed for the same shape
    doubles (bending ~ h^2 over a lever arm ~ S).  A start, not an answer: match beta
    with :func:`find_amplitude` (measured: beta 2.712 against 2.742 at side 120).
    """
    scene: Any = scene_of(atoms)  # a crescent's (its parameters are read below)
    side = int(scene.side)
    if factor == 2:
        pos = prolong(atoms.positions, side)
    elif factor == 0.5:
        pos = restrict(atoms.positions, side)
    else:
        raise ValueError(f"factor must be 2 or 0.5, got {factor!r}")
    amp = scene.amplitude * SIMILARITY_AMPLITUDE ** math.log2(factor)
    new = scene.replace(
        side=int(round(side * factor)),
        thickness=scene.thickness * factor,
        separation=scene.separation * factor,
        amplitude=amp if amplitude is None else amplitude,
        span=None if scene.span is None else scene.span * factor,
    ).build()
    new.positions = pos
    return new
