"""External terms acting on sheet nodes: the contract, the registry, and the terms.

A term is an :class:`ExternalTerm` subclass: its abstract methods ``energy_forces``,
``hessian_blocks`` and ``todict`` are all a user writes (with the term's own numba
kernels or plain NumPy); the calculator sums terms and computes each one's net force,
so a plane, a ring or an indenter is one more class here, or in the user's own module,
and no change to :mod:`ase_sheet.calculator`.  Terms are stored as ``todict()`` in
``.traj`` files and db rows and rebuilt by :func:`term_from_dict`: a term comes back
in a fresh process once its module is imported there or trusted
(:mod:`ase_sheet.trust`; a file alone never makes a module run).
"""

from __future__ import annotations

from ..faults import TermError
from .base import (
    PACKED,
    PACKED_PER_NODE,
    ExternalTerm,
    check_packed,
    check_terms,
    checked_couplings,
    coupling_matrix,
    external_energy_forces,
    node_block_triplets,
    pack_array,
    register_term,
    stored_form,
    term_from_dict,
    unpack_array,
)
from .contact import ContactPenalty, LineSupport, PlaneWall, RingSupport, SphereIndenter
from .loads import BodyForce, DeadPressure, PairSpring, PointForce
from .repulsive import RepulsivePotential
from .traction import RimTraction

# Stored forms name this package, not the file a class lives in: a record stays
# readable however the package is laid out.  Registered: a description without
# "module" (as written before it existed) is found by name.
for _cls in (RepulsivePotential, PlaneWall, SphereIndenter, RingSupport, BodyForce, PairSpring,
             PointForce, LineSupport, DeadPressure, RimTraction):
    _cls.__module__ = __name__
    register_term(_cls)

__all__ = [
    "PACKED", "PACKED_PER_NODE", "BodyForce", "ContactPenalty", "DeadPressure",
    "ExternalTerm", "LineSupport",
    "PairSpring",
    "PlaneWall", "PointForce",
    "RepulsivePotential", "RimTraction",
    "RingSupport", "SphereIndenter", "TermError", "check_packed", "check_terms",
    "checked_couplings", "coupling_matrix",
    "external_energy_forces", "node_block_triplets", "pack_array", "register_term",
    "stored_form", "term_from_dict", "unpack_array",
]
