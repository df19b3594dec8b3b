"""Memory budget: refuse a sheet that cannot fit before building or relaxing it.

A mesh builder or a command knows its node count from its parameters in microseconds;
building or relaxing a sheet too large for the machine would instead grow until the
kernel kills it (``meshes.disc(1e5)``: 23 GB).  The estimates below bound the peaks
measured on this package's own runs from above (the process included; the scene
commands and the paper study within 1.5 times their peaks: ``docs/guide/memory.md``);
the limit is the memory the kernel says is available now (``MemAvailable``), or
``ASE_SHEET_MEMORY_GIB`` where set (a share of a shared machine, or a test).
"""

from __future__ import annotations

import math
import os

from .faults import SettingError

#: Peak bytes per node of building a hexagonal lattice sheet (nodes, triangles, bonds,
#: hinges and the Atoms), with a margin over the measured 1.3 kB.
BUILD_BYTES_PER_NODE = 2000

#: The process itself (bytes): Python, NumPy, SciPy, ASE, numba compiling or loading the
#: kernels, MKL; every estimate below adds to it.  The ridge and d-cone commands (2,660
#: and 2,089 nodes) peak at 0.25 GiB with the kernels cached and 0.29-0.30 GiB compiling
#: them (docs/guide/memory_peaks.md, ``benchmarks/memory_peaks.py``).
PROCESS_BYTES = 0.31 * 2**30

#: What a Newton relaxation with SuperLU adds to the process at :data:`NEWTON_NODES`
#: nodes: the mirror-symmetric crescent at side 120 peaked at 1.52 GiB in all (a sheet
#: without symmetry needs up to twice as much); taken 10 % above that, since the paper
#: study's workers (its largest sheets have more nodes than its reference scene) peaked
#: above the estimate from it in one run (1.46 GiB against 1.43, compiling; 1.40 in the
#: run of docs/guide/memory_peaks.md); and the exponent of
#: its growth with the node count (the factorisation's fill).
NEWTON_PEAK = 1.1 * (1.52 * 2**30 - PROCESS_BYTES)
NEWTON_NODES = 43_561
NEWTON_EXPONENT = 1.15

#: What a Newton relaxation with MKL PARDISO adds per node (bytes): linear, as the
#: million-node crescent's uniform levels grew (N^0.97 between 263,737 and 1,053,169
#: nodes, 18.61 GiB at the last), taken from the default crescent's peak so that the
#: three scenes' peaks are bounded from above (docs/guide/memory.md).
PARDISO_BYTES_PER_NODE = 21_000
PARDISO_NODES = 1_053_169

#: The same for each factorisation backend (``ase_sheet.factorization``): (bytes at n0,
#: n0, exponent) above the process.
NEWTON_PEAKS = {
    "superlu": (NEWTON_PEAK, NEWTON_NODES, NEWTON_EXPONENT),
    "pardiso": (PARDISO_BYTES_PER_NODE * PARDISO_NODES, PARDISO_NODES, 1.0),
}

#: Bytes per node a first-order relaxation adds (L-BFGS, FIRE, CG: O(N) vectors, no
#: Hessian): 2.6 kB measured above the imports at side 120, with a margin.
FIRST_ORDER_BYTES_PER_NODE = 3000


class SheetTooLarge(MemoryError):
    """A sheet whose estimated memory exceeds the limit (the message gives both)."""


def available_bytes() -> int:
    """The memory limit in bytes: ``ASE_SHEET_MEMORY_GIB`` if set, else the kernel's
    MemAvailable (Linux), else the physical memory."""
    given = os.environ.get("ASE_SHEET_MEMORY_GIB")
    if given:
        try:
            value = float(given)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise SettingError(f"ASE_SHEET_MEMORY_GIB must be a positive number of GiB, "
                               f"got {given!r}")
        return int(value * 2**30)
    try:
        with open("/proc/meminfo") as fd:
            for line in fd:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 2**62  # unknown: no limit


def relaxation_bytes(nodes: float, method: str = "newton", backend: str = "superlu") -> float:
    """Estimated peak bytes of a process relaxing a sheet of ``nodes`` nodes with
    ``method`` (Newton's factorisation by ``backend``: "superlu" or "pardiso"), the
    process itself (:data:`PROCESS_BYTES`) included."""
    if method == "newton":
        peak, n0, p = NEWTON_PEAKS[backend]
        return PROCESS_BYTES + peak * (nodes / n0) ** p
    return PROCESS_BYTES + FIRST_ORDER_BYTES_PER_NODE * nodes


def command_bytes(nodes: float, method: str = "newton", backend: str = "superlu",
                  workers: int = 0) -> float:
    """Estimated peak bytes of a command relaxing a sheet of ``nodes`` nodes, or, with
    ``workers``, of a study whose workers (processes of their own) relax one each at
    once while the command's process waits (its own base)."""
    if workers:
        return PROCESS_BYTES + workers * relaxation_bytes(nodes, method, backend)
    return relaxation_bytes(nodes, method, backend)


def _gib(b: float) -> str:
    return f"{b / 2**30:.3g} GiB"


def require(needed: float, what: str, hint: str = "") -> None:
    """Raise :class:`SheetTooLarge` when ``needed`` bytes exceed the limit; ``what``
    names the sheet and its node count in the message, ``hint`` what would fit."""
    limit = available_bytes()
    if needed > limit:
        raise SheetTooLarge(f"{what} needs about {_gib(needed)}, more than the "
                            f"{_gib(limit)} available (ASE_SHEET_MEMORY_GIB sets the limit)"
                            + (f"; {hint}" if hint else ""))


def hexagon_nodes(side: int) -> int:
    """Nodes of a hexagonal sheet of ``side`` spacings."""
    return 3 * side * side + 3 * side + 1


def lattice_nodes(area: float, spacing: float) -> float:
    """Nodes of the triangular lattice on ``area`` (a^2) at ``spacing`` (a), boundary
    aside: one per sqrt(3)/2 spacing^2."""
    return 2.0 * area / (math.sqrt(3.0) * spacing * spacing)


def require_build(nodes: float, what: str) -> None:
    """Refuse to build a sheet of ``nodes`` nodes that cannot fit."""
    require(BUILD_BYTES_PER_NODE * nodes, f"{what}: a sheet of {nodes:.3g} nodes")


def require_relaxation(nodes: float, method: str, what: str, backend: str = "superlu",
                       workers: int = 0) -> None:
    """Refuse to relax ``what`` (e.g. "the crescent's sheet"), a sheet of ``nodes``
    nodes, with ``method`` (Newton's factorisation by ``backend``; ``workers`` study
    workers, one sheet each) when it cannot fit."""
    hint = ""
    if method == "newton":
        hint = (f"a first-order method (cg, lbfgs, fire) needs about "
                f"{_gib(command_bytes(nodes, 'cg', workers=workers))}")
    require(command_bytes(nodes, method, backend, workers),
            f"relaxing {what} ({nodes:.3g} nodes{' each' if workers else ''}) with {method}",
            hint)
