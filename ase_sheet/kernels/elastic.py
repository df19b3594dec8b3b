"""Springs and dihedral bending in one pass over the triangles (the hot path).

Energies (Seung & Nelson, Phys. Rev. A 38, 1005 (1988); paper Sec. III):

    E_s = sum_bonds (k/2)(|r_i - r_j| - l_ij)^2,   E_b = sum_hinges J (1 - u.v)

with u, v the unit normals of the two triangles of a hinge.  For a triangle (a, b, c)
with n = (r_b - r_a) x (r_c - r_a), d(u.v)/dn = (v - (u.v) u)/|n| = g, and the force
that a bending gradient g puts on the vertices is (r_c - r_a) x g on b, g x (r_b - r_a)
on c and minus their sum on a.  Three passes:

1. every triangle: unit normal and 1/|n| (``normals`` (T, 4) scratch);
2. every hinge: energy, and J g added to both triangles (``gsum`` (T, 3) scratch);
3. every triangle: vertex forces from its accumulated J g, plus the springs on the
   bonds it owns (``triangle_bonds``), all scattered once per vertex.

Each normal and its derivative is formed once per triangle rather than once per
hinge side, and each spring reuses edge vectors the triangle already has.
"""

import numpy as np
from numba import njit

from . import JIT


@njit(**JIT, inline="always")
def _spring(dx, dy, dz, rest, kb):
    """Energy (k/2)(L - l)^2 of a side d and the factor c = k (L - l) / L."""
    inv = 1.0 / np.sqrt(dx * dx + dy * dy + dz * dz)
    st = 1.0 - rest * inv  # (L - l) / L
    return 0.5 * kb * st * st / (inv * inv), kb * st


@njit(**JIT)
def elastic_energy_forces(
    pos,
    triangles,
    triangle_bonds,
    k,
    rest,
    hinges,
    hinge_tris,
    J,
    normals,
    gsum,
    forces,
    node_s,
    node_b,
    want_node,
):
    """Return (stretching, bending) energies; add -dE/dr into ``forces`` (N, 3).

    ``k`` has length 1 or B, ``J`` length 1 or H.  If ``want_node``, half of each
    spring goes to each end in ``node_s`` and a quarter of each hinge to each of its
    four nodes in ``node_b`` (both (N,)).
    """
    for t in range(triangles.shape[0]):
        a = triangles[t, 0]
        b = triangles[t, 1]
        c = triangles[t, 2]
        ax = pos[b, 0] - pos[a, 0]
        ay = pos[b, 1] - pos[a, 1]
        az = pos[b, 2] - pos[a, 2]
        bx = pos[c, 0] - pos[a, 0]
        by = pos[c, 1] - pos[a, 1]
        bz = pos[c, 2] - pos[a, 2]
        nx = ay * bz - az * by
        ny = az * bx - ax * bz
        nz = ax * by - ay * bx
        inv = 1.0 / np.sqrt(nx * nx + ny * ny + nz * nz)
        normals[t, 0] = nx * inv
        normals[t, 1] = ny * inv
        normals[t, 2] = nz * inv
        normals[t, 3] = inv
        gsum[t, 0] = 0.0
        gsum[t, 1] = 0.0
        gsum[t, 2] = 0.0

    jstride = 1 if J.shape[0] > 1 else 0
    e_bend = 0.0
    for h in range(hinge_tris.shape[0]):
        t1 = hinge_tris[h, 0]
        t2 = hinge_tris[h, 1]
        ux = normals[t1, 0]
        uy = normals[t1, 1]
        uz = normals[t1, 2]
        vx = normals[t2, 0]
        vy = normals[t2, 1]
        vz = normals[t2, 2]
        f = ux * vx + uy * vy + uz * vz
        jh = J[h * jstride]
        # 1 - u.v = |u - v|^2 / 2 for unit vectors: without the cancellation of 1 - f,
        # which loses every digit of a small angle's energy (theta^2 / 2 below eps)
        wx = ux - vx
        wy = uy - vy
        wz = uz - vz
        e = 0.5 * jh * (wx * wx + wy * wy + wz * wz)
        e_bend += e
        c1 = jh * normals[t1, 3]
        c2 = jh * normals[t2, 3]
        gsum[t1, 0] += c1 * (vx - f * ux)
        gsum[t1, 1] += c1 * (vy - f * uy)
        gsum[t1, 2] += c1 * (vz - f * uz)
        gsum[t2, 0] += c2 * (ux - f * vx)
        gsum[t2, 1] += c2 * (uy - f * vy)
        gsum[t2, 2] += c2 * (uz - f * vz)
        if want_node:
            q = 0.25 * e
            node_b[hinges[h, 0]] += q
            node_b[hinges[h, 1]] += q
            node_b[hinges[h, 2]] += q
            node_b[hinges[h, 3]] += q

    kstride = 1 if k.shape[0] > 1 else 0
    e_stretch = 0.0
    for t in range(triangles.shape[0]):
        a = triangles[t, 0]
        b = triangles[t, 1]
        c = triangles[t, 2]
        gx = gsum[t, 0]
        gy = gsum[t, 1]
        gz = gsum[t, 2]
        ax = pos[b, 0] - pos[a, 0]
        ay = pos[b, 1] - pos[a, 1]
        az = pos[b, 2] - pos[a, 2]
        bx = pos[c, 0] - pos[a, 0]
        by = pos[c, 1] - pos[a, 1]
        bz = pos[c, 2] - pos[a, 2]
        fbx = by * gz - bz * gy
        fby = bz * gx - bx * gz
        fbz = bx * gy - by * gx
        fcx = gy * az - gz * ay
        fcy = gz * ax - gx * az
        fcz = gx * ay - gy * ax
        fax = -(fbx + fcx)
        fay = -(fby + fcy)
        faz = -(fbz + fcz)
        # springs on the owned sides ab, ac, bc: the side's start gets +c d, its end -c d
        bd = triangle_bonds[t, 0]
        if bd >= 0:
            e, cc = _spring(ax, ay, az, rest[bd], k[bd * kstride])
            e_stretch += e
            fax += cc * ax
            fay += cc * ay
            faz += cc * az
            fbx -= cc * ax
            fby -= cc * ay
            fbz -= cc * az
            if want_node:
                node_s[a] += 0.5 * e
                node_s[b] += 0.5 * e
        bd = triangle_bonds[t, 1]
        if bd >= 0:
            e, cc = _spring(bx, by, bz, rest[bd], k[bd * kstride])
            e_stretch += e
            fax += cc * bx
            fay += cc * by
            faz += cc * bz
            fcx -= cc * bx
            fcy -= cc * by
            fcz -= cc * bz
            if want_node:
                node_s[a] += 0.5 * e
                node_s[c] += 0.5 * e
        bd = triangle_bonds[t, 2]
        if bd >= 0:
            dx = bx - ax
            dy = by - ay
            dz = bz - az
            e, cc = _spring(dx, dy, dz, rest[bd], k[bd * kstride])
            e_stretch += e
            fbx += cc * dx
            fby += cc * dy
            fbz += cc * dz
            fcx -= cc * dx
            fcy -= cc * dy
            fcz -= cc * dz
            if want_node:
                node_s[b] += 0.5 * e
                node_s[c] += 0.5 * e
        forces[a, 0] += fax
        forces[a, 1] += fay
        forces[a, 2] += faz
        forces[b, 0] += fbx
        forces[b, 1] += fby
        forces[b, 2] += fbz
        forces[c, 0] += fcx
        forces[c, 1] += fcy
        forces[c, 2] += fcz
    return e_stretch, e_bend
