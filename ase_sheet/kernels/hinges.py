"""Hessian of the dihedral bending E = J (1 - n1.n2) (forces: :mod:`.elastic`).

A hinge (i, j, k, l) joins triangles (i, j, k) and (j, i, l).  With A = r_j - r_i,
B = r_k - r_i, C = r_i - r_j, D = r_l - r_j the (unnormalised) normals are
n1 = A x B and n2 = C x D; u = n1/|n1|, v = n2/|n2| and f = u.v.  Then

    df/dn1 = g1 = (v - f u)/|n1|,   df/dn2 = g2 = (u - f v)/|n2|

and, as n1, n2 are bilinear in positions, the Hessian of f is M^T H_f M (M = dn/dr)
plus the constant second derivatives of the cross products contracted with g1, g2.
"""

import numpy as np
from numba import njit

from . import JIT


@njit(**JIT)
def _skew_into(m, r0, c0, w, sign):
    # m[r0:r0+3, c0:c0+3] += sign * [w]x, where [w]x y = w x y
    m[r0 + 0, c0 + 1] -= sign * w[2]
    m[r0 + 0, c0 + 2] += sign * w[1]
    m[r0 + 1, c0 + 0] += sign * w[2]
    m[r0 + 1, c0 + 2] -= sign * w[0]
    m[r0 + 2, c0 + 0] -= sign * w[1]
    m[r0 + 2, c0 + 1] += sign * w[0]


@njit(**JIT, inline="always")
def normal_jacobian(M, A, B, C, D, ca, cb, cc, cd):
    """Rows 0-5 of M += dn/dr for n1 = A x B, n2 = C x D (edge coefficients ca..cd)."""
    for p in range(4):
        _skew_into(M, 0, 3 * p, B, -ca[p])
        _skew_into(M, 0, 3 * p, A, cb[p])
        _skew_into(M, 3, 3 * p, D, -cc[p])
        _skew_into(M, 3, 3 * p, C, cd[p])


@njit(**JIT, inline="always")
def normal_curvature(Hl, g1, g2, K1, K2, ca, cb, cc, cd, upper=False):
    """Add to Hl (12, 12) the second derivatives of n1 = A x B, n2 = C x D contracted
    with g1, g2 (the gradients in n1, n2): block (p, q) gains (a_p b_q - b_p a_q) K
    with K = -[g]x; ``upper``: the blocks q > p only (the diagonal ones gain nothing)."""
    K1[:, :] = 0.0
    K2[:, :] = 0.0
    _skew_into(K1, 0, 0, g1, -1.0)
    _skew_into(K2, 0, 0, g2, -1.0)
    for p in range(4):
        for q in range(p + 1 if upper else 0, 4):
            w1 = ca[p] * cb[q] - cb[p] * ca[q]
            w2 = cc[p] * cd[q] - cd[p] * cc[q]
            if w1 != 0.0 or w2 != 0.0:
                for r in range(3):
                    for c in range(3):
                        Hl[3 * p + r, 3 * q + c] += w1 * K1[r, c] + w2 * K2[r, c]


@njit(**JIT, inline="always")
def scatter_hinge(Hl, scale, slots, base, data):
    """data[slots] += scale * Hl: one hinge's (12, 12) block into the CSR values."""
    for p in range(4):
        for q in range(4):
            row = slots[base + 4 * p + q]
            for r in range(3):
                for c in range(3):
                    data[row[3 * r + c]] += scale * Hl[3 * p + r, 3 * q + c]


@njit(**JIT, inline="always")
def scatter_upper(Hl, scale, slots, base, data):
    """:func:`scatter_hinge` from Hl's upper triangle: block (q, p) is written as the
    transpose of block (p, q), so the assembled Hessian is symmetric to the bit."""
    for p in range(4):
        diag = slots[base + 5 * p]
        for r in range(3):
            for c in range(3):
                data[diag[3 * r + c]] += scale * Hl[3 * p + min(r, c), 3 * p + max(r, c)]
        for q in range(p + 1, 4):
            up = slots[base + 4 * p + q]
            lo = slots[base + 4 * q + p]
            for r in range(3):
                for c in range(3):
                    x = scale * Hl[3 * p + r, 3 * q + c]
                    data[up[3 * r + c]] += x
                    data[lo[3 * c + r]] += x


