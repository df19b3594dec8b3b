"""Sheets of other shapes, cut from the triangular lattice (equilateral triangles at
rest, so ``thickness`` -> J holds), and their boundaries.

    disc(radius)  annulus(inner, outer)  rectangle(width, height)
    boat(length, width, apex_distance)        (two wedges cut out, edges joined)
    boundary_edges(atoms)  boundary_nodes(atoms)

Lengths in lattice units (``spacing`` a = 1 by default); the sheet lies flat in z = 0,
centred on the origin, with bonds along x.
"""

from __future__ import annotations

import math

import numpy as np
from ase import Atoms

from ..budget import hexagon_nodes, require_build
from .lattice import Topology, hexagonal_sheet, lattice_box, sheet_from_triangles

_INRADIUS = math.sqrt(3.0) / 2.0  # a hexagon's inradius per unit side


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


def _lattice(extent: float, spacing: float, what: str) -> Atoms:
    """The hexagonal sheet a shape ``what`` reaching ``extent`` (a) from the origin is cut
    from: its inradius, side spacing sqrt3/2, at least ``extent`` plus two spacings (a
    side of extent / spacing clipped discs above 13 spacings to a hexagon); refused
    before it is built when it cannot fit in memory."""
    spacing = _positive("spacing", spacing)
    side = int(math.ceil(extent / (spacing * _INRADIUS))) + 2
    require_build(hexagon_nodes(side), f"{what} (cut from a hexagon of side {side})")
    return hexagonal_sheet(side, spacing)


