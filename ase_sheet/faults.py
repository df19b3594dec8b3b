"""What can go wrong, and how it is named: an unusable setting, non-finite positions, a
term that returns non-finite forces, a degenerate state (lattice units)."""

from __future__ import annotations

import numpy as np
from ase import Atoms


class SettingError(ValueError):
    """An environment variable of ase_sheet's whose value cannot be used (the message
    names the variable and what it takes); the command line says it in one line."""


class TermError(ValueError):
    """An external term that returned non-finite forces with a finite energy, or a
    non-finite Hessian: a fault of the term, never taken for a degenerate step (a
    non-finite energy is a FloatingPointError naming the term)."""


class NonFinitePositions(ValueError):
    """Positions that are NaN or inf (bad input, or an optimiser that diverged)."""


def checked_positions(atoms: Atoms) -> np.ndarray:
    """``atoms.positions`` as a contiguous float array, or NonFinitePositions naming the
    nodes that are NaN or inf."""
    pos = np.ascontiguousarray(atoms.positions, dtype=float)
    ok = np.isfinite(pos)
    if not ok.all():
        bad = np.flatnonzero(~ok.all(axis=1))
        raise NonFinitePositions(f"positions are NaN or inf at nodes {bad[:10].tolist()}")
    return pos


def degenerate(pos: np.ndarray, topo) -> str:
    """Which nodes of ``topo`` (a :class:`~ase_sheet.mesh.lattice.Topology`) make a
    state degenerate: coincident ends of a bond, or the corners of a triangle with no
    area (its normal, and so its hinges, undefined)."""
    d = np.linalg.norm(pos[topo.bonds[:, 1]] - pos[topo.bonds[:, 0]], axis=1)
    tri = topo.triangles
    n = np.cross(pos[tri[:, 1]] - pos[tri[:, 0]], pos[tri[:, 2]] - pos[tri[:, 0]])
    area = np.linalg.norm(n, axis=1)
    parts = []
    if np.any(d == 0):
        parts.append(f"coincident nodes {topo.bonds[d == 0][:10].tolist()}")
    if np.any(area == 0):
        parts.append(f"triangles with zero area at nodes {tri[area == 0][:10].tolist()}")
    return "; ".join(parts) or "no coincident nodes or flat triangles found"
