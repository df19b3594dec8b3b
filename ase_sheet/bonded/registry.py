"""The bonded terms a calculator uses, in order, and binding them to a sheet.

Built-in terms are listed in ``BONDED_TERMS``; a term of one's own is added with
:func:`register_bonded` (its parameters then become the calculator's).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..mesh.lattice import Topology
from .base import BondedTerm, Bonding
from .closure import ClosureMembrane
from .pressure import Pressure
from .rest_angles import RestAngles
from .springs_hinges import SpringsAndHinges

#: Evaluated in this order; a term's ``prepare`` sees the constants as earlier terms
#: left them (the closure rescales k and J before rest angles split J).
BONDED_TERMS: list[type[BondedTerm]] = [SpringsAndHinges, ClosureMembrane, RestAngles, Pressure]


def register_bonded(cls: type[BondedTerm]) -> type[BondedTerm]:
    """Class decorator: evaluate ``cls`` after the built-in terms on every sheet."""
    if not (isinstance(cls, type) and issubclass(cls, BondedTerm)):
        raise TypeError(f"{cls!r} is not a BondedTerm subclass")
    if cls not in BONDED_TERMS:
        taken = set(bonded_parameters()) & set(cls.parameters)
        if taken:
            raise ValueError(f"{cls.__name__}: parameter(s) {sorted(taken)} belong to "
                             "another bonded term")
        BONDED_TERMS.append(cls)
    return cls


def bonded_parameters() -> dict[str, Any]:
    """Every registered term's calculator parameters with their defaults."""
    out: dict[str, Any] = {}
    for cls in BONDED_TERMS:
        out.update(cls.parameters)
    return out


def validate_bonded(parameters: Mapping[str, Any]) -> None:
    """Each registered term's checks of its own parameters (ValueError)."""
    for cls in BONDED_TERMS:
        cls.validate(parameters)


def bind_terms(topology: Topology, parameters: Mapping[str, Any], k: np.ndarray,
               J: np.ndarray, rest_lengths: np.ndarray) -> tuple[Bonding, list[BondedTerm]]:
    """The terms that act on ``topology`` with ``parameters``; k (1,) or (B,) and J (1,)
    or (H,) as given to the calculator, rest lengths (B,)."""
    bonding = Bonding(topology=topology, parameters=parameters, k=k, J=J, J_flat=J,
                      rest_lengths=rest_lengths, lattice_k=k)
    for cls in BONDED_TERMS:
        cls.prepare(bonding)
    terms = [t for cls in BONDED_TERMS if (t := cls.build(bonding)) is not None]
    return bonding, terms


def energy_names(terms: list[BondedTerm]) -> tuple[str, ...]:
    """The split's names: stretching and bending always, then the terms' own."""
    names = ["stretching", "bending"]
    for t in terms:
        names += [n for n in t.energies if n not in names]
    return tuple(names)
