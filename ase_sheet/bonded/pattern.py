"""Sparsity pattern of the sheet Hessian, built once per topology.

Kernels add 3x3 blocks straight into the ``data`` array of a fixed CSR matrix; the
``slots`` arrays map (block, entry) to the position in ``data``.  Building the pattern
costs one sort of the coupled node pairs; every Hessian after that
is a kernel call with no sorting and no COO-to-CSR conversion.  ``pattern_of`` keeps
one pattern per Topology, so calculators built for the same sheet (a study builds one
per point) share it instead of each sorting again.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..mesh.lattice import Topology, per_topology


@dataclass(frozen=True, eq=False)
class HessianPattern:
    """CSR structure (3N x 3N) and slot maps: bonds (4B, 9), hinges (16H, 9), nodes (N, 9)."""

    shape: tuple[int, int]
    indptr: np.ndarray
    indices: np.ndarray
    bond_slots: np.ndarray
    hinge_slots: np.ndarray
    node_slots: np.ndarray

    @property
    def nnz(self) -> int:
        return len(self.indices)

    def matrix(self, data: np.ndarray) -> sp.csr_matrix:
        return sp.csr_matrix((data, self.indices, self.indptr), shape=self.shape)


def _block_keys(p: np.ndarray, q: np.ndarray, n3: int) -> np.ndarray:
    """Row-major CSR keys (row * 3N + col) of the 9 entries of blocks (p, q): (nblk, 9)."""
    r = np.arange(3)
    rows = 3 * p[:, None, None] + r[None, :, None]
    cols = 3 * q[:, None, None] + r[None, None, :]
    return (rows * n3 + cols).reshape(len(p), 9)


def build_pattern(topo: Topology) -> HessianPattern:
    """The CSR pattern of the Hessian of ``topo`` and its slot maps.  Every coupled node
    pair (p, q) owns a full 3x3 block, so the pattern is laid out block by block: one
    sort of the node pairs (a ninth of the entries), rows 3p + r holding p's blocks in
    q order, three columns each.  The same row-major CSR as sorting every entry's key."""
    n = topo.n_nodes
    b = topo.bonds.astype(np.int64)
    bp = np.stack([b[:, 0], b[:, 0], b[:, 1], b[:, 1]], axis=1).ravel()
    bq = np.stack([b[:, 0], b[:, 1], b[:, 0], b[:, 1]], axis=1).ravel()
    h = topo.hinges.astype(np.int64)
    hp = np.repeat(h, 4, axis=1).ravel()
    hq = np.tile(h, (1, 4)).ravel()
    nodes = np.arange(n, dtype=np.int64)
    pairs = [bp * n + bq, hp * n + hq, nodes * n + nodes]
    sizes = [len(k) for k in pairs]
    blocks, which = np.unique(np.concatenate(pairs), return_inverse=True)
    p, q = blocks // n, blocks % n
    degree = np.bincount(p, minlength=n)  # blocks in node p's rows
    first = np.cumsum(degree) - degree  # blocks before node p's rows
    rank = np.arange(len(blocks)) - first[p]
    r = np.arange(3)
    # entry (block, r, c) sits at 9 first[p] + 3 r degree[p] + 3 rank + c
    at = ((9 * first[p] + 3 * rank)[:, None, None]
          + 3 * r[None, :, None] * degree[p][:, None, None] + r[None, None, :])
    at = at.reshape(len(blocks), 9)
    n3 = 3 * n
    indices = np.empty(9 * len(blocks), dtype=np.int32 if n3 < 2**31 else np.int64)
    indices[at] = (3 * q[:, None] + np.tile(r, 3)[None, :])
    indptr = np.empty(n3 + 1, dtype=np.int64)
    indptr[:-1] = (9 * first[:, None] + 3 * r[None, :] * degree[:, None]).ravel()
    indptr[-1] = 9 * len(blocks)
    # 32-bit slots while they can (the hinges' are 432 per node: 1.7 GB fewer at 10^6 nodes)
    slot = np.int32 if 9 * len(blocks) < 2**31 else np.int64
    bs, hs, ns = np.split(at.astype(slot)[which.ravel()], np.cumsum(sizes)[:-1])
    return HessianPattern(shape=(n3, n3), indptr=indptr, indices=indices,
                          bond_slots=bs, hinge_slots=hs, node_slots=ns)


_PATTERNS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def pattern_of(topo: Topology) -> HessianPattern:
    """The Hessian pattern of a topology, built on first use and kept while it lives."""
    return per_topology(_PATTERNS, topo, build_pattern)


def block_slots(pat: HessianPattern, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(M, 9) positions in ``data`` of the 3x3 blocks (p[m], q[m]), which must be in
    the pattern (node pairs joined by a bond or a hinge, or p == q)."""
    n3 = pat.shape[0]
    rows = np.repeat(np.arange(n3, dtype=np.int64), np.diff(pat.indptr))
    keys = rows * n3 + pat.indices
    want = _block_keys(np.asarray(p, dtype=np.int64), np.asarray(q, dtype=np.int64), n3)
    at = np.searchsorted(keys, want)
    if (at >= len(keys)).any() or (keys[np.minimum(at, len(keys) - 1)] != want).any():
        raise ValueError("block_slots: a block lies outside the Hessian pattern")
    return at
