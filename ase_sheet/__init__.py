"""ase_sheet: thin elastic sheets as a Seung–Nelson triangular spring lattice in ASE.

Public names are imported lazily so that ``import ase_sheet`` (which ``ase.io`` and
``ase.db`` trigger through the ``ase.ioformats`` entry point) stays cheap: it loads
neither numba, SciPy nor ``ase.constraints``, and only arranges for
:class:`MirrorSymmetry` to be registered with ASE (see :mod:`ase_sheet._register`).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

from ._register import install as _install

_install()

#: The release (CHANGELOG.md); stored rows carry it as ``code_version``.
__version__ = "0.2.0"

_LAZY = {
    "MirrorSymmetry": ".constraints",
    "hexagonal_sheet": ".mesh.lattice",
    "sheet_from_triangles": ".mesh.lattice",
    "Topology": ".mesh.lattice",
    "SheetCalculator": ".calculator",
    "reference_shape": ".bonded.rest_angles",
    "dihedral_angles": ".bonded.rest_angles",
    "BondedTerm": ".bonded.base",
    "register_bonded": ".bonded.registry",
    "RepulsivePotential": ".terms",
    "ExternalTerm": ".terms",
    "register_term": ".terms",
    "PlaneWall": ".terms",
    "SphereIndenter": ".terms",
    "RingSupport": ".terms",
    "BodyForce": ".terms",
    "PairSpring": ".terms",
    "PointForce": ".terms",
    "ContactPenalty": ".terms",
    "RimTraction": ".terms",
    "LineSupport": ".terms",
    "DeadPressure": ".terms",
    "clamped_edge": ".supports",
    "material": ".material",
    "meshes": ".mesh.shapes",
    "relax": ".relaxation",
    "RelaxResult": ".relaxation",
    "SheetNewton": ".newton",
    "crescent": ".scenes",
    "Scene": ".scenes",
    "register_scene": ".scenes",
}

_MODULES = {"material", "meshes"}  # names that are modules, not attributes of one

__all__ = ["__version__", *_LAZY]

if TYPE_CHECKING:  # pragma: no cover  (static type checkers see the real names)
    from . import material  # noqa: F401
    from .bonded.base import BondedTerm  # noqa: F401
    from .bonded.registry import register_bonded  # noqa: F401
    from .bonded.rest_angles import dihedral_angles, reference_shape  # noqa: F401
    from .calculator import SheetCalculator  # noqa: F401
    from .constraints import MirrorSymmetry  # noqa: F401
    from .mesh import shapes as meshes  # noqa: F401
    from .mesh.lattice import Topology, hexagonal_sheet, sheet_from_triangles  # noqa: F401
    from .newton import SheetNewton  # noqa: F401
    from .relaxation import RelaxResult, relax  # noqa: F401
    from .scenes import Scene, crescent, register_scene  # noqa: F401
    from .supports import clamped_edge  # noqa: F401
    from .terms import (  # noqa: F401
        BodyForce,
        ContactPenalty,
        DeadPressure,
        ExternalTerm,
        LineSupport,
        PairSpring,
        PlaneWall,
        PointForce,
        RepulsivePotential,
        RimTraction,
        RingSupport,
        SphereIndenter,
        register_term,
    )


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'ase_sheet' has no attribute {name!r}")
    module = import_module(mod, __name__)
    value = module if name in _MODULES else getattr(module, name)
    globals()[name] = value
    return value
