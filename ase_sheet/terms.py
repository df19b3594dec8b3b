"""External one-body terms acting on sheet nodes.

A term is a small object with ``energy_forces`` and ``hessian_blocks`` methods that
call its own numba kernels; the calculator only sums terms, so a plane, a ring or an
indenter is one more class here and no change to :mod:`ase_sheet.calculator`.
Terms serialise with ``todict()`` and are rebuilt by :func:`term_from_dict`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .kernels.potentials import repulsive_energy_forces, repulsive_hessian_blocks

_REGISTRY: dict[str, type] = {}


def register_term(cls: type) -> type:
    """Class decorator: make ``cls`` rebuildable from its ``todict()``."""
    _REGISTRY[cls.__name__] = cls
    return cls


def term_from_dict(d: dict[str, Any]) -> ExternalTerm:
    if isinstance(d, ExternalTerm):
        return d
    try:
        cls = _REGISTRY[d["name"]]
    except (KeyError, TypeError):
        raise ValueError(f"not an ase_sheet term description: {d!r}") from None
    return cls(**d["kwargs"])


class ExternalTerm:
    """Base class of one-body external fields (energy per node, 3x3 Hessian per node)."""

    def energy_forces(
        self, pos_t: np.ndarray, forces_t: np.ndarray, node_energies: np.ndarray | None
    ) -> float:
        """Return the energy; add forces into ``forces_t`` and, if given, per-node
        energies into ``node_energies`` (N,).

        One-body fields get coordinates as rows, ``pos_t`` (3, N) (x, y, z), and add
        into rows ``forces_t`` (3, N): contiguous rows vectorise.
        """
        raise NotImplementedError

    def hessian_blocks(self, positions: np.ndarray, blocks: np.ndarray) -> None:
        """Add d2U/dr_i dr_i into ``blocks`` (N, 3, 3)."""
        raise NotImplementedError

    def todict(self) -> dict[str, Any]:
        raise NotImplementedError


@register_term
class RepulsivePotential(ExternalTerm):
    """U = amplitude * sum_i 1 / (|r_i - center|^8 + xi^8) over all nodes (paper Sec. III).

    ``center`` (3,) in lattice units; ``amplitude`` in energy * length^8 (k a^10 in
    lattice units); ``xi`` > 0 the range (length).  After ``energy_forces``,
    ``net_force`` (3,) holds the total force this potential exerts on the sheet.
    """

    def __init__(self, center, amplitude: float, xi: float = 1.0):
        c = np.array(center, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"center must be 3 finite numbers, got {center!r}")
        if not (np.isfinite(amplitude) and amplitude >= 0):
            # A < 0 is an attractive well (nodes fall into it and pile up): not this term
            raise ValueError(f"amplitude must be finite and >= 0, got {amplitude!r}")
        if not (np.isfinite(xi) and xi > 0):
            raise ValueError(f"xi must be > 0, got {xi!r}")
        c.flags.writeable = False
        self._center = c
        self._amplitude = float(amplitude)
        self._xi = float(xi)
        self.net_force = np.zeros(3)

    # Read-only: a calculator caches results, so a term changes only through
    # ``calc.set(potentials=...)``, which invalidates them.
    center = property(lambda self: self._center, doc="(3,) centre, length units")
    amplitude = property(lambda self: self._amplitude, doc="A, energy * length^8")
    xi = property(lambda self: self._xi, doc="range xi, length units")

    def energy_forces(self, pos_t, forces_t, node_energies):
        want = node_energies is not None
        ne = node_energies if want else _EMPTY
        return repulsive_energy_forces(
            pos_t, self._center, self._amplitude, self._xi, forces_t, ne, want, self.net_force
        )

    def hessian_blocks(self, positions, blocks):
        repulsive_hessian_blocks(positions, self.center, self.amplitude, self.xi, blocks)

    def todict(self):
        return {
            "name": type(self).__name__,
            "kwargs": {"center": self.center.tolist(), "amplitude": self.amplitude, "xi": self.xi},
        }

    def __repr__(self) -> str:
        c = ", ".join(f"{x:g}" for x in self.center)
        return f"RepulsivePotential(center=({c}), amplitude={self.amplitude:g}, xi={self.xi:g})"


_EMPTY = np.zeros(0)
