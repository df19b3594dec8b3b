"""MKL PARDISO through ctypes: the library (from the ``mkl`` wheel), the threads it may
use, and one handle per sparsity pattern with its phases (analysis, factorisation,
solve, release).  :mod:`~ase_sheet.factorization` builds its factors on it.
"""

from __future__ import annotations

import ctypes
import glob
import os
import sys
import threading

import numpy as np
import scipy.sparse as sp


def _mkl_library():
    """MKL's single dynamic library, from the ``mkl`` wheel (sys.prefix/lib) or the
    loader's path; None where there is none."""
    candidates = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")), key=len)
    candidates += sorted(glob.glob(os.path.join(sys.prefix, "Library", "bin", "mkl_rt*.dll")))
    candidates += ["libmkl_rt.so.3", "libmkl_rt.so.2", "libmkl_rt.so"]
    for path in candidates:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        if hasattr(lib, "pardiso"):
            return lib if _lp64(lib) and _threading(lib) else None
    return None


#: MKL's threading layers (``MKL_Set_Threading_Layer``): Intel OpenMP, which relax()'s
#: thread limits and ``KMP_BLOCKTIME`` are written for, or none at all.
_INTEL, _SEQUENTIAL = 0, 1


def _threading(lib) -> bool:
    """Intel OpenMP as MKL's threading layer (sequential if the environment asks for
    it): ``MKL_THREADING_LAYER=TBB`` without libtbb ended the process (oneMKL FATAL
    ERROR).  An other layer asked for is said in one line and not used."""
    asked = os.environ.get("MKL_THREADING_LAYER", "").strip().upper()
    layer = _SEQUENTIAL if asked == "SEQUENTIAL" else _INTEL
    setter = getattr(lib, "MKL_Set_Threading_Layer", None)
    if setter is None or setter(layer) != layer:
        sys.stderr.write("ase_sheet: MKL's threading layer cannot be set: factorising with "
                         "SuperLU instead of PARDISO\n")
        return False
    if asked not in ("", "INTEL", "SEQUENTIAL"):
        sys.stderr.write(f"ase_sheet: MKL_THREADING_LAYER={asked} not used: PARDISO runs on "
                         "Intel OpenMP (or SEQUENTIAL)\n")
    return True


#: MKL's 32-bit-integer interface (``MKL_INTERFACE_LP64``), the one the binding's
#: int32 arrays are written for.
_LP64 = 0


def _lp64(lib) -> bool:
    """Set MKL's interface layer to LP64 before any other MKL call: the environment's
    ``MKL_INTERFACE_LAYER=ILP64`` made every PARDISO call fail (error -2, its int32
    arrays read as int64).  False, with one line saying so, where MKL refuses (another
    layer fixed already): the caller falls back to SuperLU."""
    setter = getattr(lib, "MKL_Set_Interface_Layer", None)
    if setter is not None and setter(_LP64) == _LP64:
        return True
    layer = os.environ.get("MKL_INTERFACE_LAYER", "?")
    sys.stderr.write(f"ase_sheet: MKL keeps its interface layer {layer}, not LP64: "
                     "factorising with SuperLU instead of PARDISO\n")
    return False


_MKL: list = []  # [library or None], looked up once


def mkl():
    """MKL's library (None where it does not load), loaded on first use.

    Intel's OpenMP threads spin for 200 ms after each parallel region by default,
    taking a core from the Python thread between solves: the standard cold start ran
    10.4 s so and 8.6 s with ``KMP_BLOCKTIME=0`` (docs/benchmarks/factorization.md),
    which is set here unless the environment sets it (read when the runtime starts)."""
    if not _MKL:
        os.environ.setdefault("KMP_BLOCKTIME", "0")
        _MKL.append(_mkl_library())
    return _MKL[0]


def mkl_threads() -> int:
    """The threads MKL may use now (threadpoolctl's limits set it); 1 without MKL."""
    lib = mkl()
    return int(lib.MKL_Get_Max_Threads()) if lib is not None else 1


#: Every PARDISO call of the process holds it: two threads calling PARDISO at once (on
#: handles of their own, MKL on two threads each) hung in 4 of 6 probes with the
#: ``mkl`` wheel here (a garbage collection in a Dask client's thread releases a handle
#: so; docs/benchmarks/factorization.md); none hung with it.  Re-entrant: a collection
#: inside a call's argument set-up may release another handle in the same thread.
_PARDISO_LOCK = threading.RLock()

_INT = ctypes.c_int32
_P_INT = ctypes.POINTER(_INT)
_P_DBL = ctypes.POINTER(ctypes.c_double)


class NotPositiveDefinite(RuntimeError):
    """PARDISO's Cholesky met a pivot <= 0 (its error -4)."""