@njit(**JIT)
def hinge_hessian(pos, hinges, J, slots, data):
    """Add the exact bending Hessian into CSR ``data``; ``slots`` is (16H, 9), blocks
    (p, q) of hinge nodes ordered 4p + q."""
    jstride = 1 if J.shape[0] > 1 else 0
    A = np.empty(3)
    B = np.empty(3)
    C = np.empty(3)
    D = np.empty(3)
    n1 = np.empty(3)
    n2 = np.empty(3)
    u = np.empty(3)
    v = np.empty(3)
    g1 = np.empty(3)
    g2 = np.empty(3)
    M = np.empty((6, 12))
    Hf = np.empty((6, 6))
    P1 = np.empty((3, 3))
    P2 = np.empty((3, 3))
    T = np.empty((6, 12))
    Hl = np.empty((12, 12))
    K1 = np.empty((3, 3))
    K2 = np.empty((3, 3))
    ca = np.array([-1.0, 1.0, 0.0, 0.0])  # A = r1 - r0
    cb = np.array([-1.0, 0.0, 1.0, 0.0])  # B = r2 - r0
    cc = np.array([1.0, -1.0, 0.0, 0.0])  # C = r0 - r1
    cd = np.array([0.0, -1.0, 0.0, 1.0])  # D = r3 - r1
    for h in range(hinges.shape[0]):
        i0 = hinges[h, 0]
        i1 = hinges[h, 1]
        i2 = hinges[h, 2]
        i3 = hinges[h, 3]
        for m in range(3):
            A[m] = pos[i1, m] - pos[i0, m]
            B[m] = pos[i2, m] - pos[i0, m]
            C[m] = -A[m]
            D[m] = pos[i3, m] - pos[i1, m]
        n1[0] = A[1] * B[2] - A[2] * B[1]
        n1[1] = A[2] * B[0] - A[0] * B[2]
        n1[2] = A[0] * B[1] - A[1] * B[0]
        n2[0] = C[1] * D[2] - C[2] * D[1]
        n2[1] = C[2] * D[0] - C[0] * D[2]
        n2[2] = C[0] * D[1] - C[1] * D[0]
        l1 = np.sqrt(n1[0] ** 2 + n1[1] ** 2 + n1[2] ** 2)
        l2 = np.sqrt(n2[0] ** 2 + n2[1] ** 2 + n2[2] ** 2)
        f = 0.0
        for m in range(3):
            u[m] = n1[m] / l1
            v[m] = n2[m] / l2
            f += u[m] * v[m]
        for m in range(3):
            g1[m] = (v[m] - f * u[m]) / l1
            g2[m] = (u[m] - f * v[m]) / l2
        for r in range(3):
            for c in range(3):
                dlt = 1.0 if r == c else 0.0
                P1[r, c] = (dlt - u[r] * u[c]) / l1
                P2[r, c] = (dlt - v[r] * v[c]) / l2
        # H_f: d2 f / dn dn
        for r in range(3):
            for c in range(3):
                Hf[r, c] = -(u[r] * g1[c] + g1[r] * u[c] + f * P1[r, c]) / l1
                Hf[3 + r, 3 + c] = -(v[r] * g2[c] + g2[r] * v[c] + f * P2[r, c]) / l2
                s = 0.0
                for m in range(3):
                    s += P1[r, m] * P2[m, c]
                Hf[r, 3 + c] = s
                Hf[3 + c, r] = s
        # M = dn/dr (6 x 12): dn1 = [A]x dB - [B]x dA ; dn2 = [C]x dD - [D]x dC
        M[:, :] = 0.0
        normal_jacobian(M, A, B, C, D, ca, cb, cc, cd)
        # T = Hf M: node 2 moves n1 only (M's rows 0-2), node 3 n2 only (rows 3-5)
        for r in range(6):
            for c in range(6):
                s = 0.0
                for m in range(6):
                    s += Hf[r, m] * M[m, c]
                T[r, c] = s
            for c in range(6, 9):
                s = 0.0
                for m in range(3):
                    s += Hf[r, m] * M[m, c]
                T[r, c] = s
            for c in range(9, 12):
                s = 0.0
                for m in range(3, 6):
                    s += Hf[r, m] * M[m, c]
                T[r, c] = s
        # Hl = M^T T, its upper triangle only (the Hessian is symmetric: the lower
        # triangle is written as its mirror, exactly)
        for r in range(6):
            for c in range(r, 12):
                s = 0.0
                for m in range(6):
                    s += M[m, r] * T[m, c]
                Hl[r, c] = s
        for r in range(6, 9):
            for c in range(r, 12):
                s = 0.0
                for m in range(3):
                    s += M[m, r] * T[m, c]
                Hl[r, c] = s
        for r in range(9, 12):
            for c in range(r, 12):
                s = 0.0
                for m in range(3, 6):
                    s += M[m, r] * T[m, c]
                Hl[r, c] = s
        normal_curvature(Hl, g1, g2, K1, K2, ca, cb, cc, cd, True)
        scatter_upper(Hl, -J[h * jstride], slots, 16 * h, data)  # E = J (1 - f)
