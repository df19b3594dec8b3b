"""Named supports for a sheet's edge: the nodes a clamp holds and the constraint that
holds them.  The other supports are terms (``RingSupport``, ``LineSupport``: one-sided
edges the sheet rests on) or constraints ASE has (``FixCartesian``) or we have
(``MirrorSymmetry``); docs/guide/boundary_conditions.md measures each against plate
theory and says where it acts."""

from __future__ import annotations

import math
import numbers

import numpy as np
from ase import Atoms
from ase.constraints import FixAtoms
from scipy.spatial import cKDTree

from .mesh.refinement import local_spacing
from .mesh.shapes import boundary_edges


def edge_rows(atoms: Atoms, rows: int = 2, where=None) -> np.ndarray:
    """Sorted indices of the nodes in the outer ``rows`` rows of the sheet (rows=1: the
    boundary nodes): those within (rows - 1) x 0.9 local spacings of the boundary line
    (the rest sheet's boundary edges, in the plane), so that on a straight edge each
    row is one row of the lattice (sqrt3/2 spacing deep) and on a jagged rim the held
    band has a smooth inner edge.  ``where``: None for the whole boundary, or a function
    of the positions (N, 3) -> (N,) bool picking the boundary nodes to hold from
    (``lambda p: p[:, 0] > 9``: one straight edge of a rectangle)."""
    if isinstance(rows, bool) or not isinstance(rows, numbers.Real) \
            or not math.isfinite(rows) or int(rows) != rows or rows < 1:
        raise ValueError(f"rows must be a whole number >= 1, got {rows!r}")
    p = atoms.get_positions()[:, :2]
    edges = boundary_edges(atoms)
    if where is not None:
        mask = np.asarray(where(atoms.get_positions()), dtype=bool)
        if mask.shape != (len(atoms),):
            raise ValueError(f"where must give one bool per node ({len(atoms)}), got "
                             f"shape {mask.shape}")
        edges = edges[mask[edges].all(axis=1)]
        if len(edges) == 0:
            raise ValueError("where selects no boundary edge (both ends of one)")
    held = np.zeros(len(atoms), dtype=bool)
    held[np.unique(edges)] = True
    if rows > 1:
        depth = (int(rows) - 1) * 0.9 * local_spacing(atoms)
        held |= _distance_to_segments(p, p[edges[:, 0]], p[edges[:, 1]]) <= depth
    return np.flatnonzero(held)


def _distance_to_segments(points: np.ndarray, a: np.ndarray, b: np.ndarray,
                          candidates: int = 8) -> np.ndarray:
    """(N,) each point's distance to the nearest of the segments a-b (M, 2), looked
    for among the segments whose midpoints are nearest it."""
    tree = cKDTree(0.5 * (a + b))
    _, near = tree.query(points, k=min(candidates, len(a)))
    near = near.reshape(len(points), -1)
    ab = b[near] - a[near]
    t = np.einsum("nkc,nkc->nk", points[:, None] - a[near], ab) / np.maximum(
        np.einsum("nkc,nkc->nk", ab, ab), 1e-300)
    foot = a[near] + np.clip(t, 0.0, 1.0)[..., None] * ab
    return np.linalg.norm(points[:, None] - foot, axis=2).min(axis=1)


def clamped_edge(atoms: Atoms, rows: int = 2, where=None) -> FixAtoms:
    """A clamped edge: ``FixAtoms`` on the :func:`edge_rows` (two rows hold the slope:
    one row alone is a hinge that the lattice's zigzag makes nearly a clamp).  Where it
    acts: docs/guide/boundary_conditions.md (on a disc, at the rim's smallest radius to
    within 0.1 a, 0.06 a from R = 20 a on, under a point load and a pressure)."""
    return FixAtoms(indices=edge_rows(atoms, rows, where))
