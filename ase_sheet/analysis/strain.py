"""Strain, stress and bending moments per triangle: a state's continuum fields.

Per triangle (lattice units: stresses are forces per rest length, k; moments k a):

* the deformation gradient F (3 x 2), exact for the linear triangle, from its rest
  shape to its current one, and the 2D Green-Lagrange strain E = (F^T F - I) / 2 in the
  rest frame;
* the second Piola-Kirchhoff stress of the lattice's plane-stress continuum (Saint
  Venant-Kirchhoff), S = Y2D / (1 - nu^2) [(1 - nu) E + nu tr(E) I], force per rest
  length, with Y2D = 2 k / sqrt3 and nu = 1/3 (Seung & Nelson, Phys. Rev. A 38, 1005
  (1988); :mod:`ase_sheet.material`); at small strain it is the Cauchy stress;
* the bending moments from the curvature tensor C (:mod:`.curvature`),
  M = D [(1 - nu_b) C + nu_b tr(C) I] with D = sqrt3 J / 2 and the lattice's bending
  Poisson ratio nu_b = -1/3 (moment per length, k a; boundary triangles NaN);
* principal values (ascending) and the direction of the largest, as an angle from the
  rest frame's first axis.

The rest frame is the flat rest sheet's x, y: given (``rest``: the positions a sheet was
cut at, e.g. ``meshes.disc(...)``'s before it moved) or kept by the sheet (hexagonal and
refined sheets); else each triangle's own, its first node at the origin and its second
on +x, from the rest side lengths (principal values do not depend on the frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ase import Atoms

from ..calculator import sheet_calculator
from ..material import (
    BENDING_POISSON_RATIO,
    POISSON_RATIO,
    bending_modulus,
    young_modulus_2d,
)
from ..mesh.lattice import INFO_KEY, Topology, rest_positions, same_sheet
from ..mesh.refinement import triangle_sides
from .curvature import triangle_curvatures


@dataclass
class TriangleFields:
    """Per-triangle fields, (T, 2, 2) tensors in the rest frame and (T, 2) principal
    values (ascending) unless noted.

    strain, stress: Green-Lagrange E and second Piola-Kirchhoff S;
    strain_principal, stress_principal; stress_angle (T,): the largest principal
    stress's direction (rad from the rest frame's first axis); moments (T, 2, 2) in the
    curvature's (u, v) frame and moment_principal (T, 2) (NaN on the boundary);
    global_frame: True when the rest frame is the flat sheet's x, y.
    """

    strain: np.ndarray
    stress: np.ndarray
    strain_principal: np.ndarray
    stress_principal: np.ndarray
    stress_angle: np.ndarray
    moments: np.ndarray
    moment_principal: np.ndarray
    global_frame: bool


def _topology(atoms: Atoms) -> Topology:
    """The sheet's topology: the calculator's, bound already, else rebuilt (a general
    sheet's is derived from its triangles: worth doing once)."""
    try:
        topo = atoms.calc.topology
    except (AttributeError, ValueError):
        return Topology.from_atoms(atoms)
    if same_sheet(atoms.info.get(INFO_KEY), topo.descriptor):
        return topo
    return Topology.from_atoms(atoms)


def rest_triangles(atoms: Atoms, rest: np.ndarray | None = None,
                   topo: Topology | None = None) -> tuple[np.ndarray, bool]:
    """((T, 3, 2) rest coordinates of each triangle's nodes, whether they are the flat
    sheet's own x, y); ``rest``: (N, 2) or (N, 3) flat rest positions to use."""
    topo = topo if topo is not None else _topology(atoms)
    tri = topo.triangles
    if rest is not None:
        rest = np.asarray(rest, dtype=float)
        if rest.shape[0] != topo.n_nodes or rest.shape[1] not in (2, 3) or (
                rest.shape[1] == 3 and np.ptp(rest[:, 2]) > 1e-12):
            raise ValueError(f"rest must be the flat rest positions, ({topo.n_nodes}, 2) "
                             f"or flat ({topo.n_nodes}, 3), got shape {rest.shape}")
        return rest[:, :2][tri], True
    try:
        flat = rest_positions(topo.descriptor)[:, :2]
        return flat[tri], True
    except ValueError:
        pass
    ab, bc, ca = triangle_sides(topo)[0].T
    out = np.zeros((len(tri), 3, 2))
    out[:, 1, 0] = ab
    cx = (ab**2 + ca**2 - bc**2) / (2 * ab)  # the law of cosines at the first node
    out[:, 2, 0] = cx
    out[:, 2, 1] = np.sqrt(np.maximum(ca**2 - cx**2, 0.0))
    return out, False


def deformation_gradients(atoms: Atoms, rest: np.ndarray | None = None
                          ) -> tuple[np.ndarray, bool]:
    """((T, 3, 2) F of each triangle from its rest frame to its current positions,
    whether the rest frame is global)."""
    topo = _topology(atoms)
    rest, global_frame = rest_triangles(atoms, rest, topo)
    tri = topo.triangles
    x = atoms.positions[tri]  # (T, 3, 3)
    dx = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]], axis=2)  # (T, 3, 2)
    dX = np.stack([rest[:, 1] - rest[:, 0], rest[:, 2] - rest[:, 0]], axis=2)  # (T, 2, 2)
    return dx @ np.linalg.inv(dX), global_frame