class Pardiso:
    """One MKL PARDISO handle for real symmetric matrices of one pattern, analysed once
    in the order given (Intel oneMKL reference, "pardiso", iparm numbering there
    one-based, here zero-based): indefinite (mtype -2, Bunch-Kaufman, the inertia
    counted) or positive definite (mtype 2, Cholesky, the pivots read back by
    ``pardiso_getdiag``)."""

    def __init__(self, lib, upper: sp.csr_matrix, perm: np.ndarray | None, floor_exponent: int,
                 mtype: int = -2):
        self._lib = lib
        self._call = lib.pardiso
        self._call.restype = None
        self.mtype = int(mtype)
        self.n = upper.shape[0]
        self.pt = np.zeros(64, dtype=np.int64)
        iparm = np.zeros(64, dtype=np.int32)
        iparm[0] = 1  # these settings, not the defaults
        iparm[1] = 2  # METIS, where no order is given
        iparm[4] = 0 if perm is None else 1  # the order is given in perm
        iparm[7] = 0  # iterative refinement only after perturbed pivots
        iparm[9] = floor_exponent  # pivots below 10^-this of the norm are perturbed, counted
        iparm[10] = 0  # no scaling, no matching: D's signs stay M's inertia
        iparm[12] = 0
        iparm[17] = -1  # report the factor's entries
        iparm[20] = 1  # Bunch-Kaufman 1x1 and 2x2 pivots
        iparm[34] = 1  # zero-based indices
        iparm[55] = 1 if self.mtype == 2 else 0  # the factor's diagonal kept for getdiag
        self.iparm = iparm
        self.ia = np.ascontiguousarray(upper.indptr, dtype=np.int32)
        self.ja = np.ascontiguousarray(upper.indices, dtype=np.int32)
        # PARDISO's perm[k] is the k-th unknown in its order (zero-based, as the indices)
        self.perm = np.ascontiguousarray(np.arange(self.n) if perm is None else perm,
                                         dtype=np.int32)
        self.data: np.ndarray | None = np.ascontiguousarray(upper.data, dtype=float)
        self._run(11, self.data)
        self.threads = mkl_threads()

    def prepare(self) -> None:
        """Analyse again when MKL may now use fewer threads than the analysis did: a
        factorisation with fewer crashed (an analysis on 2 threads, then a
        factorisation under relax()'s one-thread limit: a segmentation fault)."""
        threads = mkl_threads()
        if threads < self.threads:
            data = self.data if self.data is not None else np.zeros(len(self.ja))
            self.release()
            self._run(11, data)
            self.threads = threads

    def _run(self, phase: int, a: np.ndarray, b: np.ndarray | None = None) -> np.ndarray | None:
        x = np.zeros(self.n) if b is not None else None
        bb = b if b is not None else np.zeros(1)
        xx = x if x is not None else np.zeros(1)
        err = _INT(0)
        args = (self.pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)),
                ctypes.byref(_INT(1)), ctypes.byref(_INT(1)), ctypes.byref(_INT(self.mtype)),
                ctypes.byref(_INT(phase)), ctypes.byref(_INT(self.n)),
                a.ctypes.data_as(_P_DBL), self.ia.ctypes.data_as(_P_INT),
                self.ja.ctypes.data_as(_P_INT), self.perm.ctypes.data_as(_P_INT),
                ctypes.byref(_INT(1)), self.iparm.ctypes.data_as(_P_INT),
                ctypes.byref(_INT(0)), bb.ctypes.data_as(_P_DBL), xx.ctypes.data_as(_P_DBL),
                ctypes.byref(err))
        with _PARDISO_LOCK:
            self._call(*args)
        if err.value == -4 and self.mtype == 2 and phase == 22:
            raise NotPositiveDefinite("a pivot <= 0")
        if err.value != 0:
            raise RuntimeError(f"MKL PARDISO phase {phase} failed with error {err.value}")
        return x

    def pivots(self) -> np.ndarray:
        """(n,) the pivots of the last factorisation (mtype 2: those of L D L^T with
        L's diagonal ones, as ``pardiso_getdiag`` returns them)."""
        df, da, err = np.zeros(self.n), np.zeros(self.n), _INT(0)
        with _PARDISO_LOCK:
            self._lib.pardiso_getdiag(self.pt.ctypes.data_as(ctypes.c_void_p),
                                      df.ctypes.data_as(_P_DBL), da.ctypes.data_as(_P_DBL),
                                      ctypes.byref(_INT(1)), ctypes.byref(err))
        if err.value != 0:
            raise RuntimeError(f"MKL pardiso_getdiag failed with error {err.value}")
        return df

    def release(self) -> None:
        if self.pt.any():
            try:
                self._run(-1, np.zeros(1) if self.data is None else self.data)
            finally:
                self.pt[:] = 0

    def retire_factor(self) -> None:
        """A factor made before can no longer solve; its memory stays until the next
        factorisation or the release (PARDISO's phase 0 would free it: dropped while a
        crash was chased whose cause was the thread count, not brought back)."""
        self.data = None

    def __del__(self):
        try:
            self.release()
        except Exception:  # noqa: BLE001 - at interpreter exit MKL may be gone
            pass
