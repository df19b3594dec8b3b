"""A study never silently ignores a swept parameter.  A user's scene that sets a
boundary displacement in ``build()`` (the guide's pattern: here a ribbon whose far end
is twisted) used to get every point of a sweep stored as the first point's state, all
"converged, minimum": the runner called ``apply()``, which keeps the positions.  Now a
parameter not declared ``in_place`` builds the sheet anew and carries the free
coordinates over; one declared but not moved by ``apply()`` is refused."""

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pytest
from ase.constraints import FixAtoms

from ase_sheet import meshes
from ase_sheet.scenes import Scene, parameter, register_scene
from ase_sheet.scenes.continuation import continued
from ase_sheet.studies.chain import run_series
from ase_sheet.studies.series import Series
from ase_sheet.studies.store import StudyStore


def twisted(p: np.ndarray, angle: float, length: float) -> np.ndarray:
    """Positions turned about the x axis by ``angle`` x / length."""
    t = angle * (p[:, 0] / length + 0.5)
    q = p.copy()
    q[:, 1] = np.cos(t) * p[:, 1] - np.sin(t) * p[:, 2]
    q[:, 2] = np.sin(t) * p[:, 1] + np.cos(t) * p[:, 2]
    return q


@register_scene
@dataclass(frozen=True)
class Ribbon(Scene):
    """A strip clamped at both ends, the far end turned by ``twist`` (set in build)."""

    name = "test_ribbon"
    twist: float = parameter(0.0, "the far end's turn (rad)", minimum=-1.0)
    thickness: float = parameter(0.5, "h (a)", minimum=0.0)
    length = 10.0

    @cached_property
    def mesh(self):
        return meshes.rectangle(self.length, 3.0)

    def terms(self):
        return []

    def build(self, start=None):
        atoms = self.mesh.copy()
        x = atoms.positions[:, 0]
        ends = np.flatnonzero(np.abs(x) > self.length / 2 - 1.2)
        atoms.positions = twisted(atoms.positions, self.twist, self.length)
        atoms.set_constraint(FixAtoms(ends))
        self.apply(atoms)
        return atoms


@register_scene
@dataclass(frozen=True)
class WrongRibbon(Ribbon):
    """The same, but claiming apply() moves it to a new twist (it does not)."""

    name = "test_wrong_ribbon"
    in_place = frozenset({"twist", "thickness"})


def test_a_twisted_ribbon_sweep_stores_the_twist_of_every_point(tmp_path):
    twists = (0.0, 0.3, 0.6)
    series = Series("twist", [{"twist": t} for t in twists], scene="test_ribbon")
    store = StudyStore(str(tmp_path / "s.db"))
    run_series(series, store, log=None)
    rows = store.rows()
    assert [r.converged for r in rows] == [True] * 3
    far = np.flatnonzero(rows[0].positions[:, 0] > Ribbon.length / 2 - 1.2)
    flat = Ribbon().mesh.positions
    for r, t in zip(rows, twists, strict=True):  # the far end as build() puts it
        assert np.abs(r.positions[far] - twisted(flat, t, Ribbon.length)[far]).max() < 1e-12
    energies = [r.energy_total for r in rows]
    assert energies[0] < 1e-12 < energies[1] < energies[2]
    # a twist twice as large costs about four times the energy (a small-twist bend)
    assert energies[2] / energies[1] == pytest.approx(4.0, rel=0.1)


def test_a_parameter_declared_in_place_that_apply_ignores_is_refused():
    atoms = WrongRibbon().build()
    with pytest.raises(ValueError, match="apply\\(\\) does not move the state"):
        continued(WrongRibbon(twist=0.3), atoms)
    # the control: a parameter apply() does move (the thickness) continues in place
    moved = continued(WrongRibbon(thickness=0.4), atoms)
    assert moved.calc.parameters["thickness"] == 0.4
    assert np.array_equal(moved.positions, atoms.positions)


def test_the_free_coordinates_are_carried_onto_the_new_sheet():
    atoms = Ribbon().build()
    bump = atoms.positions.copy()
    free = np.ones(len(atoms), bool)
    free[atoms.constraints[0].index] = False
    bump[free, 2] += 0.1 * np.sin(math.pi * bump[free, 0] / Ribbon.length)
    new = continued(Ribbon(twist=0.3), atoms, bump)
    assert np.array_equal(new.positions[free], bump[free])
    ends = ~free
    assert np.abs(new.positions[ends]
                  - twisted(Ribbon().mesh.positions, 0.3, Ribbon.length)[ends]).max() < 1e-14
