"""Sparse symmetric factorisations behind one face: SuperLU (SciPy, always there) and
MKL PARDISO (the ``mkl`` wheel, where it installs), each giving a solve and the
inertia of the matrix it factored.

``Factorizer(pattern, perm)`` is made once per sparsity pattern and order;
``factorizer(M)`` factors a matrix of that pattern and returns a :class:`Factor`.
PARDISO's analysis (symbolic factorisation in the given order) is done once per
``Factorizer`` and reused by every numeric factorisation after it, and it stores one
triangle of the factor, not L and U (docs/benchmarks/factorization.md).
:func:`factorizer_for` hands out a recycled Factorizer of the same pattern and order
where one is idle (:meth:`Factorizer.recycle`), so that the relaxations and verdicts of
one sheet share one analysis.
"""

from __future__ import annotations

import os
import threading
import zlib

import numpy as np
import scipy.sparse as sp

from .faults import SettingError
from .pardiso import NotPositiveDefinite, Pardiso, mkl, mkl_threads

__all__ = ["BACKEND_VARIABLE", "BACKENDS", "Factor", "Factorizer", "PatternError",
           "available_backends", "default_backend", "factorizer_for", "mkl", "mkl_threads"]

#: The environment variable that picks a backend ("superlu" or "pardiso"); unset, the
#: fastest available (PARDISO where MKL loads, else SuperLU).
BACKEND_VARIABLE = "ASE_SHEET_FACTORIZATION"
BACKENDS = ("pardiso", "superlu")


class BackendMissing(SettingError, RuntimeError):
    """The backend asked for does not load here."""


class PatternError(ValueError):
    """A matrix with entries outside its Factorizer's pattern (make a new Factorizer)."""


