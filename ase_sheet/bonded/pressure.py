"""A uniform pressure normal to the deformed sheet (a follower load).

E = -p V with V = (1/6) sum_T r_a . (r_b x r_c) over the oriented triangles (a, b, c):
the volume swept between the sheet and the origin.  At a node whose ring of triangles
is closed, -dE/dr_i = (p/3) sum_T A_T n_T, the pressure on each triangle spread evenly
to its corners (n_T the unit normal on the side the triangles' orientation gives, +z
on a flat sheet).  At a rim node the force differs from that by
(p/6) r_i x (r_last - r_first) (its two rim neighbours), so the load is the follower
pressure exactly when the rim is held (clamped), and with a rim held in z only up to
a force the support takes.  Parameter ``pressure`` p (energy / a^3, k / a in lattice
units); None or 0: no term.  Its Hessian couples the corners of each triangle:
d2E/dr_a dr_b = (p/6) [r_c]x and cyclically.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .base import BondedTerm, Bonding
from .pattern import block_slots

_CYCLE = ((0, 1, 2), (1, 2, 0), (2, 0, 1))  # (a, b, c) and its rotations


class Pressure(BondedTerm):
    """-p V, a follower pressure p on the side the triangles' normals point to."""

    energies = ("pressure",)
    parameters = {"pressure": None}

    def __init__(self, bonding: Bonding, p: float):
        self.p = p
        self.triangles = bonding.topology.triangles.astype(np.int64)
        self._slots = None

    @classmethod
    def validate(cls, parameters):
        p = parameters.get("pressure")
        if p is not None and (isinstance(p, bool) or not isinstance(p, numbers.Real)
                              or not math.isfinite(p)):
            raise ValueError(f"pressure must be a finite number (k / a), got {p!r}")

    @classmethod
    def build(cls, bonding: Bonding) -> Pressure | None:
        p = bonding.parameters.get("pressure")
        return None if not p else cls(bonding, float(p))

    def energy_forces(self, pos, forces, parts, want):
        tri = self.triangles
        r = [pos[tri[:, m]] for m in range(3)]
        c = self.p / 6.0
        for a, b, d in _CYCLE:
            np.add.at(forces, tri[:, a], c * np.cross(r[b], r[d]))
        vol6 = np.einsum("ij,ij->i", r[0], np.cross(r[1], r[2]))
        if want:
            np.add.at(parts[0], tri.ravel(), np.repeat(-c * vol6 / 3.0, 3))
        return (-c * float(vol6.sum()),)

    def hessian_values(self, pos, pattern, data):
        tri = self.triangles
        if self._slots is None:
            # blocks (a, b) for the six ordered pairs of distinct corners
            p = np.concatenate([tri[:, i] for i in range(3) for j in range(3) if i != j])
            q = np.concatenate([tri[:, j] for i in range(3) for j in range(3) if i != j])
            self._slots = block_slots(pattern, p, q)
        c = self.p / 6.0
        blocks = []
        for i in range(3):
            for j in range(3):
                if i != j:
                    k = 3 - i - j  # the third corner
                    sign = 1.0 if (i, j, k) in _CYCLE else -1.0
                    blocks.append(sign * c * _skew(pos[tri[:, k]]))
        vals = np.concatenate(blocks).reshape(-1, 9)
        data += np.bincount(self._slots.ravel(), weights=vals.ravel(), minlength=len(data))


def _skew(v: np.ndarray) -> np.ndarray:
    """(M, 3, 3) matrices [v]x with [v]x w = v x w."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -v[:, 2], v[:, 1]
    out[:, 1, 0], out[:, 1, 2] = v[:, 2], -v[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -v[:, 1], v[:, 0]
    return out
