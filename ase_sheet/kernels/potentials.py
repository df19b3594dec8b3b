"""One-body repulsive potential U = A * sum_i 1/(|r_i - c|^8 + xi^8) (paper Sec. III)."""

import numpy as np
from numba import njit

from . import JIT


@njit(**JIT)
def repulsive_energy_forces(pos_t, center, amplitude, xi, forces_t, node_e, want_node, net):
    """Energy of one potential on coordinates in rows ``pos_t`` (3, N).

    Adds its forces into rows ``forces_t`` (3, N) and their sum into ``net`` (3,).
    Rows rather than (N, 3) let LLVM vectorise the node loop (~2x at side 60).
    """
    xi2 = xi * xi
    xi8 = xi2 * xi2 * xi2 * xi2
    cx, cy, cz = center[0], center[1], center[2]
    x, y, z = pos_t[0], pos_t[1], pos_t[2]
    fx, fy, fz = forces_t[0], forces_t[1], forces_t[2]
    energy = 0.0
    sx = 0.0
    sy = 0.0
    sz = 0.0
    for i in range(x.shape[0]):
        dx = x[i] - cx
        dy = y[i] - cy
        dz = z[i] - cz
        s = dx * dx + dy * dy + dz * dz
        s3 = s * s * s
        iq = 1.0 / (s3 * s + xi8)
        u = amplitude * iq
        energy += u
        c = 8.0 * u * s3 * iq  # F = -grad U = A * 8 s^3 d / q^2
        fx[i] += c * dx
        fy[i] += c * dy
        fz[i] += c * dz
        sx += c * dx
        sy += c * dy
        sz += c * dz
    if want_node:
        for i in range(x.shape[0]):
            dx = x[i] - cx
            dy = y[i] - cy
            dz = z[i] - cz
            s = dx * dx + dy * dy + dz * dz
            node_e[i] += amplitude / (s * s * s * s + xi8)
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


# The weighted kernels repeat the unweighted ones on purpose: under the fastmath flags
# any edit of a loop may reorder its sums, and a long cold path then takes other steps
# (one weights branch inside the unweighted loop moved a paper-study cold start from 860
# to 870 Newton steps, the same minimum to 1e-14).  Published states need the
# unweighted loops as they were.
@njit(**JIT)
def weighted_repulsive_energy_forces(pos_t, center, amplitude, xi, weights, forces_t, node_e,
                                     want_node, net):
    """:func:`repulsive_energy_forces` with node i's term times ``weights[i]`` (N,)."""
    xi2 = xi * xi
    xi8 = xi2 * xi2 * xi2 * xi2
    cx, cy, cz = center[0], center[1], center[2]
    x, y, z = pos_t[0], pos_t[1], pos_t[2]
    fx, fy, fz = forces_t[0], forces_t[1], forces_t[2]
    energy = 0.0
    sx = 0.0
    sy = 0.0
    sz = 0.0
    for i in range(x.shape[0]):
        dx = x[i] - cx
        dy = y[i] - cy
        dz = z[i] - cz
        s = dx * dx + dy * dy + dz * dz
        s3 = s * s * s
        iq = 1.0 / (s3 * s + xi8)
        u = amplitude * weights[i] * iq
        energy += u
        c = 8.0 * u * s3 * iq
        fx[i] += c * dx
        fy[i] += c * dy
        fz[i] += c * dz
        sx += c * dx
        sy += c * dy
        sz += c * dz
        if want_node:
            node_e[i] += u
    net[0] = sx
    net[1] = sy
    net[2] = sz
    return energy


@njit(**JIT)
def weighted_repulsive_hessian_blocks(pos, center, amplitude, xi, weights, blocks):
    """:func:`repulsive_hessian_blocks` with node i's block times ``weights[i]``."""
    xi8 = xi**8
    d = np.empty(3)
    for i in range(pos.shape[0]):
        for m in range(3):
            d[m] = pos[i, m] - center[m]
        s = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        s2 = s * s
        s3 = s2 * s
        q = s3 * s + xi8
        a_q2 = amplitude * weights[i] / (q * q)
        g = 8.0 * s3
        for r in range(3):
            for c in range(3):
                val = a_q2 * (2.0 * g * g * d[r] * d[c] / q - 48.0 * s2 * d[r] * d[c])
                if r == c:
                    val -= a_q2 * g
                blocks[i, r, c] += val


@njit(**JIT)
def to_rows(pos, rows):
    """rows[c, i] = pos[i, c]: (N, 3) -> (3, N) for the one-body kernels."""
    for i in range(pos.shape[0]):
        rows[0, i] = pos[i, 0]
        rows[1, i] = pos[i, 1]
        rows[2, i] = pos[i, 2]


@njit(**JIT)
def add_rows(forces, rows):
    """forces[i, c] += rows[c, i]."""
    for i in range(forces.shape[0]):
        forces[i, 0] += rows[0, i]
        forces[i, 1] += rows[1, i]
        forces[i, 2] += rows[2, i]