def plane_stress(E: np.ndarray, young_2d: float, nu: float) -> np.ndarray:
    """S = Y2D / (1 - nu^2) [(1 - nu) E + nu tr(E) I] for (..., 2, 2) strains."""
    tr = np.trace(E, axis1=-2, axis2=-1)[..., None, None]
    return young_2d / (1 - nu**2) * ((1 - nu) * E + nu * tr * np.eye(2))


def _lattice_constants(atoms: Atoms) -> tuple[float, float]:
    """(k, J) of the sheet's calculator, one number each."""
    calc = sheet_calculator(atoms, "the strain, stress and moment fields")
    k = np.atleast_1d(np.asarray(calc.parameters["k"], dtype=float))
    J = np.atleast_1d(calc.J)
    if k.size != 1 or J.size != 1:
        raise ValueError("stress and moments need one k and one J (the lattice's); this "
                         "calculator has them per bond or per hinge")
    return float(k[0]), float(J[0])


def triangle_fields(atoms: Atoms, rest: np.ndarray | None = None) -> TriangleFields:
    """The strain, stress and bending moments of every triangle of a sheet with a
    :class:`~ase_sheet.SheetCalculator` (module docstring); ``rest``: flat rest
    positions for the global frame."""
    k, J = _lattice_constants(atoms)
    F, global_frame = deformation_gradients(atoms, rest)
    E = 0.5 * (np.einsum("tki,tkj->tij", F, F) - np.eye(2))
    S = plane_stress(E, young_modulus_2d(k), POISSON_RATIO)
    s_val, s_vec = np.linalg.eigh(S)
    c = triangle_curvatures(atoms)
    C = np.stack([np.stack([c.c_uu, c.c_uv], -1), np.stack([c.c_uv, c.c_vv], -1)], -2)
    nu_b = BENDING_POISSON_RATIO
    M = bending_modulus(J) * ((1 - nu_b) * C + nu_b * np.trace(C, axis1=-2, axis2=-1)[
        ..., None, None] * np.eye(2))
    m_val = np.full((len(M), 2), np.nan)
    ok = np.isfinite(M).all(axis=(1, 2))
    m_val[ok] = np.linalg.eigvalsh(M[ok])
    return TriangleFields(
        strain=E, stress=S, strain_principal=np.linalg.eigvalsh(E), stress_principal=s_val,
        stress_angle=np.arctan2(s_vec[:, 1, 1], s_vec[:, 0, 1]), moments=M,
        moment_principal=m_val, global_frame=global_frame)
