"""A triangulation's connectivity from its triangles: checked, oriented, and its bonds,
hinges and triangle-bond ownership (plain integer arrays, vectorised)."""

from __future__ import annotations

import numpy as np


def checked_triangles(triangles, n: int, positions=None) -> np.ndarray:
    """``triangles`` (T, 3) as int64, or ValueError for missing or repeated nodes,
    unused nodes, and (with rest ``positions`` (N, 3)) non-finite positions or
    zero-area triangles."""
    tri = np.asarray(triangles)
    if tri.ndim != 2 or tri.shape[1] != 3 or len(tri) == 0:
        raise ValueError(f"triangles must have shape (T, 3) with T >= 1, got {tri.shape}")
    if not np.issubdtype(tri.dtype, np.integer):
        if not np.all(np.equal(np.mod(tri, 1), 0)):
            raise ValueError("triangles must hold integer node indices")
    tri = tri.astype(np.int64)
    bad = np.unique(tri[(tri < 0) | (tri >= n)])
    if bad.size:
        raise ValueError(f"triangles name nodes that do not exist (N = {n}): {bad[:10].tolist()}")
    degenerate = np.flatnonzero(
        (tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 0] == tri[:, 2])
    )
    if degenerate.size:
        raise ValueError(f"triangles repeat a node: {degenerate[:10].tolist()}")
    if positions is not None:
        pos = np.asarray(positions, dtype=float)
        if not np.all(np.isfinite(pos)):
            rows = np.flatnonzero(~np.all(np.isfinite(pos), axis=1))
            raise ValueError(f"positions are not finite at nodes {rows[:10].tolist()}")
        cross = np.cross(pos[tri[:, 1]] - pos[tri[:, 0]], pos[tri[:, 2]] - pos[tri[:, 0]])
        area2 = np.linalg.norm(cross, axis=1)
        scale = np.max(np.linalg.norm(pos[tri[:, 1]] - pos[tri[:, 0]], axis=1)) ** 2
        flat = np.flatnonzero(area2 <= 1e-10 * scale)
        if flat.size:
            raise ValueError(f"zero-area triangles: {flat[:10].tolist()}")
    used = np.zeros(n, dtype=bool)
    used[tri.ravel()] = True
    if not used.all():
        raise ValueError(f"nodes belong to no triangle: {np.flatnonzero(~used)[:10].tolist()}")

    return tri


def connectivity(tri: np.ndarray, n: int):
    """(bonds (B, 2), hinges (H, 4), hinge triangles (H, 2), triangle bonds (T, 3)) of
    consistently oriented triangles ``tri`` (see :class:`~.lattice.Topology`)."""
    # Directed edges e -> (a, b), one per triangle side; third vertex c.
    a = tri.ravel()
    b = np.roll(tri, -1, axis=1).ravel()
    c = np.roll(tri, -2, axis=1).ravel()
    t_of = np.repeat(np.arange(len(tri)), 3)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * n + hi
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    counts = np.diff(np.r_[starts, len(ks)])
    bonds = np.stack([lo[order][starts], hi[order][starts]], axis=1)
    # Interior edges: exactly two directed copies, (i, j) then (j, i) after orientation.
    s2 = starts[counts == 2]
    e1, e2 = order[s2], order[s2 + 1]
    hinges = np.stack([a[e1], b[e1], c[e1], c[e2]], axis=1)
    hinge_tris = np.stack([t_of[e1], t_of[e2]], axis=1)
    # Each bond is owned by the first triangle that has it (stable sort: lowest t);
    # the elastic kernel evaluates a spring inside its owner's loop iteration.
    bond_of = np.empty(len(key), dtype=np.int64)
    bond_of[order] = np.cumsum(np.r_[True, ks[1:] != ks[:-1]]) - 1
    owner = np.zeros(len(key), dtype=bool)
    owner[order[starts]] = True
    side_bond = np.where(owner, bond_of, -1).reshape(-1, 3)
    # sides in roll order are (ab, bc, ca); the kernel wants (ab, ac, bc)
    tri_bonds = np.ascontiguousarray(side_bond[:, [0, 2, 1]])
    return (bonds.astype(np.int64), hinges.astype(np.int64), hinge_tris.astype(np.int64),
            tri_bonds)


def orient(tri: np.ndarray, n: int) -> np.ndarray:
    """Return triangles oriented consistently; BFS flips only when the input is not."""
    a = tri.ravel()
    b = np.roll(tri, -1, axis=1).ravel()
    key_u = np.minimum(a, b) * n + np.maximum(a, b)
    _, inv, counts = np.unique(key_u, return_inverse=True, return_counts=True)
    if counts.max() > 2:
        bad = np.flatnonzero(counts[inv] > 2)[:5] // 3
        raise ValueError(
            f"edges shared by more than two triangles (non-manifold) at {bad.tolist()}"
        )
    directed = a * n + b
    if np.unique(directed).size == directed.size:
        return tri  # every interior edge is traversed once each way: consistent
    # Breadth-first propagation of the first triangle's orientation.
    tri = tri.copy()
    edge_tris: dict[int, list[int]] = {}
    for e, k in enumerate(key_u):
        edge_tris.setdefault(int(k), []).append(e // 3)
    seen = np.zeros(len(tri), dtype=bool)
    for seed in range(len(tri)):
        if seen[seed]:
            continue
        seen[seed] = True
        queue = [seed]
        while queue:
            t = queue.pop()
            for s in range(3):
                p, q = int(tri[t, s]), int(tri[t, (s + 1) % 3])
                for u in edge_tris[min(p, q) * n + max(p, q)]:
                    if u == t:
                        continue
                    row = [int(x) for x in tri[u]]
                    same = any(row[m] == p and row[(m + 1) % 3] == q for m in range(3))
                    if seen[u]:
                        if same:
                            raise ValueError("the triangulation is not orientable")
                        continue
                    if same:
                        tri[u] = tri[u][::-1]
                    seen[u] = True
                    queue.append(u)
    return tri
