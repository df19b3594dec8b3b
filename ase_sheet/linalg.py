"""The linear algebra of a constrained sheet: reduced coordinates, the reduced
Hessian, a fill-reducing order, a shifted symmetric factorisation, a Lanczos bound.

Free coordinates q with x = x0 + P q (:func:`reduction_matrix`) for MirrorSymmetry and
the ASE constraints that act node by node; H_q = P^T H P (:class:`ReducedHessian`).
"""

from __future__ import annotations

import zlib

import numpy as np
import scipy.sparse as sp
from ase import Atoms
from ase.constraints import FixAtoms, FixCartesian, FixedLine, FixedPlane

from .constraints import MirrorSymmetry
from .factorization import Factorizer

#: ASE constraints whose ``adjust_forces`` projects each node's force on its own (a
#: linear, node-by-node projection): :func:`reduction_matrix` reads that projection off
#: the constraint instead of knowing its parameters.  Others (FixCom, FixBondLength,
#: Hookean, ...) couple nodes or are not linear and are refused.
NODE_PROJECTIONS = (FixAtoms, FixCartesian, FixedPlane, FixedLine)

_MIRROR = np.diag([1.0, -1.0, 1.0])  # y -> -y: an image moves as its master, mirrored


def _forbidden(atoms: Atoms, c) -> np.ndarray:
    """(N, 3, 3) per-node Gram matrix (I - P)^T (I - P) of the directions constraint
    ``c`` forbids, with P its per-node force projection (read off ``adjust_forces``)."""
    n = len(atoms)
    cols = []
    for k in range(3):
        f = np.zeros((n, 3))
        f[:, k] = 1.0
        c.adjust_forces(atoms, f)
        cols.append(f)
    Q = np.eye(3) - np.stack(cols, axis=2)  # Q[i] = I - P_i
    return np.einsum("nki,nkj->nij", Q, Q)


