"""Red-green refinement of a flat triangulated sheet: finer where a scene needs it.

``refine(sheet, where)`` splits each chosen triangle into four (red: the edge
midpoints joined, spacing halved, the same shape) and closes the mesh conformingly: a
triangle with two or three split edges is refined red as well (repeated until none is
left), a triangle with one split edge is bisected from that edge's midpoint to the
opposite node (green).  No node hangs on an edge.  Repeat ``refine`` for more levels;
a level's region must lie inside the previous level's red region (green triangles are
never split again: a green triangle split once more would be a sliver).

Regions are chosen by triangle: a boolean mask (T,), triangle indices, or a
predicate called with the (T, 2) triangle centroids.  A predicate symmetric in y keeps
the sheet mirror-symmetric about y = 0 (red and green splits are geometric), so
:class:`~ase_sheet.MirrorSymmetry` applies.  The result is a general sheet
(:func:`~ase_sheet.mesh.lattice.sheet_from_triangles`): its triangles and rest lengths
travel with the atoms through ``.traj`` and ``ase.db``.  Lattice units throughout.

Red-green closure: Bank, Sherman & Weiser (1983), "Refinement algorithms and data
structures for regular local mesh refinement".
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from ase import Atoms

from ..budget import require_build
from .lattice import INFO_KEY, Topology, bond_indices, sheet_from_triangles

#: A graded sheet's descriptor says ``{CLOSURE_KEY: RED_GREEN}`` (set by :func:`refine`).
CLOSURE_KEY = "closure"
RED_GREEN = "red-green"
SHAPE_TOL = 1e-9  #: relative: rest sides of a graded sheet are midpoints of exact bonds


def is_graded(topo: Topology) -> bool:
    """True for a sheet made by :func:`~ase_sheet.mesh.refinement.refine`."""
    return topo.descriptor.get(CLOSURE_KEY) == RED_GREEN


def triangle_sides(topo: Topology) -> tuple[np.ndarray, np.ndarray]:
    """((T, 3) rest lengths, (T, 3) bond indices) of sides (ab, bc, ca) of each
    triangle (a, b, c)."""
    tri = topo.triangles
    idx = bond_indices(topo.bonds, topo.n_nodes, tri, np.roll(tri, -1, axis=1))
    return topo.rest_lengths[idx], idx


def closure_triangles(topo: Topology) -> np.ndarray:
    """Indices of the triangles that are not equilateral at rest (a graded sheet's
    closure triangles)."""
    sides, _ = triangle_sides(topo)
    return np.flatnonzero(np.ptp(sides, axis=1) > SHAPE_TOL * sides.max(axis=1))


#: Triangles whose angles differ from 60 degrees by more than this (rad) are closure
#: (green) triangles: refine() refuses to split them again.
EQUILATERAL_TOL = 1e-6


def _angles(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(T, 3) interior angles (rad) at each triangle's three nodes."""
    out = np.empty(tri.shape)
    for k in range(3):
        a, b, c = p[tri[:, k]], p[tri[:, (k + 1) % 3]], p[tri[:, (k + 2) % 3]]
        u, v = b - a, c - a
        cos = np.einsum("ij,ij->i", u, v) / (np.linalg.norm(u, axis=1)
                                               * np.linalg.norm(v, axis=1))
        out[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
    return out


def _selection(where, centroids: np.ndarray) -> np.ndarray:
    n = len(centroids)
    if callable(where):
        mask = np.asarray(where(centroids), dtype=bool)
        if mask.shape != (n,):
            raise ValueError(f"the region predicate must return ({n},) booleans, "
                             f"got shape {mask.shape}")
        return mask
    where = np.asarray(where)
    if where.dtype == bool:
        if where.shape != (n,):
            raise ValueError(f"a triangle mask must have shape ({n},), got {where.shape}")
        return where.copy()
    if where.size and (where.min() < 0 or where.max() >= n):
        raise ValueError(f"triangle indices must lie in [0, {n}), got {where.min()}..."
                         f"{where.max()}")
    mask = np.zeros(n, dtype=bool)
    mask[where.astype(np.int64)] = True
    return mask


def refine(sheet: Atoms, where: Callable | np.ndarray) -> Atoms:
    """A new flat sheet: ``sheet``'s triangles in ``where`` refined red, the rest
    closed conformingly (module docstring).  ``sheet`` must be flat and at rest (a
    reference mesh, not a relaxed state: carry a state over with
    :func:`~ase_sheet.mesh.shapes.interpolate`).  Raises ValueError when a chosen or a
    closing triangle is a closure triangle of an earlier level."""
    topo = Topology.from_atoms(sheet)
    p = sheet.get_positions()
    tri = topo.triangles
    if np.abs(p[:, 2]).max() > 1e-12:
        raise ValueError("refine() takes a flat reference sheet (z = 0); carry a "
                         "deformed state over with meshes.interpolate")
    bonds = topo.bonds
    length = np.linalg.norm(p[bonds[:, 0]] - p[bonds[:, 1]], axis=1)
    if np.abs(length - topo.rest_lengths).max() > 1e-9 * length.max():
        raise ValueError("refine() takes a sheet at rest (its bonds at their rest lengths)")
    n, nt = len(p), len(tri)
    red = _selection(where, p[tri].mean(axis=1)[:, :2])
    # each triangle's sides (ab, bc, ca) as bond indices
    sides = bond_indices(bonds, n, tri, np.roll(tri, -1, axis=1))
    equilateral = np.abs(_angles(p, tri) - np.pi / 3).max(axis=1) <= EQUILATERAL_TOL
    split = np.zeros(len(bonds), dtype=bool)
    while True:
        bad = red & ~equilateral
        if bad.any():
            raise ValueError(
                f"{int(bad.sum())} triangle(s) to refine red are closure triangles of an "
                "earlier level: choose a region inside the previous level's refined "
                "region, at least one triangle in from its edge")
        split[:] = False
        split[sides[red].ravel()] = True
        count = split[sides].sum(axis=1)
        more = ~red & (count >= 2)
        if not more.any():
            break
        red |= more
    green = ~red & (count == 1)
    if (green & ~equilateral).any():
        raise ValueError("the region's closure would split a closure triangle of an "
                         "earlier level: keep the region one triangle inside it")
    # new nodes at the split edges' midpoints (renumbered by rows below)
    mid = -np.ones(len(bonds), dtype=np.int64)
    new_bonds = np.flatnonzero(split)
    require_build(n + len(new_bonds), f"refine ({n} nodes, {int(red.sum())} triangles red)")
    mid[new_bonds] = n + np.arange(len(new_bonds))
    pos = np.concatenate([p, 0.5 * (p[bonds[new_bonds, 0]] + p[bonds[new_bonds, 1]])])
    out = [tri[~red & ~green]]
    a, b, c = (tri[red, k] for k in range(3))
    mab, mbc, mca = (mid[sides[red, k]] for k in range(3))
    # counter-clockwise kept: three corners and the middle triangle
    out += [np.stack(t, axis=1) for t in
            ((a, mab, mca), (mab, b, mbc), (mca, mbc, c), (mab, mbc, mca))]
    g = np.flatnonzero(green)
    k = np.argmax(split[sides[g]], axis=1)  # which side (u, v) is split, w opposite
    u, v, w = (tri[g, (k + s) % 3] for s in range(3))
    m = mid[sides[g, k]]
    out += [np.stack((u, m, w), axis=1), np.stack((m, v, w), axis=1)]
    new = np.concatenate(out).astype(np.int64)
    if len(new) != nt + 3 * int(red.sum()) + int(green.sum()):
        raise AssertionError("refine: triangle count does not add up")
    # nodes numbered row by row (y, then x: the hexagonal sheet's own order) and the
    # triangles sorted by their nodes, so that the kernels walk memory in order (in
    # split-edge order the a/8 crescent sheet's kernel per node cost 1.21-1.33x side
    # 60's, now 1.08-1.13x; docs/results/graded_crescent.md)
    order = np.lexsort((pos[:, 0], np.round(pos[:, 1], 9)))
    label = np.empty(len(order), dtype=np.int64)
    label[order] = np.arange(len(order))
    pos, new = pos[order], label[new]
    new = new[np.lexsort((new.max(axis=1), new.min(axis=1)))]
    sheet = sheet_from_triangles(pos, new)
    # the calculator gives closure triangles the lattice's membrane (graded_moduli);
    # measurements find the flat lattice (rows, the line of symmetry) in "flat"
    sheet.info[INFO_KEY][CLOSURE_KEY] = RED_GREEN
    sheet.info[INFO_KEY]["flat"] = pos[:, :2].copy()
    return sheet


def local_spacing(sheet: Atoms) -> np.ndarray:
    """(N,) each node's shortest rest bond length (a): the local lattice spacing."""
    topo = Topology.from_atoms(sheet)
    out = np.full(len(sheet), np.inf)
    np.minimum.at(out, topo.bonds[:, 0], topo.rest_lengths)
    np.minimum.at(out, topo.bonds[:, 1], topo.rest_lengths)
    return out


def area_weights(sheet: Atoms, spacing: float = 1.0) -> np.ndarray:
    """(N,) each node's share of the sheet's area (a third of each flat triangle it is
    a corner of) in units of an interior node's share on the uniform lattice of
    ``spacing``, sqrt(3)/2 spacing^2: 1 inside a uniform sheet, 1/4 inside a region
    refined once, less on the boundary.  The node weights that make a one-body term act
    per area (``RepulsivePotential(..., weights=)``), so that refining changes no
    physics.  From the sheet's current positions: pass the flat reference sheet."""
    topo = Topology.from_atoms(sheet)
    p = sheet.get_positions()
    t = topo.triangles
    area = 0.5 * np.linalg.norm(np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]),
                                axis=1)
    out = np.zeros(len(sheet))
    for k in range(3):
        np.add.at(out, t[:, k], area / 3.0)
    return out / (np.sqrt(3.0) / 2.0 * spacing**2)
