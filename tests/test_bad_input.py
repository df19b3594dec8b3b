"""Bad input gets a clear error at once, never a silent wrong answer: non-finite
forces from a term, fmax that cannot be met honestly, spacings, terms that do not fit
their sheet or cannot be stored."""

import numpy as np
import pytest

from ase_sheet import (
    ExternalTerm,
    PairSpring,
    RepulsivePotential,
    SheetCalculator,
    hexagonal_sheet,
    meshes,
    relax,
)
from ase_sheet.terms import TermError


class _Bad(ExternalTerm):
    """Adds ``value`` to one node's force with a finite energy (a term's bug)."""

    def __init__(self, value: float):
        self.value = value

    def energy_forces(self, pos_t, forces_t, node_energies):
        forces_t[2, 3] += self.value
        return 0.0

    def hessian_blocks(self, positions, blocks):
        blocks[3, 2, 2] += self.value

    def todict(self):
        return self.term_dict(value=self.value)


def _sheet(*terms):
    atoms = hexagonal_sheet(3)
    atoms.positions[:, 2] = 0.05 * np.cos(atoms.positions[:, 0])
    atoms.calc = SheetCalculator(thickness=0.1, potentials=[RepulsivePotential(
        (0, 0, 3), 1e-3), *terms])
    return atoms


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_forces_of_a_term_raise_naming_it(value):
    atoms = _sheet(_Bad(value))
    with pytest.raises(TermError, match=r"term 1 \(_Bad\) returned non-finite forces"):
        atoms.get_forces()
    with pytest.raises(TermError, match=r"term 1 \(_Bad\)"):
        relax(atoms, log=None)  # at once: never a degenerate step or a status
    hess = _sheet(_BadHessian(value))
    assert np.isfinite(hess.get_forces()).all()
    with pytest.raises(TermError, match=r"term 1 \(_BadHessian\) returned a non-finite Hess"):
        hess.calc.get_hessian(hess)


class _BadHessian(_Bad):
    """Finite forces, and ``value`` in one Hessian block."""

    def energy_forces(self, pos_t, forces_t, node_energies):
        return 0.0


def test_a_finite_term_is_the_control():
    atoms = _sheet(_Bad(1e-3), _BadHessian(1e-3))
    assert np.isfinite(atoms.get_forces()).all()
    assert np.isfinite(atoms.calc.get_hessian(atoms).data).all()


@pytest.mark.parametrize("fmax", [np.inf, np.nan, 0.0, -1.0, "1e-9", True])
def test_fmax_must_be_a_finite_positive_number(fmax):
    with pytest.raises(ValueError, match="fmax must be a finite number > 0"):
        relax(_sheet(), fmax=fmax, log=None)


def test_an_infinite_net_tolerance_still_leaves_the_net_force_out():
    assert relax(_sheet(), fmax=1e-8, net_tol=np.inf, log=None).fmax <= 1e-8


@pytest.mark.parametrize("spacing", [0, -1, np.nan, "1"])
def test_a_bad_spacing_is_named(spacing):
    for build in (lambda: meshes.disc(5, spacing=spacing),
                  lambda: meshes.annulus(2, 5, spacing=spacing),
                  lambda: meshes.rectangle(4, 4, spacing=spacing)):
        with pytest.raises(ValueError, match="spacing must be a positive length"):
            build()


def test_terms_are_checked_against_their_sheet_when_it_is_met():
    atoms = hexagonal_sheet(2)  # 19 nodes
    atoms.calc = SheetCalculator(thickness=0.1, potentials=[PairSpring([[0, 40]], 1.0)])
    with pytest.raises(ValueError, match="PairSpring joins node 40, beyond this sheet's 19"):
        atoms.get_potential_energy()
    atoms.calc = SheetCalculator(thickness=0.1, potentials=[PairSpring([[0, 18]], 1.0)])
    atoms.get_potential_energy()  # the control: a pair on the sheet
    with pytest.raises(ValueError, match="beyond this sheet"):  # set on a bound calculator
        atoms.calc.set(potentials=[PairSpring([[0, 19]], 1.0)])
    with pytest.raises(ValueError, match="amplitude must be a number, got '1'"):
        RepulsivePotential((0, 0, 1), amplitude="1")


class _Malformed(_Bad):
    def __init__(self, form):
        super().__init__(0.0)
        self.form = form

    def todict(self):
        return self.form


@pytest.mark.parametrize("form, why", [
    ({"name": "_Malformed", "kwargs": {}}, "keys name, module"),
    ({"name": "Other", "module": __name__, "kwargs": {}}, "not its own class"),
    ({"name": "_Malformed", "module": __name__, "kwargs": []}, "kwargs must be a dict"),
    ({"name": "_Malformed", "module": __name__, "kwargs": {"f": object()}}, "JSON-ready"),
])
def test_a_malformed_todict_is_refused(form, why):
    with pytest.raises(ValueError, match=why):
        SheetCalculator(thickness=0.1, potentials=[_Malformed(form)])
