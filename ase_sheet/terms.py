"""External terms acting on sheet nodes: the contract, the registry, and the terms.

A term is an :class:`ExternalTerm` subclass: its abstract methods ``energy_forces``,
``hessian_blocks`` and ``todict`` are all a user writes (with the term's own numba
kernels or plain NumPy); the calculator sums terms and computes each one's net force,
so a plane, a ring or an indenter is one more class here, or in the user's own module,
and no change to :mod:`ase_sheet.calculator`.  Terms are stored as ``todict()`` in
``.traj`` files and db rows and rebuilt by :func:`term_from_dict`, which imports the
class's module: a term defined in an importable module comes back in a fresh process
with no registration call.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from .kernels.potentials import repulsive_energy_forces, repulsive_hessian_blocks

_REGISTRY: dict[tuple[str, str], type] = {}


def register_term(cls: type) -> type:
    """Class decorator: make ``cls`` rebuildable from its ``todict()`` even where its
    module cannot be imported by name (importable modules need no registration)."""
    _REGISTRY[(cls.__module__, cls.__name__)] = cls
    return cls


def term_from_dict(d: dict[str, Any]) -> ExternalTerm:
    """The term a ``todict()`` describes: ``{"name", "module", "kwargs"}`` (a
    description without "module", as stored before it existed, is looked up by name)."""
    if isinstance(d, ExternalTerm):
        return d
    if not isinstance(d, dict) or "name" not in d or "kwargs" not in d:
        raise ValueError(f"not an ase_sheet term description: {d!r}")
    name, module = d["name"], d.get("module")
    cls = _REGISTRY.get((module, name)) if module else next(
        (c for (_, n), c in _REGISTRY.items() if n == name), None)
    if cls is None and module:
        try:
            cls = getattr(importlib.import_module(module), name, None)
        except ImportError as exc:
            raise ValueError(f"term {name!r}: cannot import its module {module!r} ({exc}); "
                             "make it importable (PYTHONPATH) to rebuild the term") from exc
        if cls is None and module == "__main__":
            raise ValueError(f"term {name!r} was defined in a script (__main__): put the "
                             "class in an importable module to read it back elsewhere")
    if cls is None or not (isinstance(cls, type) and issubclass(cls, ExternalTerm)):
        raise ValueError(f"not an ase_sheet term description: {d!r}")
    return cls(**d["kwargs"])


class ExternalTerm(ABC):
    """An external field on the sheet's nodes (energy units; lengths in a).

    Write the three abstract methods.  ``energy_forces`` gets coordinates as rows,
    ``pos_t`` (3, N) (x, y, z), adds -dU/dr into rows ``forces_t`` (3, N) (contiguous
    rows vectorise) and, if ``node_energies`` is given, each node's energy into it (N,);
    it returns U.  ``hessian_blocks`` adds d2U/dr_i dr_i into ``blocks`` (N, 3, 3).
    ``todict`` returns ``self.term_dict(**kwargs)``: the keyword arguments that rebuild
    the term.  The calculator computes the term's net force on the sheet
    (``calc.get_term_forces()``); a term whose kernel already sums it may set
    ``provides_net_force = True`` and keep it in ``self.net_force`` (3,).
    """

    provides_net_force: bool = False

    @abstractmethod
    def energy_forces(
        self, pos_t: np.ndarray, forces_t: np.ndarray, node_energies: np.ndarray | None
    ) -> float:
        """Return U; add forces into ``forces_t`` (3, N), node energies into (N,)."""

    @abstractmethod
    def hessian_blocks(self, positions: np.ndarray, blocks: np.ndarray) -> None:
        """Add d2U/dr_i dr_i into ``blocks`` (N, 3, 3); ``positions`` (N, 3)."""

    @abstractmethod
    def todict(self) -> dict[str, Any]:
        """``self.term_dict(**kwargs)`` with the arguments that rebuild this term."""

    def term_dict(self, **kwargs) -> dict[str, Any]:
        """The stored form: class name, its module and JSON-ready ``kwargs``."""
        cls = type(self)
        return {"name": cls.__name__, "module": cls.__module__, "kwargs": kwargs}


@register_term
class RepulsivePotential(ExternalTerm):
    """U = amplitude * sum_i 1 / (|r_i - center|^8 + xi^8) over all nodes (paper Sec. III).

    ``center`` (3,) in lattice units; ``amplitude`` in energy * length^8 (k a^10 in
    lattice units); ``xi`` > 0 the range (length).  Its kernel sums the net force
    itself (``provides_net_force``).
    """

    provides_net_force = True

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
        return self.term_dict(center=self.center.tolist(), amplitude=self.amplitude, xi=self.xi)

    def __repr__(self) -> str:
        c = ", ".join(f"{x:g}" for x in self.center)
        return f"RepulsivePotential(center=({c}), amplitude={self.amplitude:g}, xi={self.xi:g})"


_EMPTY = np.zeros(0)
