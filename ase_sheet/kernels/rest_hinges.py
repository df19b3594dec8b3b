"""Bending about a rest dihedral angle: E = J (1 - cos(theta - theta0)) per hinge.

For a hinge (i, j, k, l) (triangles (i, j, k) and (j, i, l), as in :mod:`.elastic`)
with unit normals u, v and unit shared edge e = (r_j - r_i)/|r_j - r_i|, the signed
dihedral angle has cos theta = u.v and sin theta = g = (u x v).e = det[u, v, e].  So

    E = J (1 - c0 u.v - s0 g),   c0 = cos theta0, s0 = sin theta0,

(the (1 - cos) form of Seung & Nelson's J (1 - u.v) about a rest angle, as in the
discrete shells of Grinspun et al., SCA 2003).  The part J c0 (1 - u.v) is the flat
kernel with J c0 (:mod:`.elastic`, :mod:`.hinges`); this module adds the rest,
J (1 - c0) - J s0 g, its forces and its exact Hessian.  With y = (n1, n2, e) (n1, n2
the unnormalised normals) dg/dn1 = P1 (v x e), dg/dn2 = P2 (e x u), dg/de = Pe (u x v)
(P = (I - w w^T)/|w| for each unit vector w), and the Hessian is M^T H_y M plus the
cross-product second derivatives of n1, n2 contracted with dg/dn1, dg/dn2.
"""

import numpy as np
from numba import njit

from . import JIT
from .hinges import _skew_into, normal_curvature, normal_jacobian, scatter_hinge


@njit(**JIT, inline="always")
def _frame(pos, i0, i1, i2, i3, A, B, C, D, n1, n2, u, v, w):
    """Edge vectors, normals n1 = A x B, n2 = C x D, unit u, v, w = e_hat; returns
    (|n1|, |n2|, |e|, cos theta, sin theta)."""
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
    le = np.sqrt(A[0] ** 2 + A[1] ** 2 + A[2] ** 2)
    f = 0.0
    for m in range(3):
        u[m] = n1[m] / l1
        v[m] = n2[m] / l2
        w[m] = A[m] / le
        f += u[m] * v[m]
    g = (
        w[0] * (u[1] * v[2] - u[2] * v[1])
        + w[1] * (u[2] * v[0] - u[0] * v[2])
        + w[2] * (u[0] * v[1] - u[1] * v[0])
    )
    return l1, l2, le, f, g


@njit(**JIT, inline="always")
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(**JIT, inline="always")
def _project(w, lw, x, out):
    """out = (I - w w^T) x / lw: the derivative of a unit vector w = n/|n| applied to x."""
    d = w[0] * x[0] + w[1] * x[1] + w[2] * x[2]
    for m in range(3):
        out[m] = (x[m] - d * w[m]) / lw


@njit(**JIT, inline="always")
def _sine_gradients(u, v, w, l1, l2, le, t, G1, G2, G3):
    """G1, G2, G3 = dg/dn1, dg/dn2, dg/de of g = (u x v).w with u, v, w the unit vectors
    of n1, n2, e (lengths l1, l2, le); ``t`` is scratch."""
    _cross(v, w, t)
    _project(u, l1, t, G1)
    _cross(w, u, t)
    _project(v, l2, t, G2)
    _cross(u, v, t)
    _project(w, le, t, G3)


@njit(**JIT)
def dihedral_angles(pos, hinges):
    """Signed dihedral angle theta (radians) of every hinge, (H,): 0 for a flat pair."""
    A = np.empty(3)
    B = np.empty(3)
    C = np.empty(3)
    D = np.empty(3)
    n1 = np.empty(3)
    n2 = np.empty(3)
    u = np.empty(3)
    v = np.empty(3)
    w = np.empty(3)
    out = np.empty(hinges.shape[0])
    for h in range(hinges.shape[0]):
        _, _, _, f, g = _frame(pos, hinges[h, 0], hinges[h, 1], hinges[h, 2], hinges[h, 3],
                               A, B, C, D, n1, n2, u, v, w)
        out[h] = np.arctan2(g, f)
    return out


@njit(**JIT)
def rest_hinge_energy_forces(pos, hinges, Js, Jconst, forces, node_b, want_node):
    """Return sum_h Jconst_h - Js_h g_h; add +Js_h dg/dr into ``forces`` (N, 3).

    ``Js`` = J sin theta0 and ``Jconst`` = J (1 - cos theta0), both (H,).  If
    ``want_node``, a quarter of each hinge's part goes to each of its nodes (``node_b``).
    """
    A = np.empty(3)
    B = np.empty(3)
    C = np.empty(3)
    D = np.empty(3)
    n1 = np.empty(3)
    n2 = np.empty(3)
    u = np.empty(3)
    v = np.empty(3)
    w = np.empty(3)
    t = np.empty(3)
    G1 = np.empty(3)
    G2 = np.empty(3)
    G3 = np.empty(3)
    f1 = np.empty(3)
    f2 = np.empty(3)
    energy = 0.0
    for h in range(hinges.shape[0]):
        i0 = hinges[h, 0]
        i1 = hinges[h, 1]
        i2 = hinges[h, 2]
        i3 = hinges[h, 3]
        l1, l2, le, _, g = _frame(pos, i0, i1, i2, i3, A, B, C, D, n1, n2, u, v, w)
        e = Jconst[h] - Js[h] * g
        energy += e
        if want_node:
            q = 0.25 * e
            node_b[i0] += q
            node_b[i1] += q
            node_b[i2] += q
            node_b[i3] += q
        _sine_gradients(u, v, w, l1, l2, le, t, G1, G2, G3)
        s = Js[h]  # force = -dE/dr = +Js dg/dr
        # n1 = A x B: dg = dA.(B x G1) + dB.(G1 x A); A = r1 - r0, B = r2 - r0
        _cross(B, G1, f1)
        _cross(G1, A, f2)
        for m in range(3):
            forces[i1, m] += s * (f1[m] + G3[m])
            forces[i2, m] += s * f2[m]
            forces[i0, m] -= s * (f1[m] + f2[m] + G3[m])
        # n2 = C x D: C = r0 - r1, D = r3 - r1
        _cross(D, G2, f1)
        _cross(G2, C, f2)
        for m in range(3):
            forces[i0, m] += s * f1[m]
            forces[i3, m] += s * f2[m]
            forces[i1, m] -= s * (f1[m] + f2[m])
    return energy


