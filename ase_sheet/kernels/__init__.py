"""Numba kernels: plain arrays in, plain arrays out, no ASE.

Every kernel is compiled with ``cache=True`` (where a cache folder can be written) and
allocates only scratch space outside its loop.  Force kernels *add* into a caller-owned
``forces`` (N, 3) array; Hessian kernels *add* 3x3 blocks into a CSR ``data`` array
through a precomputed ``slots`` map (see :mod:`ase_sheet.bonded.pattern`).

Their compiled code is cached outside the package (:mod:`.cache`): a cache inside an
installed package's folder outlives ``pip uninstall`` and turns the folder into an
empty namespace package that shadows a later install.
"""

import sys

from .cache import cache_problem, install_locator

install_locator()
_NO_CACHE = cache_problem()
if _NO_CACHE:  # never numba's fallback into the package's own __pycache__
    sys.stderr.write(f"ase_sheet: the kernels compile without a cache: {_NO_CACHE}\n")

# Compile options shared by every kernel.  ``error_model="numpy"`` drops the
# per-division ZeroDivisionError checks; the fastmath subset lets LLVM reassociate
# sums and fuse multiply-adds (about 1.5x at side 60) but keeps IEEE NaN/inf
# semantics, so a degenerate state still shows up as a non-finite energy.
JIT = {
    "cache": not _NO_CACHE,
    "error_model": "numpy",
    "fastmath": {"reassoc", "contract", "arcp", "nsz"},
}