def reduction_matrix(atoms: Atoms) -> sp.csr_matrix:
    """P (3N, n): symmetric, constraint-respecting displacements dx = P dq.

    Handles MirrorSymmetry (with its pin) and, alone or with it, the ASE constraints
    that act node by node (:data:`NODE_PROJECTIONS`: FixAtoms, FixCartesian,
    FixedPlane, FixedLine), in one way: each node's forbidden directions are read off
    the constraint's force projection, an image node forbids (mirrored) what its
    master may not do, and each free node gets one column per direction left.  Any
    other constraint raises ``NotImplementedError`` rather than being ignored.
    """
    n = len(atoms)
    G = np.zeros((n, 3, 3))  # per node: Gram matrix of the forbidden directions
    image_of = np.full(n, -1, dtype=np.int64)  # master -> its image
    is_image = np.zeros(n, dtype=bool)
    for c in atoms.constraints:
        if isinstance(c, MirrorSymmetry):
            image_of[c.pairs[:, 0]] = c.pairs[:, 1]
            is_image[c.pairs[:, 1]] = True
            G[c.plane, 1, 1] += 1.0
            if c.pin is not None:
                G[c.pin, 0, 0] += 1.0
        elif isinstance(c, NODE_PROJECTIONS):
            G += _forbidden(atoms, c)
        else:
            names = ", ".join(t.__name__ for t in (MirrorSymmetry, *NODE_PROJECTIONS))
            raise NotImplementedError(
                f"SheetNewton handles linear node-by-node constraints ({names}), not "
                f"{type(c).__name__}; relax with an ASE optimiser instead"
            )
    masters = np.flatnonzero(image_of >= 0)
    # a master may move only as its image may (the image follows it, mirrored)
    G[masters] += _MIRROR @ G[image_of[masters]] @ _MIRROR
    # one column per direction a free node keeps, in node order; axis-aligned nodes
    # (no constraint, FixAtoms, FixCartesian, the mirror's plane and pin) keep their
    # free Cartesian axes, the others an orthonormal basis of what is left
    diag = np.abs(G - G * np.eye(3)).max(axis=(1, 2)) == 0.0
    keep = (np.diagonal(G, axis1=1, axis2=2) == 0.0) & (diag & ~is_image)[:, None]
    general = np.flatnonzero(~diag & ~is_image)
    bases = {}
    for i in general:
        w, v = np.linalg.eigh(G[i])
        bases[i] = v[:, w <= 1e-12 * max(np.trace(G[i]), 1.0)]
    count = keep.sum(axis=1)
    for i, B in bases.items():
        count[i] = B.shape[1]
    start = np.cumsum(count) - count
    # the axis-aligned nodes at once: node i's kept axis c is its column start + rank
    node, axis = np.nonzero(keep)
    rank = (np.cumsum(keep, axis=1) - 1)[node, axis]
    rows, cols, vals = [3 * node + axis], [start[node] + rank], [np.ones(len(node))]
    for i, B in bases.items():
        r, j = np.nonzero(B)
        rows.append(3 * i + r)
        cols.append(start[i] + j)
        vals.append(B[r, j])
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    # an image repeats its master's columns, mirrored
    image = image_of[r // 3]
    m = image >= 0
    axis_m = r[m] % 3
    r = np.concatenate([r, 3 * image[m] + axis_m])
    c = np.concatenate([c, c[m]])
    v = np.concatenate([v, np.diagonal(_MIRROR)[axis_m] * v[m]])
    return sp.csr_matrix((v, (r, c)), shape=(3 * n, int(count.sum())))


def constrained_part(atoms: Atoms, dx: np.ndarray) -> np.ndarray:
    """The part of displacements ``dx`` (N, 3) that ``atoms``' constraints forbid
    (what is left after projecting onto the columns of :func:`reduction_matrix`,
    which are orthogonal): zero for a move the constraints allow."""
    P = reduction_matrix(atoms)
    norms = np.asarray(P.multiply(P).sum(axis=0)).ravel()
    flat = np.asarray(dx, dtype=float).reshape(-1)
    free = P @ ((P.T @ flat) / np.where(norms > 0, norms, 1.0))
    return (flat - free).reshape(-1, 3)


class ReducedHessian:
    """``P^T H P`` (n, n) for a fixed reduction P (3N, n), by one sparse product with
    H's values: which entries of H add (with which signs) into which entry of the
    reduced matrix is worked out once per pattern of H and reused while the pattern
    stays (a calculator's Hessian keeps its pattern): a sixth of the time of the two
    general sparse products it replaces (docs/benchmarks/cold_start.md); above
    :data:`REDUCTION_MAP_MAX` entries of H, those two products (memory)."""

    def __init__(self, P: sp.spmatrix):
        self.P = sp.csr_matrix(P)
        self._PT: sp.csr_matrix | None = None
        self._pattern: tuple[np.ndarray, np.ndarray] | None = None

    def _build(self, H: sp.csr_matrix) -> None:
        key = _fingerprint(self.P, with_data=True) + _fingerprint(H)
        hit = _REDUCTIONS.get(key)
        arrays = (self.P.indptr, self.P.indices, self.P.data, H.indptr, H.indices)
        if hit is not None and all(np.array_equal(x, y)
                                   for x, y in zip(hit["arrays"], arrays, strict=True)):
            self._G, self._indptr, self._indices = hit["G"], hit["indptr"], hit["indices"]
            self._pattern = hit["arrays"][3:]
            return
        self._map(H)
        assert self._pattern is not None  # _map sets it
        _REDUCTIONS[key] = {"G": self._G, "indptr": self._indptr, "indices": self._indices,
                            "arrays": (self.P.indptr.copy(), self.P.indices.copy(),
                                       self.P.data.copy(), *self._pattern)}
        while len(_REDUCTIONS) > 2:
            del _REDUCTIONS[next(iter(_REDUCTIONS))]

    def _map(self, H: sp.csr_matrix) -> None:
        P, n3 = self.P, H.shape[0]
        prow = np.diff(P.indptr)
        rows = np.repeat(np.arange(n3), np.diff(H.indptr))
        cols = H.indices.astype(np.int64)

        if prow.max(initial=0) <= 1:  # each coordinate in at most one column (no oblique
            k2 = np.flatnonzero((prow[rows] == 1) & (prow[cols] == 1))  # constraint)
            pa, pb = P.indptr[rows[k2]], P.indptr[cols[k2]]
        else:
            def expand(k, i):
                # each (entry k, coordinate i) once per entry of P's row i: (k, P's entry)
                c = prow[i]
                k2 = np.repeat(k, c)
                first = np.repeat(np.cumsum(c) - c, c)
                at = P.indptr[i][np.repeat(np.arange(len(k)), c)]
                return k2, at + np.arange(len(k2)) - first

            k1, pa = expand(np.arange(len(cols)), rows)
            k2, pb = expand(k1, cols[k1])
            pa = np.repeat(pa, prow[cols[k1]])
        n = P.shape[1]
        keys = P.indices[pa].astype(np.int64) * n + P.indices[pb]
        uniq, entry = np.unique(keys, return_inverse=True)
        self._G = sp.csr_matrix((P.data[pa] * P.data[pb], (entry.ravel(), k2)),
                                shape=(len(uniq), len(cols)))
        self._indptr = np.searchsorted(uniq // n, np.arange(n + 1)).astype(np.int64)
        self._indices = (uniq % n).astype(np.int32)
        self._pattern = (H.indptr.copy(), H.indices.copy())

    def __call__(self, H: sp.spmatrix) -> sp.csr_matrix:
        H = sp.csr_matrix(H)
        if H.nnz > REDUCTION_MAP_MAX:
            if self._PT is None:
                self._PT = self.P.T.tocsr()
            out = (self._PT @ H @ self.P).tocsr()
            out.sort_indices()
            return out
        if not H.has_sorted_indices:
            H = H.sorted_indices()
        known = self._pattern
        if known is None or not (np.array_equal(known[0], H.indptr)
                                 and np.array_equal(known[1], H.indices)):
            self._build(H)
        n = self.P.shape[1]
        return sp.csr_matrix((self._G @ H.data, self._indices, self._indptr), shape=(n, n))


def _lowest_ritz_value(H: sp.csr_matrix, steps: int = 100) -> float:
    """The lowest Ritz value of symmetric H from ``steps`` Lanczos iterations (fully
    reorthogonalised, from a constant vector): never below H's lowest eigenvalue, by
    Cauchy interlacing, however far from it, and at a fixed cost, which ARPACK run to
    convergence is not on a nearly singular H (docs/benchmarks/cold_start.md)."""
    from scipy.linalg import eigh_tridiagonal

    n = H.shape[0]
    steps = min(steps, n)
    Q = np.empty((steps, n))
    alpha, beta = np.empty(steps), np.empty(steps)
    q = np.full(n, 1.0 / np.sqrt(n))
    m = 0
    for j in range(steps):
        Q[j], m = q, j + 1
        w = H @ q
        alpha[j] = q @ w
        for _ in range(2):  # "twice is enough" (Parlett)
            w -= Q[:m].T @ (Q[:m] @ w)
        beta[j] = np.linalg.norm(w)
        if beta[j] <= 1e-12 * max(abs(alpha[j]), 1.0):
            break
        q = w / beta[j]
    return float(eigh_tridiagonal(alpha[:m], beta[:m - 1], eigvals_only=True,
                                  select="i", select_range=(0, 0))[0])


#: The last two reductions worked out, by the fingerprints of P and of H's pattern: a
#: study's every point builds a new SheetNewton on the same sheet (the map takes ~0.13 s
#: at side 60, a few Newton steps' saving).  A hit is confirmed array by array.
_REDUCTIONS: dict = {}

#: Hessians with more entries than this are reduced by two sparse products instead of
#: the map: the map's construction needs ~60 bytes per entry of H at once and keeps 12
#: (at 10^6 nodes, 8 GB and 1.5 GB), the products ~12 at once and none kept
#: (docs/benchmarks/factorization.md).
REDUCTION_MAP_MAX = 60_000_000


def _fingerprint(A: sp.csr_matrix, with_data: bool = False) -> tuple:
    arrays = (A.indptr, A.indices, A.data) if with_data else (A.indptr, A.indices)
    return (A.shape, A.nnz) + tuple(zlib.crc32(np.ascontiguousarray(x).data) for x in arrays)


def dissection_order(xy: np.ndarray, graph: sp.csr_matrix, leaf: int = 25) -> np.ndarray:
    """A nested-dissection ordering of the unknowns of a sheet (n,) from their (n, 2)
    positions and the Hessian's pattern: halve along the longer extent, order the two
    halves first (recursively) and the separator between them last, down to ``leaf``
    unknowns.  For a 2-D mesh this keeps the fill of the factor low: factorisations
    faster than with SuperLU's MMD and COLAMD orderings on every sheet of
    ``benchmarks/bench_ordering.py`` (docs/benchmarks/ordering.md), where leaves of 25
    instead of 200 unknowns cut factorisation and solve times by 8-35 %.  Any
    permutation is correct; this one is only faster."""
    graph = graph.tocsr()
    out: list[np.ndarray] = []

    def split(idx: np.ndarray) -> None:
        if len(idx) <= leaf:
            out.append(idx)
            return
        c = xy[idx]
        ax = 0 if np.ptp(c[:, 0]) >= np.ptp(c[:, 1]) else 1
        lo = c[:, ax] < np.median(c[:, ax])
        left, right = idx[lo], idx[~lo]
        if len(left) == 0 or len(right) == 0:
            out.append(idx)
            return
        touches = graph[right][:, left].getnnz(axis=1) > 0
        split(left)
        split(right[~touches])
        out.append(right[touches])

    split(np.arange(len(xy)))
    return np.concatenate(out)


#: Fill-reducing orders by the pattern of the matrix they order (the sheet and its
#: constraints): a study relaxes and certifies every point on one sheet, and the order
#: takes 0.17 s at side 60, more than a factorisation.  Any order gives the same
#: solves to round-off and the same inertia; one from a neighbouring state's positions
#: is only as fast or slower.
_ORDERS: dict = {}


def order_for(xy: np.ndarray, graph: sp.csr_matrix) -> np.ndarray:
    """:func:`dissection_order` of ``graph``'s unknowns at ``xy`` (n, 2), or the one
    already worked out for a matrix of the same pattern (the last two kept)."""
    key = (graph.shape, graph.nnz, zlib.crc32(np.ascontiguousarray(graph.indptr).data),
           zlib.crc32(np.ascontiguousarray(graph.indices).data))
    perm = _ORDERS.get(key)
    if perm is None:
        perm = _ORDERS[key] = dissection_order(xy, graph)
        while len(_ORDERS) > 2:
            del _ORDERS[next(iter(_ORDERS))]
    return perm


#: Pivots below this fraction of H's largest diagonal entry count as zeros.
PIVOT_FLOOR = 1e-12


def shifted(H: sp.csr_matrix, sigma: float) -> sp.csr_matrix:
    """H + sigma I (n, n) on H's own pattern when H stores its whole diagonal (a sum of
    sparse matrices drops entries that come out exactly zero, and a factorisation's
    analysis is kept per pattern)."""
    H = sp.csr_matrix(H)
    if not sigma:
        return H
    n = H.shape[0]
    rows = np.repeat(np.arange(n), np.diff(H.indptr))
    at = np.flatnonzero(H.indices == rows)
    if len(at) != n:
        return (H + sigma * sp.identity(n, format="csr")).tocsr()
    M = H.copy()
    M.data[at] += sigma
    return M


def shifted_factor(H: sp.csr_matrix, sigma: float, perm: np.ndarray, bound: bool = False,
                   tries: int = 40, factorizer: Factorizer | None = None):
    """A sparse symmetric factorisation of M = H + sigma' I, positive definite, with the
    smallest sigma' of sigma, 10 sigma, ... (from 1e-9 of H's largest diagonal entry).

    ``perm`` orders the unknowns (:func:`dissection_order`); ``factorizer`` (a
    :class:`~ase_sheet.factorization.Factorizer` of H's pattern in that order, reused
    across calls) picks the backend, by default the fastest available.  A pivot below
    :data:`PIVOT_FLOOR` of the scale is a zero (a flat sheet on a support it only
    touches: its vertical translation), and M's norm along it no norm: that is shifted
    too.  With ``bound``, when the first try fails the shifts a Lanczos bound rules out
    are skipped (sigma below -lambda_min(H) leaves M indefinite; the lowest Ritz value
    theta >= lambda_min): the same shift, up to eight factorisations fewer from a far
    start.  Returns (factor of M, M, sigma', factorisations tried, shifts skipped).
    """
    scale = float(np.abs(H.diagonal()).max()) or 1.0
    if factorizer is None:
        factorizer = Factorizer(H, perm, floor=PIVOT_FLOOR)
    skipped = 0
    for k in range(1, tries + 1):
        M = shifted(H, sigma)
        factor = factorizer(M)
        if factor.definite():
            return factor, M, sigma, k, skipped
        if sigma == 0.0 and bound and k == 1:
            floor = 0.99 * -_lowest_ritz_value(H)
            while max(10.0 * sigma, 1e-9 * scale) < floor:
                sigma = max(10.0 * sigma, 1e-9 * scale)
                skipped += 1
        sigma = max(10.0 * sigma, 1e-9 * scale)
    raise RuntimeError("SheetNewton: could not make the preconditioner positive definite")
