"""The line of symmetry and the deformation angle beta (paper Sec. IV.A, Fig. 3).

The line of symmetry is the row of nodes on y = 0.  beta is the angle at the crescent
tip between its two straight segments, in the concave (x < tip) and convex (x > tip)
parts: pi for a flat sheet, smaller for larger deformations.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from ase import Atoms

from ...mesh.lattice import Topology, rest_positions


def symmetry_line(atoms: Atoms) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the nodes on the mirror line (flat y = 0), sorted by flat x, and
    their positions (M, 3).  Needs a hexagonal or refined sheet (flat positions)."""
    desc = atoms.info.get("ase_sheet", {})
    Topology.from_atoms(atoms)  # checks the node count
    flat = rest_positions(desc)
    on = np.flatnonzero(flat[:, 1] == 0.0)
    on = on[np.argsort(flat[on, 0])]
    return on, atoms.positions[on]


@dataclass
class DeformationAngle:
    """beta (rad), the tip (x, z) where the fitted segments meet (lattice units), the
    rms residuals of the two straight-line fits (length), and the points used."""

    beta: float
    tip_x: float
    tip_z: float
    residual_concave: float
    residual_convex: float
    n_concave: int
    n_convex: int

    def todict(self) -> dict:
        return asdict(self)


def _fit_line(x: np.ndarray, z: np.ndarray, w: np.ndarray | None = None
              ) -> tuple[np.ndarray, float, float]:
    """Total-least-squares line through (x, z), optionally weighted by ``w``: unit
    direction, offset point, rms."""
    pts = np.stack([x, z], axis=1)
    if w is None:
        c = pts.mean(axis=0)
        _, s, vt = np.linalg.svd(pts - c, full_matrices=False)
        rms = float(s[-1] / np.sqrt(len(x))) if len(x) > 2 else 0.0
        return vt[0], c, rms
    c = (w[:, None] * pts).sum(axis=0) / w.sum()
    _, s, vt = np.linalg.svd(np.sqrt(w)[:, None] * (pts - c), full_matrices=False)
    rms = float(s[-1] / np.sqrt(w.sum())) if len(x) > 2 else 0.0
    return vt[0], c, rms


def deformation_angle(
    atoms: Atoms,
    separation: float | None = None,
    tip_margin: float = 4.0,
    dent_margin: float = 4.0,
    edge_margin: float = 2.0,
    tip_x: float | None = None,
) -> DeformationAngle:
    """beta from straight-line fits to the symmetry line on each side of the tip.

    Each fit uses the nodes on its side of the tip, leaving out ``tip_margin`` around
    the tip, ``dent_margin`` around the potential centres at x = -S and +S and
    ``edge_margin`` at the sheet's rim (lattice units).  The tip starts at the node
    where the line turns most (or ``tip_x``) and moves to the intersection of the two
    fitted lines (three passes).  ``separation`` defaults to the crescent scene's.
    """
    if separation is None:
        separation = atoms.info.get("crescent", {}).get("separation")
        if separation is None:
            raise ValueError("give the separation S (no crescent scene info on these atoms)")
    on, p = symmetry_line(atoms)
    x, z = p[:, 0], p[:, 2]
    weight = None
    if atoms.info.get("ase_sheet", {}).get("lattice") != "hexagonal":
        # a graded line has more nodes where it is finer: weight each by its share of
        # the flat line, so that the fit is the uniform lattice's
        weight = np.gradient(rest_positions(atoms.info["ase_sheet"])[on, 0])
    if tip_x is None:
        inner = np.abs(x) < separation - dent_margin
        turn = np.zeros_like(x)
        turn[1:-1] = np.abs(np.diff(z, 2))
        turn[~inner] = -1.0
        tip_x = float(x[np.argmax(turn)])
    tip_z = float(np.interp(tip_x, x, z))
    keep = (np.abs(np.abs(x) - separation) > dent_margin) & (
        np.abs(x) < np.abs(x).max() - edge_margin
    )
    for _ in range(3):
        left = keep & (x < tip_x - tip_margin)
        right = keep & (x > tip_x + tip_margin)
        if left.sum() < 3 or right.sum() < 3:
            raise ValueError(
                f"too few points for the segment fits around tip x = {tip_x:.2f} "
                f"({left.sum()} concave, {right.sum()} convex): reduce the margins"
            )
        d1, c1, r1 = _fit_line(x[left], z[left], None if weight is None else weight[left])
        d2, c2, r2 = _fit_line(x[right], z[right], None if weight is None else weight[right])
        # intersection c1 + s d1 = c2 + t d2
        m = np.array([d1, -d2]).T
        if abs(np.linalg.det(m)) < 1e-12:
            break
        s, _ = np.linalg.solve(m, c2 - c1)
        tip = c1 + s * d1
        tip_x, tip_z = float(tip[0]), float(tip[1])
        if not (x.min() < tip_x < x.max()):
            raise ValueError(
                f"the two segment fits meet outside the sheet (x = {tip_x:.3g}): "
                "no kinked line of symmetry to measure"
            )
    a1 = d1 if d1[0] < 0 else -d1  # from the tip towards -x
    a2 = d2 if d2[0] > 0 else -d2  # from the tip towards +x
    beta = float(np.arccos(np.clip(a1 @ a2, -1.0, 1.0)))
    return DeformationAngle(beta, tip_x, tip_z, r1, r2, int(left.sum()), int(right.sum()))
