"""A state carried to new scene parameters: the step a continuation (a study's series,
a held quantity) takes before it relaxes.

:meth:`Scene.apply` changes what it declares in :attr:`Scene.in_place` and keeps the
positions; a parameter it does not declare may set positions in :meth:`Scene.build`
(a boundary moved by a twist or a pull), so the sheet is built anew at the new
parameters and the previous state's free coordinates are carried onto it.  Either
way the constrained coordinates must be the ones :meth:`Scene.build` makes: a scene
that declares a parameter in place but whose ``apply`` leaves the boundary where it
was is refused, not relaxed into the last point's state.
"""

from __future__ import annotations

import numpy as np
from ase import Atoms

from ..linalg import constrained_part
from .base import Scene, scene_of

#: Largest constrained displacement (a, relative to the sheet's size) that counts as
#: the build's own: round-off of a predictor's extrapolation, not a missed parameter.
REACHED = 1e-9


def changed_parameters(old: Scene, new: Scene) -> set[str]:
    """The parameters whose values differ between two scenes of one kind."""
    a, b = old.todict(), new.todict()
    return {k for k in set(a) | set(b) if a.get(k) != b.get(k)}


def continued(scene: Scene, previous: Atoms, positions: np.ndarray | None = None) -> Atoms:
    """A new Atoms of ``scene`` continued from ``previous`` (a state of the same scene
    at other parameters) with ``positions`` (N, 3) (default: ``previous``'s), ready to
    relax.  ValueError when the parameters do not reach the state (see the module)."""
    old = scene_of(previous)
    if type(old) is not type(scene):
        raise ValueError(f"a {old.name} state cannot be continued as a {scene.name}")
    pos = previous.positions if positions is None else np.asarray(positions, dtype=float)
    changed = changed_parameters(old, scene)
    fresh = scene.build()
    if len(fresh) != len(previous):
        raise ValueError(f"{scene.name}: {', '.join(sorted(changed))} changes the sheet "
                         f"({len(previous)} -> {len(fresh)} nodes): start it cold")
    scale = max(1.0, float(np.abs(fresh.positions).max()))
    if changed <= type(scene).in_place:
        atoms = previous.copy()
        atoms.info = {k: v for k, v in previous.info.items() if k != "relaxation"}
        atoms.positions = pos
        scene.apply(atoms)
        off = np.abs(constrained_part(fresh, atoms.positions - fresh.positions)).max()
        if off > REACHED * scale:
            raise ValueError(
                f"{scene.name}: after apply() to {', '.join(sorted(changed))} the "
                f"constrained nodes are {off:.3g} a from where build() puts them: apply() "
                "does not move the state to these parameters; leave them out of in_place "
                "(the state is then built anew) or move them in apply()")
        return atoms
    fresh.set_positions(pos - constrained_part(fresh, pos - fresh.positions),
                        apply_constraint=False)
    fresh.info = {**{k: v for k, v in previous.info.items() if k != "relaxation"},
                  **fresh.info}
    return fresh