def _positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not (
            np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive length, got {value!r}")
    return float(value)


def disc(radius: float, spacing: float = 1.0) -> Atoms:
    """The lattice nodes within ``radius`` of the origin and the triangles among them."""
    spacing = _positive("spacing", spacing)
    radius = _positive("radius", radius)
    hexa = _lattice(radius, spacing, f"disc(radius={radius:g}, spacing={spacing:g})")
    return cut(hexa, np.linalg.norm(hexa.positions[:, :2], axis=1) <= radius + 1e-9 * spacing)


def annulus(inner: float, outer: float, spacing: float = 1.0) -> Atoms:
    """The lattice nodes with ``inner`` <= r <= ``outer`` and the triangles among them."""
    spacing = _positive("spacing", spacing)
    inner, outer = _positive("inner", inner), _positive("outer", outer)
    if not outer - inner >= 2 * spacing:
        raise ValueError(f"the ring must be at least two spacings wide, got {inner}..{outer}")
    hexa = _lattice(outer, spacing, f"annulus({inner:g}, {outer:g}, spacing={spacing:g})")
    r = np.linalg.norm(hexa.positions[:, :2], axis=1)
    tol = 1e-9 * spacing
    return cut(hexa, (r >= inner - tol) & (r <= outer + tol))


def rectangle(width: float, height: float, spacing: float = 1.0) -> Atoms:
    """The lattice nodes with |x| <= width/2 and |y| <= height/2 (a strip when one is
    much longer) and the triangles among them; bonds along x.  The rows lie sqrt3/2
    spacings apart, so the sheet is as high as the most rows that fit (``rectangle(60,
    10)`` is 8.66 a high: rows at y = 0, +-0.866, ..., +-4.33)."""
    spacing = _positive("spacing", spacing)
    width, height = _positive("width", width), _positive("height", height)
    return _box(width / 2, height / 2, spacing)


def _box(half_x: float, half_y: float, spacing: float) -> Atoms:
    """The sheet of :func:`~.lattice.lattice_box`: its triangles, and the nodes they use."""
    pos, tri = lattice_box(half_x, half_y, spacing)
    if len(tri) == 0:
        raise ValueError(f"a box of {2 * half_x:g} x {2 * half_y:g} a holds no triangle "
                         f"at spacing {spacing:g}")
    used = np.unique(tri)
    new = -np.ones(len(pos), dtype=np.int64)
    new[used] = np.arange(len(used))
    return sheet_from_triangles(pos[used], new[tri])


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


def boat(length: float, width: float, apex_distance: float, spacing: float = 1.0,
         fold: float = 1.0) -> Atoms:
    """Lobkovsky's ridge "boat" (Science 1995): a ``length`` x ``width`` sheet with two
    60-degree wedges cut out, apexes on the x axis ``apex_distance`` apart (rounded to
    the lattice: a multiple of 2 sqrt(3) spacings) and opening outwards along -x and
    +x, each wedge's cut edges joined.  The rest state is the lattice (every bond one
    ``spacing``: two cone points of 60-degree deficit, a ridge between them along x);
    the positions are a start, the sheet folded by ``fold`` rad about the x axis with
    the joined nodes midway.  Bonds run along y, so the cuts follow lattice lines."""
    spacing = _positive("spacing", spacing)
    length, width = _positive("length", length), _positive("width", width)
    k = int(round(apex_distance / (2 * math.sqrt(3) * spacing)))
    if k < 1:
        raise ValueError(f"apex_distance must be at least 2 sqrt(3) spacings, got {apex_distance}")
    half = k * math.sqrt(3) * spacing  # apex x on the lattice
    if not half + 2 * spacing < length / 2:
        raise ValueError("the apexes must lie inside the sheet (apex_distance < length)")
    sheet = _box(width / 2, length / 2, spacing)  # turned below: bonds along y
    pos = sheet.positions.copy()
    pos[:, :2] = np.stack([-pos[:, 1], pos[:, 0]], axis=1)
    tol = 1e-9 * spacing
    topo = Topology.from_atoms(sheet)
    tri = topo.triangles
    cen = pos[tri].mean(axis=1)
    drop = np.zeros(len(tri), dtype=bool)
    merge = np.arange(len(pos))
    for sign in (1.0, -1.0):  # apex at x = sign*half, wedge opening along sign*x
        rel = (pos[:, :2] - [sign * half, 0.0]) * [sign, 1.0]
        relc = (cen[:, :2] - [sign * half, 0.0]) * [sign, 1.0]
        drop |= (relc[:, 0] > 0) & (np.abs(relc[:, 1]) < relc[:, 0] * math.tan(math.pi / 6))
        # nodes on the lower cut edge (angle -30 deg) join their mirror on the upper one
        r = np.hypot(rel[:, 0], rel[:, 1])
        lower = np.flatnonzero((r > tol) & (np.abs(rel[:, 1] + r / 2) < 1e-6 * spacing)
                               & (rel[:, 0] > 0))
        # each lower-edge node's mirror (x, -y) on the upper edge, by rounded position
        key = {tuple(k): n for n, k in enumerate(np.round(pos[:, :2] / spacing, 6).tolist())}
        for i in lower:
            m = key.get(tuple(np.round(pos[i, :2] * [1, -1] / spacing, 6).tolist()))
            if m is not None:
                merge[i] = m
    # the start: folded about the x axis, joined nodes midway
    y = pos[:, 1]
    start = np.stack([pos[:, 0], y * math.cos(fold), np.abs(y) * math.sin(fold)], axis=1)
    joined = np.flatnonzero(merge != np.arange(len(pos)))
    start[merge[joined]] = 0.5 * (start[merge[joined]] + start[joined])
    tri = merge[tri[~drop]]
    used = np.unique(tri)
    new = -np.ones(len(pos), dtype=np.int64)
    new[used] = np.arange(len(used))
    return sheet_from_triangles(start[used], new[tri], rest_lengths=spacing)


def interpolate(points: np.ndarray, triangles: np.ndarray, values: np.ndarray,
                at: np.ndarray, order: int = 1) -> np.ndarray:
    """Values (N, k) given at the nodes (N, 2) of a triangle mesh (T, 3), interpolated
    at ``at`` (M, 2).  ``order`` 1: linearly in the triangle containing each point
    (for a point outside the mesh, extrapolated from the triangle nearest to
    containing it).  ``order`` 2: a quadratic fitted by least squares to the
    :data:`QUADRATIC_STENCIL` nearest nodes (exact for quadratic fields; a point on a
    node takes the node's value): a bent state carried onto a finer mesh starts much
    closer to its minimum (docs/results/graded_mesh.md).  Used to carry a state onto another
    mesh of the same flat domain (a finer one)."""
    from scipy.spatial import cKDTree

    points, at = np.asarray(points, float)[:, :2], np.asarray(at, float)[:, :2]
    values = np.asarray(values, float)
    if order == 2:
        return _quadratic(points, values, at, cKDTree(points))
    if order != 1:
        raise ValueError(f"interpolate: order must be 1 or 2, got {order!r}")
    tri = np.asarray(triangles, dtype=np.int64)
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    k = min(8, len(tri))
    _, cand = cKDTree((a + b + c) / 3.0).query(at, k=k)
    cand = cand.reshape(len(at), k)
    # barycentric coordinates of every point in each candidate triangle
    A, B, C = a[cand], b[cand], c[cand]
    v0, v1, v2 = B - A, C - A, at[:, None, :] - A
    den = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
    l1 = (v2[..., 0] * v1[..., 1] - v2[..., 1] * v1[..., 0]) / den
    l2 = (v0[..., 0] * v2[..., 1] - v0[..., 1] * v2[..., 0]) / den
    lam = np.stack([1.0 - l1 - l2, l1, l2], axis=-1)
    best = np.argmax(lam.min(axis=-1), axis=1)  # inside: all >= 0; else least outside
    rows = np.arange(len(at))
    t, w = tri[cand[rows, best]], lam[rows, best]
    return np.einsum("mj,mjk->mk", w, values[t])


#: Nodes a quadratic prolongation fits (six coefficients).  Of an edge midpoint on the
#: triangular lattice: the 10 nodes within 1.5 spacings and 2 of the 4 at 1.80 (ties
#: broken by the k-d tree, so a mirror-symmetric state needs its images set from
#: their masters afterwards, as CrescentScene.prolong does).
QUADRATIC_STENCIL = 12


def _quadratic(points, values, at, tree) -> np.ndarray:
    """Weighted least-squares quadratic through the nearest nodes, in coordinates
    scaled by the distance to the nearest one (a well-conditioned 6 x 6 system)."""
    k = min(QUADRATIC_STENCIL, len(points))
    if k < 6:
        raise ValueError("interpolate: order 2 needs at least 6 nodes")
    d, nb = tree.query(at, k=k)
    on_node = d[:, 0] <= 1e-9 * max(float(np.ptp(points, axis=0).max()), 1.0)
    scale = np.where(on_node, d[:, 1], d[:, 0])[:, None]
    X = (points[nb] - at[:, None, :]) / scale[:, :, None]
    x, y = X[..., 0], X[..., 1]
    V = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1)  # (M, k, 6)
    w = 1.0 / (1.0 + (d / scale) ** 2)
    A = np.einsum("mk,mki,mkj->mij", w, V, V)
    B = np.einsum("mk,mki,mkc->mic", w, V, values[nb].reshape(len(at), k, -1))
    out = np.linalg.solve(A, B)[:, 0, :]
    out[on_node] = values[nb[on_node, 0]].reshape(int(on_node.sum()), -1)
    return out.reshape((len(at),) + values.shape[1:])