class Factor:
    """A factorisation of a symmetric M = L D L^T in a fill-reducing order.

    ``solve(b)`` (n,) -> M^-1 b in the original order; ``positive``, ``negative``,
    ``small``: counts of D's positive and negative pivots and of those below the
    floor in size (None when the factorisation cannot tell: SuperLU pivoted off the
    diagonal); ``entries``: numbers the factor stores; ``nbytes``: the memory it
    holds (SuperLU: L and U's values and row indices; PARDISO: its own report of the
    analysis and factor's permanent memory)."""

    backend = ""

    def solve(self, b: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def definite(self) -> bool:
        """M is positive definite with every pivot above the floor."""
        return self.negative == 0 and self.small == 0

    positive: int | None
    negative: int | None
    small: int | None
    entries: int
    nbytes: int


class _SuperLUFactor(Factor):
    backend = "superlu"

    def __init__(self, M: sp.csr_matrix, perm: np.ndarray, iperm: np.ndarray, floor: float):
        from scipy.sparse.linalg import splu

        self._lu = lu = splu(M[perm][:, perm].tocsc(), permc_spec="NATURAL",
                             diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        self._perm, self._iperm = perm, iperm
        self.entries = int(lu.nnz)  # SuperLU's count, its supernodes' padding included
        self.nbytes = 12 * self.entries  # a value and a row index each
        if np.array_equal(lu.perm_r, lu.perm_c):
            # symmetric pivoting: U's diagonal is D of M = L D L^T, so its signs are M's inertia
            d = lu.U.diagonal()
            self.small = int(np.count_nonzero(np.abs(d) <= floor))
            self.negative = int(np.count_nonzero(d < -floor))
            self.positive = len(d) - self.small - self.negative
        else:
            self.positive = self.negative = self.small = None

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self._lu.solve(np.asarray(b, dtype=float)[self._perm])[self._iperm]


def available_backends() -> tuple[str, ...]:
    """The backends this machine has, fastest first."""
    return tuple(b for b in BACKENDS if b == "superlu" or mkl() is not None)


def default_backend() -> str:
    """``$ASE_SHEET_FACTORIZATION`` if set (an unavailable one is an error), else the
    fastest available."""
    asked = os.environ.get(BACKEND_VARIABLE, "").strip().lower()
    if asked:
        if asked not in BACKENDS:
            raise SettingError(f"{BACKEND_VARIABLE}={asked!r}: choose one of {BACKENDS}")
        if asked not in available_backends():
            raise BackendMissing(f"{BACKEND_VARIABLE}={asked!r}, but MKL's libmkl_rt does "
                                 "not load here: pip install mkl, or unset the variable")
        return asked
    return available_backends()[0]


class _PardisoFactor(Factor):
    backend = "pardiso"

    def __init__(self, handle: Pardiso, data: np.ndarray, floor: float = 0.0):
        self._h, self._data = handle, data
        handle.data = data
        handle.prepare()
        ip = handle.iparm
        try:
            handle._run(22, data)
        except NotPositiveDefinite:  # Cholesky only: no factor, no inertia
            handle.data = None
            self.positive = self.negative = self.small = None
            self.definite_failed = True
        self.entries = int(ip[17])
        self.nbytes = 1024 * int(ip[16])  # iparm(17): KiB kept after factorisation
        if self.definite_failed:
            return
        if handle.mtype == 2:
            d = handle.pivots()
            self.small = int(np.count_nonzero(np.abs(d) <= floor))
            self.negative = int(np.count_nonzero(d < -floor))
            self.positive = len(d) - self.small - self.negative
        else:
            self.small = int(ip[13])
            self.positive, self.negative = int(ip[21]), int(ip[22])

    definite_failed = False  # a Cholesky that met a pivot <= 0 (definite() False: no inertia)

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self.definite_failed:
            raise RuntimeError("the matrix is not positive definite: no factor to solve with")
        if self._h.data is not self._data:
            raise RuntimeError("this factor was replaced by a later factorisation of its "
                               "Factorizer, or the Factorizer was recycled")
        x = self._h._run(33, self._data, np.ascontiguousarray(b, dtype=float))
        assert x is not None  # a solve returns its solution
        return x


class Factorizer:
    """Factorisations of symmetric matrices of one sparsity ``pattern`` (n, n), in the
    fill-reducing order ``perm`` (n,), by ``backend`` (default :func:`default_backend`).

    ``floor``: pivots of size below ``floor`` times M's largest diagonal entry count as
    ``small`` (PARDISO perturbs them and counts them; the floor is rounded to a power of
    ten there).  With PARDISO the factor of the latest call replaces the one before.
    ``definite``: the matrices are meant to be positive definite (a preconditioner):
    PARDISO factors them by Cholesky (1.15x faster to factor, 1.15-1.3x to solve at
    side 60 than Bunch-Kaufman, docs/benchmarks/factorization.md), and a matrix that is
    not gets a factor with ``definite()`` False and no inertia (``negative`` None)."""

    def __init__(self, pattern: sp.spmatrix, perm: np.ndarray, backend: str | None = None,
                 floor: float = 1e-12, definite: bool = False):
        self.backend = default_backend() if backend is None else backend
        if self.backend not in available_backends():
            raise RuntimeError(f"factorization backend {self.backend!r} is not available "
                               f"here (available: {available_backends()})")
        self.perm = np.asarray(perm)
        self.iperm = np.empty_like(self.perm)
        self.iperm[self.perm] = np.arange(len(self.perm))
        self.floor = float(floor)
        self.definite = bool(definite)
        self._pardiso: Pardiso | None = None
        self._key = None  # where factorizer_for keeps it when recycled
        self._shape = pattern.shape
        if self.backend == "pardiso":
            pattern = _sorted_csr(pattern)
            upper = _upper(pattern)
            self._upper_pattern = (upper.indptr.copy(), upper.indices.copy())
            # a matrix of the pattern itself (SheetNewton's every one): its upper
            # triangle is a mask of its values, no copy of the matrix (memory at 10^6 nodes)
            self._full_pattern = (pattern.indptr.copy(), pattern.indices.copy())
            rows = np.repeat(np.arange(pattern.shape[0]), np.diff(pattern.indptr))
            self._mask = pattern.indices >= rows
            if int(self._mask.sum()) != len(upper.indices):  # a diagonal entry not stored
                self._mask = None
            self._pardiso = Pardiso(mkl(), upper, self.perm,
                                     int(round(-np.log10(self.floor))),
                                     mtype=2 if self.definite else -2)

    def __call__(self, M: sp.spmatrix) -> Factor:
        M = sp.csr_matrix(M)
        if M.shape != self._shape:
            raise ValueError(f"matrix of shape {M.shape}, the Factorizer's is {self._shape}")
        if self._pardiso is None:
            scale = float(np.abs(M.diagonal()).max()) or 1.0
            return _SuperLUFactor(M, self.perm, self.iperm, self.floor * scale)
        M = _sorted_csr(M)
        floor = (self.floor * (float(np.abs(M.diagonal()).max()) or 1.0)
                 if self.definite else 0.0)
        full = self._full_pattern
        if (self._mask is not None and np.array_equal(M.indptr, full[0])
                and np.array_equal(M.indices, full[1])):
            return _PardisoFactor(self._pardiso, np.ascontiguousarray(M.data[self._mask],
                                                                      dtype=float), floor)
        upper = _upper(M)
        indptr, indices = self._upper_pattern
        if np.array_equal(upper.indptr, indptr) and np.array_equal(upper.indices, indices):
            data = upper.data
        else:  # fewer entries stored (a sum that dropped exact zeros): scatter into the pattern
            n = self._shape[0]
            known = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr)) * n + indices
            given = np.repeat(np.arange(n, dtype=np.int64), np.diff(upper.indptr)) * n \
                + upper.indices
            at = np.searchsorted(known, given)
            if np.any(at >= len(known)) or not np.array_equal(known[np.minimum(
                    at, len(known) - 1)], given):
                raise PatternError("the matrix has entries outside the Factorizer's pattern")
            data = np.zeros(len(known))
            data[at] = upper.data
        return _PardisoFactor(self._pardiso, np.ascontiguousarray(data, dtype=float), floor)

    def release(self) -> None:
        """Free the backend's memory (PARDISO's analysis and factor)."""
        if self._pardiso is not None:
            self._pardiso.release()
            self._pardiso = None

    def _same(self, pattern: sp.csr_matrix, perm: np.ndarray) -> bool:
        full = self._full_pattern
        return (pattern.shape == self._shape and np.array_equal(perm, self.perm)
                and np.array_equal(pattern.indptr, full[0])
                and np.array_equal(pattern.indices, full[1]))

    def recycle(self) -> None:
        """Done with this Factorizer: a factor it gave can no longer solve, and where it
        came from :func:`factorizer_for` and its factor holds at most
        :data:`RECYCLE_MAX_BYTES`, its analysis is kept (with that factor's memory) for
        the next caller of the same pattern and order in this thread; otherwise
        :meth:`release`."""
        key = self._key
        handle = self._pardiso
        if (handle is None or key is None
                or 1024 * int(handle.iparm[16]) > RECYCLE_MAX_BYTES):
            self.release()
            return
        handle.retire_factor()
        idle = _idle()
        other = idle.pop(key, None)
        if other is not None and other is not self:
            other.release()
        idle[key] = self
        while len(idle) > IDLE_KEPT:
            idle.pop(next(iter(idle))).release()


