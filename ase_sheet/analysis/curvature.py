"""Curvature tensor per triangle (paper Sec. IV.A, after DiDonna, PRE 66, 016601).

For each triangle, the six vertices of it and its three edge neighbours are placed in
the triangle's local frame (origin at its centroid, w along its unit normal, u along
a chosen in-plane direction, by default the symmetry line's x projected on the
triangle, v = w x u) and fitted exactly by

    w = b1 + b2 u + b3 v + b4 u^2 + b5 u v + b6 v^2,

giving C_uu = 2 b4, C_vv = 2 b6, C_uv = b5 (1/length).  |b2|, |b3| measure how well
the frame matches the surface (the paper finds <= 1e-2).  Signs: curvature is
positive where the surface bends towards the normal (+z for a flat sheet built by
:func:`~ase_sheet.hexagonal_sheet`).  Boundary triangles (fewer than three
neighbours) have no fit: their entries are NaN and ``valid`` is False.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ase import Atoms

from ..mesh.lattice import Topology


@dataclass
class Curvatures:
    """Per-triangle results, each (T,) unless noted (1/length for curvatures).

    c_uu, c_vv, c_uv: tensor in the (u, v) frame; k1 >= k2: principal curvatures;
    b2, b3: linear coefficients of the fit (quality); centroid (T, 3); u, v, normal
    (T, 3) frame vectors; valid: interior triangles with a fit.
    """

    c_uu: np.ndarray
    c_vv: np.ndarray
    c_uv: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    b2: np.ndarray
    b3: np.ndarray
    centroid: np.ndarray
    u: np.ndarray
    v: np.ndarray
    normal: np.ndarray
    valid: np.ndarray

    @property
    def mean(self) -> np.ndarray:
        """Trace C_uu + C_vv (the paper's total curvature)."""
        return self.c_uu + self.c_vv

    @property
    def gaussian(self) -> np.ndarray:
        return self.c_uu * self.c_vv - self.c_uv**2

    def beyond_lattice(self, spacing: np.ndarray | float = 1.0) -> np.ndarray:
        """Valid triangles whose largest |principal curvature| exceeds 1 / ``spacing``
        (scalar or (T,)): there the lattice is no continuum (paper Sec. III: radii of
        curvature >> a), and a curvature of 1e4 / a measures the mesh, not a shape."""
        k = np.maximum(np.abs(self.k1), np.abs(self.k2))
        return self.valid & (np.nan_to_num(k) * spacing > 1.0)

    def quality(self) -> float:
        """max(|b2|, |b3|) over valid triangles."""
        if not self.valid.any():
            return float("nan")
        return float(max(np.abs(self.b2[self.valid]).max(), np.abs(self.b3[self.valid]).max()))


def neighbour_vertices(topo: Topology) -> np.ndarray:
    """(T, 3) for each triangle the vertex of each edge neighbour opposite the shared
    edge, -1 where the edge is on the boundary."""
    T = len(topo.triangles)
    tri = np.concatenate([topo.hinge_triangles[:, 0], topo.hinge_triangles[:, 1]])
    wing = np.concatenate([topo.hinges[:, 3], topo.hinges[:, 2]])  # the other side's vertex
    order = np.argsort(tri, kind="stable")
    tri, wing = tri[order], wing[order]
    first = np.searchsorted(tri, np.arange(T))
    slot = np.arange(len(tri)) - first[tri]  # 0, 1, 2 within each triangle
    nb = -np.ones((T, 3), dtype=np.int64)
    nb[tri, slot] = wing
    return nb


def triangle_curvatures(atoms: Atoms, direction=(1.0, 0.0, 0.0)) -> Curvatures:
    """Curvature tensors of every triangle of the sheet (see the module docstring).

    ``direction``: the in-plane reference direction projected onto each triangle to
    give u (default x, the crescent's symmetry line).
    """
    topo = Topology.from_atoms(atoms)
    pos = atoms.get_positions()
    tri = topo.triangles
    nb = neighbour_vertices(topo)
    valid = (nb >= 0).all(axis=1)
    p0, p1, p2 = pos[tri[:, 0]], pos[tri[:, 1]], pos[tri[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    n /= np.linalg.norm(n, axis=1)[:, None]
    d = np.asarray(direction, dtype=float)
    u = d[None, :] - (n @ d)[:, None] * n
    un = np.linalg.norm(u, axis=1)
    bad = un < 1e-8
    if bad.any():  # direction along the normal: any in-plane axis will do
        alt = np.cross(n[bad], [0.0, 1.0, 0.0])
        u[bad] = alt
        un[bad] = np.linalg.norm(alt, axis=1)
    u /= un[:, None]
    v = np.cross(n, u)
    centroid = (p0 + p1 + p2) / 3.0
    T = len(tri)
    out = {key: np.full(T, np.nan) for key in ("b2", "b3", "cuu", "cvv", "cuv")}
    idx = np.flatnonzero(valid)
    if idx.size:
        six = np.concatenate([tri[idx], nb[idx]], axis=1)  # (M, 6)
        rel = pos[six] - centroid[idx, None, :]
        uu = np.einsum("mkc,mc->mk", rel, u[idx])
        vv = np.einsum("mkc,mc->mk", rel, v[idx])
        ww = np.einsum("mkc,mc->mk", rel, n[idx])
        A = np.stack([np.ones_like(uu), uu, vv, uu * uu, uu * vv, vv * vv], axis=2)
        b = np.linalg.solve(A, ww[..., None])[..., 0]
        out["b2"][idx], out["b3"][idx] = b[:, 1], b[:, 2]
        out["cuu"][idx], out["cvv"][idx], out["cuv"][idx] = 2 * b[:, 3], 2 * b[:, 5], b[:, 4]
    cuu, cvv, cuv = out["cuu"], out["cvv"], out["cuv"]
    half = 0.5 * (cuu + cvv)
    rad = np.sqrt(0.25 * (cuu - cvv) ** 2 + cuv**2)
    return Curvatures(
        c_uu=cuu,
        c_vv=cvv,
        c_uv=cuv,
        k1=half + rad,
        k2=half - rad,
        b2=out["b2"],
        b3=out["b3"],
        centroid=centroid,
        u=u,
        v=v,
        normal=n,
        valid=np.asarray(valid),
    )