@njit(**JIT, inline="always")
def _unit_hessian(Hy, o, w, lw, G, gval):
    """Hy[o:o+3, o:o+3] = d2(w_hat . x)/dn2 for fixed x: -(w G^T + G w^T + gval P)/lw."""
    for r in range(3):
        for c in range(3):
            dlt = 1.0 if r == c else 0.0
            P = (dlt - w[r] * w[c]) / lw
            Hy[o + r, o + c] = -(w[r] * G[c] + G[r] * w[c] + gval * P) / lw


@njit(**JIT, inline="always")
def _cross_block(Hy, o1, o2, w1, l1, x, sign, w2, l2, S, T):
    """Hy[o1, o2] = P1 (sign [x]x) P2 and its transpose at [o2, o1]."""
    for r in range(3):
        for c in range(3):
            S[r, c] = 0.0
    _skew_into(S, 0, 0, x, sign)
    for r in range(3):
        for c in range(3):
            s = 0.0
            for m in range(3):
                dlt = 1.0 if r == m else 0.0
                s += (dlt - w1[r] * w1[m]) / l1 * S[m, c]
            T[r, c] = s
    for r in range(3):
        for c in range(3):
            s = 0.0
            for m in range(3):
                dlt = 1.0 if m == c else 0.0
                s += T[r, m] * (dlt - w2[m] * w2[c]) / l2
            Hy[o1 + r, o2 + c] = s
            Hy[o2 + c, o1 + r] = s


@njit(**JIT)
def rest_hinge_hessian(pos, hinges, Js, slots, data):
    """Add the Hessian of -Js_h g_h into CSR ``data``; ``slots`` (16H, 9) as in
    :func:`.hinges.hinge_hessian`."""
    A = np.empty(3)
    B = np.empty(3)
    C = np.empty(3)
    D = np.empty(3)
    n1 = np.empty(3)
    n2 = np.empty(3)
    u = np.empty(3)
    v = np.empty(3)
    w = np.empty(3)
    t = np.empty(3)
    G1 = np.empty(3)
    G2 = np.empty(3)
    G3 = np.empty(3)
    M = np.empty((9, 12))
    Hy = np.empty((9, 9))
    T = np.empty((9, 12))
    Hl = np.empty((12, 12))
    S = np.empty((3, 3))
    Tm = np.empty((3, 3))
    K1 = np.empty((3, 3))
    K2 = np.empty((3, 3))
    ca = np.array([-1.0, 1.0, 0.0, 0.0])  # A = r1 - r0 (also e)
    cb = np.array([-1.0, 0.0, 1.0, 0.0])  # B = r2 - r0
    cc = np.array([1.0, -1.0, 0.0, 0.0])  # C = r0 - r1
    cd = np.array([0.0, -1.0, 0.0, 1.0])  # D = r3 - r1
    for h in range(hinges.shape[0]):
        l1, l2, le, _, g = _frame(pos, hinges[h, 0], hinges[h, 1], hinges[h, 2],
                                  hinges[h, 3], A, B, C, D, n1, n2, u, v, w)
        _sine_gradients(u, v, w, l1, l2, le, t, G1, G2, G3)
        _unit_hessian(Hy, 0, u, l1, G1, g)
        _unit_hessian(Hy, 3, v, l2, G2, g)
        _unit_hessian(Hy, 6, w, le, G3, g)
        _cross_block(Hy, 0, 3, u, l1, w, -1.0, v, l2, S, Tm)  # P1 (-[e]x) P2
        _cross_block(Hy, 0, 6, u, l1, v, 1.0, w, le, S, Tm)  # P1 [v]x Pe
        _cross_block(Hy, 3, 6, v, l2, u, -1.0, w, le, S, Tm)  # P2 (-[u]x) Pe
        # M = dy/dr (9 x 12): dn1 = [A]x dB - [B]x dA, dn2 = [C]x dD - [D]x dC, de = dA
        M[:, :] = 0.0
        normal_jacobian(M, A, B, C, D, ca, cb, cc, cd)
        for p in range(4):
            for m in range(3):
                M[6 + m, 3 * p + m] = ca[p]
        for r in range(9):
            for c in range(12):
                s = 0.0
                for m in range(9):
                    s += Hy[r, m] * M[m, c]
                T[r, c] = s
        for r in range(12):
            for c in range(12):
                s = 0.0
                for m in range(9):
                    s += M[m, r] * T[m, c]
                Hl[r, c] = s
        normal_curvature(Hl, G1, G2, K1, K2, ca, cb, cc, cd)
        scatter_hinge(Hl, -Js[h], slots, 16 * h, data)
