"""Memory budget: refuse a sheet that cannot fit before building or relaxing it.

A mesh builder or a command knows its node count from its parameters in microseconds;
building or relaxing a sheet too large for the machine would instead grow until the
kernel kills it (``meshes.disc(1e5)``: 23 GB).  The estimates below are peaks measured
on this package's own runs (``docs/guide/memory.md``), taken low where sheets differ, so
that only a sheet that cannot fit is refused; the limit is the memory the kernel says
is available now (``MemAvailable``), or ``ASE_SHEET_MEMORY_GIB`` where set (a share of
a shared machine, or a test).
"""

from __future__ import annotations

import math
import os

from .faults import SettingError

#: Peak bytes per node of building a hexagonal lattice sheet (nodes, triangles, bonds,
#: hinges and the Atoms), with a margin over the measured 1.3 kB.
BUILD_BYTES_PER_NODE = 2000

#: A Newton relaxation's peak (bytes) at :data:`NEWTON_NODES` nodes, the whole process
#: (the mirror-symmetric crescent at side 120, half of its nodes' coordinates
#: eliminated; a sheet without symmetry needs up to twice as much), and the exponent of
#: its growth with the node count (the factorisation's fill).
NEWTON_PEAK = 1.52 * 2**30
NEWTON_NODES = 43_561
NEWTON_EXPONENT = 1.15

#: The same with MKL PARDISO's factorisation: the million-node crescent (side 592, its
#: level 0), growing as N^1 (its uniform levels at 263,737 and 1,053,169 nodes: N^0.97).
PARDISO_PEAK = 18.61 * 2**30
PARDISO_NODES = 1_053_169
PARDISO_EXPONENT = 1.0

#: The same for each factorisation backend (``ase_sheet.factorization``): SuperLU's
#: above; MKL PARDISO's from the million-node run's levels (docs/guide/memory.md).
NEWTON_PEAKS = {
    "superlu": (NEWTON_PEAK, NEWTON_NODES, NEWTON_EXPONENT),
    "pardiso": (PARDISO_PEAK, PARDISO_NODES, PARDISO_EXPONENT),
}

#: Peak bytes per node of a first-order relaxation (L-BFGS, FIRE, CG: O(N) vectors,
#: no Hessian), the whole process at side 120 (about 6 kB), taken low.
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
    """Estimated peak bytes of relaxing a sheet of ``nodes`` nodes with ``method``
    (Newton's factorisation by ``backend``: "superlu" or "pardiso")."""
    if method == "newton":
        peak, n0, p = NEWTON_PEAKS[backend]
        return peak * (nodes / n0) ** p
    return FIRST_ORDER_BYTES_PER_NODE * nodes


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


def require_relaxation(nodes: float, method: str, what: str, backend: str = "superlu") -> None:
    """Refuse to relax ``what`` (e.g. "the crescent's sheet"), a sheet of ``nodes``
    nodes, with ``method`` (Newton's factorisation by ``backend``) when it cannot fit."""
    hint = ""
    if method == "newton":
        hint = (f"a first-order method (cg, lbfgs, fire) needs about "
                f"{_gib(relaxation_bytes(nodes, 'cg'))}")
    require(relaxation_bytes(nodes, method, backend),
            f"relaxing {what} ({nodes:.3g} nodes) with {method}", hint)
