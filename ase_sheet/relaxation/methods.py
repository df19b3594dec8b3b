"""The relaxation methods: one table of each method's optimiser, options and defaults.

Lattice units: forces in k a, lengths in a.

* ``"newton"`` (default): :class:`~ase_sheet.newton.SheetNewton`, trust-region Newton
  on the exact Hessian.  Far from the minimum a Newton step at side 60 costs a sparse
  factorisation (~0.5 s) while an L-BFGS step costs ~5 ms, so relax() runs an L-BFGS
  prelude first unless told not to.
* ``"cg"``: ``ase.optimize.sciopt.SciPyFminCG``, the paper's method.
* ``"lbfgs"``: ASE ``LBFGS`` with ``alpha=1`` (initial Hessian k, not ASE's 70 eV/A^2),
  ``maxstep=0.5`` a, memory 20.
* ``"fire"``: ASE ``FIRE`` with ``dt=0.2``, ``maxstep=0.5`` a.
* ``"recipes-cg"``: :class:`~ase_sheet.recipes_cg.RecipesCG`, the paper's Numerical
  Recipes conjugate gradients (Fletcher-Reeves, Brent line search).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ase import Atoms
from ase.optimize.optimize import Optimizer

from ..newton import SheetNewton
from ..recipes_cg import RecipesCG


@dataclass(frozen=True)
class Method:
    """One relaxation method: how to build its optimiser and what it accepts.

    ``options``: the keyword options it takes through relax(), with their defaults;
    ``steps``: the default iteration cap; ``stall_window``: steps without energy or
    force progress after which a stage stops; ``traj_interval``: the default steps
    between frames.
    """

    name: str
    factory: Callable[..., Optimizer]
    options: dict[str, Any] = field(default_factory=dict)
    steps: int = 1_000_000
    stall_window: int = 2000
    traj_interval: int = 500


def _lbfgs(atoms, maxstep, net_tol):
    from ase.optimize import LBFGS

    return LBFGS(atoms, logfile=None, maxstep=maxstep, alpha=1.0, memory=20)


def _fire(atoms, dt, maxstep, net_tol):
    from ase.optimize import FIRE

    return FIRE(atoms, logfile=None, dt=dt, maxstep=maxstep)


def _cg(atoms, net_tol):
    from ase.optimize.sciopt import SciPyFminCG

    return SciPyFminCG(atoms, logfile=None, alpha=1.0)


def _newton(atoms, net_tol, **options):
    return SheetNewton(atoms, logfile=None, net_tol=net_tol, **options)


def _recipes_cg(atoms, net_tol, **options):
    return RecipesCG(atoms, logfile=None, **options)


METHODS: dict[str, Method] = {m.name: m for m in (
    # None leaves an option to the optimiser's own default (Newton's maxstep: 1 a)
    Method("newton", _newton, {"maxstep": None, "max_cg": 40, "refactor_on_poor_step": None,
                               "shift_bound": False}, steps=2000, stall_window=50,
           traj_interval=25),
    Method("lbfgs", _lbfgs, {"maxstep": 0.5}),
    Method("fire", _fire, {"dt": 0.2, "maxstep": 0.5}, stall_window=5000),
    Method("cg", _cg),
    Method("recipes-cg", _recipes_cg, {"ftol": None}),
)}


def method(name: str) -> Method:
    """The table's entry for ``name``, or ValueError listing the methods."""
    if name not in METHODS:
        raise ValueError(f"method must be one of {tuple(METHODS)}, got {name!r}")
    return METHODS[name]


def check_options(name: str, options: dict) -> None:
    """TypeError naming any option ``name``'s optimiser does not take."""
    allowed = method(name).options
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise TypeError(f"relax() got unknown option(s) {unknown} for method {name!r}; "
                        f"it passes on {sorted(allowed) or 'none'}")


def make_optimizer(name: str, atoms: Atoms, net_tol: float | None = None, **options) -> Optimizer:
    """An ASE optimiser for method ``name`` with the lattice-unit settings above, for
    users who drive ASE themselves (``make_optimizer("lbfgs", atoms).run(fmax=...)``);
    ``options`` as the table lists them, ``net_tol`` for Newton's net-force criterion."""
    m = method(name)
    check_options(name, options)
    given = {k: v for k, v in {**m.options, **options}.items() if v is not None}
    return m.factory(atoms, net_tol=net_tol, **given)
