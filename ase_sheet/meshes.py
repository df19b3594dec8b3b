"""Sheets of other shapes, cut from the triangular lattice (equilateral triangles, so
``thickness`` -> J holds), and their boundaries.

    disc(radius)  annulus(inner, outer)  rectangle(width, height)
    boundary_edges(atoms)  boundary_nodes(atoms)

Lengths in lattice units (``spacing`` a = 1 by default); the sheet lies flat in z = 0,
centred on the origin, with bonds along x.
"""

from __future__ import annotations

import math

import numpy as np
from ase import Atoms

from .lattice import Topology, hexagonal_sheet, sheet_from_triangles


def cut(sheet: Atoms, keep: np.ndarray) -> Atoms:
    """The part of ``sheet`` made of the triangles whose three nodes ``keep`` (N,) holds,
    renumbered; nodes left without a triangle are dropped."""
    topo = Topology.from_atoms(sheet)
    keep = np.asarray(keep, dtype=bool)
    if keep.shape != (len(sheet),):
        raise ValueError(f"keep must be a boolean mask of {len(sheet)} nodes")
    tri = topo.triangles[keep[topo.triangles].all(axis=1)]
    if len(tri) == 0:
        raise ValueError("no triangle has all three nodes kept: nothing left")
    used = np.unique(tri)
    new = -np.ones(len(sheet), dtype=np.int64)
    new[used] = np.arange(len(used))
    return sheet_from_triangles(sheet.positions[used], new[tri])


def _lattice(extent: float, spacing: float) -> Atoms:
    return hexagonal_sheet(int(math.ceil(extent / spacing)) + 2, spacing)


def _positive(name: str, value: float) -> float:
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive length, got {value!r}")
    return float(value)


def disc(radius: float, spacing: float = 1.0) -> Atoms:
    """The lattice nodes within ``radius`` of the origin and the triangles among them."""
    radius = _positive("radius", radius)
    hexa = _lattice(radius, spacing)
    return cut(hexa, np.linalg.norm(hexa.positions[:, :2], axis=1) <= radius + 1e-9 * spacing)


def annulus(inner: float, outer: float, spacing: float = 1.0) -> Atoms:
    """The lattice nodes with ``inner`` <= r <= ``outer`` and the triangles among them."""
    inner, outer = _positive("inner", inner), _positive("outer", outer)
    if not outer - inner >= 2 * spacing:
        raise ValueError(f"the ring must be at least two spacings wide, got {inner}..{outer}")
    hexa = _lattice(outer, spacing)
    r = np.linalg.norm(hexa.positions[:, :2], axis=1)
    tol = 1e-9 * spacing
    return cut(hexa, (r >= inner - tol) & (r <= outer + tol))


def rectangle(width: float, height: float, spacing: float = 1.0) -> Atoms:
    """The lattice nodes with |x| <= width/2 and |y| <= height/2 (a strip when one is
    much longer) and the triangles among them; bonds along x."""
    width, height = _positive("width", width), _positive("height", height)
    hexa = _lattice(math.hypot(width, height), spacing)
    p = hexa.positions
    tol = 1e-9 * spacing
    return cut(hexa, (np.abs(p[:, 0]) <= width / 2 + tol) & (np.abs(p[:, 1]) <= height / 2 + tol))


def boundary_edges(atoms: Atoms) -> np.ndarray:
    """(E, 2) the bonds that belong to one triangle only (the sheet's rim and holes)."""
    topo = Topology.from_atoms(atoms)
    tri = topo.triangles
    edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(edges, axis=0, return_counts=True)
    return uniq[count == 1]


def boundary_nodes(atoms: Atoms) -> np.ndarray:
    """Sorted indices of the nodes on the boundary (ends of :func:`boundary_edges`)."""
    return np.unique(boundary_edges(atoms))