#: Recycled Factorizers by backend, floor, kind, pattern and order, per thread
#: (:func:`factorizer_for`), the last :data:`IDLE_KEPT` kept: an analysis costs ~40 ms
#: at side 60 (the Hessian's upper triangle and PARDISO's symbolic phase), paid
#: otherwise by every relaxation and every verdict on the same sheet.
_LOCAL = threading.local()
IDLE_KEPT = 2
#: Largest factor (bytes, PARDISO's own count) an idle Factorizer may hold: 36 MB at
#: side 60; a sheet whose factor is larger is released (its analysis is a small part
#: of one factorisation there, and two idle factors of 10^6 nodes would not fit).
RECYCLE_MAX_BYTES = 256 * 2**20


def _idle() -> dict:
    if not hasattr(_LOCAL, "idle"):
        _LOCAL.idle = {}
    return _LOCAL.idle


def factorizer_for(pattern: sp.spmatrix, perm: np.ndarray, backend: str | None = None,
                   floor: float = 1e-12, definite: bool = False) -> Factorizer:
    """A :class:`Factorizer` of ``pattern`` in ``perm``: a recycled one of the same
    backend, floor, kind (``definite``), pattern and order if one is idle (its analysis
    reused: the same factors to the bit), else a new one.  Give it back with
    :meth:`Factorizer.recycle`."""
    backend = default_backend() if backend is None else backend
    if backend != "pardiso":  # SuperLU keeps no analysis
        return Factorizer(pattern, perm, backend, floor, definite)
    pattern = _sorted_csr(pattern)
    order = np.ascontiguousarray(perm, dtype=np.int64)
    key = (backend, mkl_threads(), float(floor), bool(definite), pattern.shape, pattern.nnz,
           zlib.crc32(np.ascontiguousarray(pattern.indptr, dtype=np.int64).data),
           zlib.crc32(np.ascontiguousarray(pattern.indices, dtype=np.int32).data),
           zlib.crc32(order.data))
    found = _idle().pop(key, None)
    if found is not None and not found._same(pattern, order):  # a checksum collision
        found.release()
        found = None
    if found is None or found._pardiso is None:
        found = Factorizer(pattern, perm, backend, floor, definite)
    found._key = key
    return found


def _sorted_csr(M: sp.spmatrix) -> sp.csr_matrix:
    M = sp.csr_matrix(M)
    if not M.has_sorted_indices:
        M = M.sorted_indices()
    return M


def _upper(M: sp.spmatrix) -> sp.csr_matrix:
    """The upper triangle of M, sorted, with every diagonal entry stored (PARDISO's
    form; stored zeros kept: the pattern is the matrix's, not its values')."""
    C = sp.triu(M, format="coo")
    n = M.shape[0]
    rows = np.concatenate([C.row, np.arange(n)])
    cols = np.concatenate([C.col, np.arange(n)])
    vals = np.concatenate([C.data, np.zeros(n)])
    U = sp.csr_matrix((vals, (rows, cols)), shape=M.shape)
    U.sum_duplicates()
    U.sort_indices()
    return U
