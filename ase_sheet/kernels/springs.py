"""Hessian of the harmonic springs E = (k/2)(|r_ij| - l_ij)^2 (forces: :mod:`.elastic`).

Seung & Nelson, Phys. Rev. A 38, 1005 (1988); paper Sec. III.
"""

import numpy as np
from numba import njit

from . import JIT


@njit(**JIT)
def spring_hessian(pos, bonds, k, rest, slots, data):
    """Add the exact spring Hessian into CSR ``data``; ``slots`` is (4B, 9), blocks
    ordered (ii, ij, ji, jj) per bond."""
    kstride = 1 if k.shape[0] > 1 else 0
    blk = np.empty((3, 3))
    d = np.empty(3)
    for b in range(bonds.shape[0]):
        i = bonds[b, 0]
        j = bonds[b, 1]
        for m in range(3):
            d[m] = pos[j, m] - pos[i, m]
        length = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        kb = k[b * kstride]
        t = 1.0 - rest[b] / length  # transverse stiffness factor (tension / length)
        for r in range(3):
            for c in range(3):
                nn = d[r] * d[c] / (length * length)
                blk[r, c] = kb * (nn + t * ((1.0 if r == c else 0.0) - nn))
        base = 4 * b
        for r in range(3):
            for c in range(3):
                v = blk[r, c]
                e = 3 * r + c
                data[slots[base, e]] += v
                data[slots[base + 1, e]] -= v
                data[slots[base + 2, e]] -= v
                data[slots[base + 3, e]] += v
