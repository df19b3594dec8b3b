"""The lattice's membrane energy on a graded sheet's closure triangles.

E_T = (k A_T / sqrt3) sum_d (|g_d| - 1)^2 with g_d = F u_d = sum_i c[d, i] r_i:
eq. (1) of :mod:`ase_sheet.bonded.closure` (the energy density of the Seung–Nelson
springs, Seung & Nelson 1988).  Each g_d is a "spring" between weighted combinations
of the triangle's three nodes, so its gradient and Hessian are a spring's, spread by
the coefficients c.
"""

import numpy as np
from numba import njit

from . import JIT

_INV_SQRT3 = 1.0 / np.sqrt(3.0)


@njit(**JIT, inline="always")
def _image(pos, triangles, coef, t, d, g):
    """g = F u_d of triangle t into ``g`` (3,); returns |g|."""
    for m in range(3):
        g[m] = (coef[t, d, 0] * pos[triangles[t, 0], m]
                + coef[t, d, 1] * pos[triangles[t, 1], m]
                + coef[t, d, 2] * pos[triangles[t, 2], m])
    return np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])


@njit(**JIT)
def membrane_energy_forces(pos, triangles, coef, areas, k, forces, node_s, want_node):
    """Return the closure triangles' energy; add -dE/dr into ``forces`` (N, 3) and a
    third of each triangle's energy to each corner in ``node_s`` if ``want_node``."""
    total = 0.0
    g = np.empty(3)
    for t in range(triangles.shape[0]):
        s = k * areas[t] * _INV_SQRT3
        et = 0.0
        for d in range(3):
            length = _image(pos, triangles, coef, t, d, g)
            x = length - 1.0
            et += s * x * x
            f = 2.0 * s * x / length  # dE/dg = f g
            for i in range(3):
                ci = coef[t, d, i]
                node = triangles[t, i]
                for m in range(3):
                    forces[node, m] -= f * ci * g[m]
        total += et
        if want_node:
            for i in range(3):
                node_s[triangles[t, i]] += et / 3.0
    return total


@njit(**JIT)
def membrane_hessian(pos, triangles, coef, areas, k, slots, data):
    """Add the exact Hessian into CSR ``data``; ``slots`` (9 G, 9): block (i, j) of
    triangle t at row 9 t + 3 i + j."""
    g = np.empty(3)
    K = np.empty((3, 3))
    for t in range(triangles.shape[0]):
        s = 2.0 * k * areas[t] * _INV_SQRT3
        for d in range(3):
            length = _image(pos, triangles, coef, t, d, g)
            tr = 1.0 - 1.0 / length  # transverse factor, as a spring's (L - l) / L
            for r in range(3):
                for c in range(3):
                    nn = g[r] * g[c] / (length * length)
                    K[r, c] = s * (nn + tr * ((1.0 if r == c else 0.0) - nn))
            for i in range(3):
                for j in range(3):
                    cij = coef[t, d, i] * coef[t, d, j]
                    row = 9 * t + 3 * i + j
                    for r in range(3):
                        for c in range(3):
                            data[slots[row, 3 * r + c]] += cij * K[r, c]
