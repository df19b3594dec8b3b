"""One-body repulsive potential U = A * sum_i 1/(|r_i - c|^8 + xi^8) (paper Sec. III)."""

import numpy as np
from numba import njit

from . import JIT


@njit(**JIT)
def repulsive_energy_forces(pos, center, amplitude, xi, forces, node_e, want_node, net):
    """Energy of one potential; adds its forces into ``forces`` and their sum into ``net`` (3,)."""
    xi8 = xi**8
    energy = 0.0
    cx, cy, cz = center[0], center[1], center[2]
    sx = 0.0
    sy = 0.0
    sz = 0.0
    for i in range(pos.shape[0]):
        dx = pos[i, 0] - cx
        dy = pos[i, 1] - cy
        dz = pos[i, 2] - cz
        s = dx * dx + dy * dy + dz * dz
        s3 = s * s * s
        q = s3 * s + xi8
        u = amplitude / q
        energy += u
        # F = -grad U = A * 8 s^3 d / q^2
        c = 8.0 * u * s3 / q
        fx = c * dx
        fy = c * dy
        fz = c * dz
        forces[i, 0] += fx
        forces[i, 1] += fy
        forces[i, 2] += fz
        sx += fx
        sy += fy
        sz += fz
        if want_node:
            node_e[i] += u
    net[0] = sx
    net[1] = sy
    net[2] = sz
    return energy


@njit(**JIT)
def repulsive_hessian_blocks(pos, center, amplitude, xi, blocks):
    """Add the 3x3 Hessian of U at every node into ``blocks`` (N, 3, 3).

    grad q = 8 s^3 d, hess q = 8 s^3 I + 48 s^2 d d^T with q = s^4 + xi^8, s = |d|^2;
    hess U = A (2 grad q grad q^T / q^3 - hess q / q^2).
    """
    xi8 = xi**8
    d = np.empty(3)
    for i in range(pos.shape[0]):
        for m in range(3):
            d[m] = pos[i, m] - center[m]
        s = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        s2 = s * s
        s3 = s2 * s
        q = s3 * s + xi8
        a_q2 = amplitude / (q * q)
        g = 8.0 * s3
        for r in range(3):
            for c in range(3):
                val = a_q2 * (2.0 * g * g * d[r] * d[c] / q - 48.0 * s2 * d[r] * d[c])
                if r == c:
                    val -= a_q2 * g
                blocks[i, r, c] += val
