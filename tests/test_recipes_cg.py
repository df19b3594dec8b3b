"""Numerical Recipes' conjugate gradients (the paper's minimiser), on problems whose
answer is known."""

import numpy as np
import pytest
from ase.constraints import FixAtoms

from ase_sheet import RepulsivePotential, SheetCalculator
from ase_sheet.mesh.shapes import disc
from ase_sheet.recipes_cg import RecipesCG, brent, mnbrak
from ase_sheet.relaxation import relax


def test_bracket_and_brent_find_a_parabola_minimum():
    calls = []

    def f(x):
        calls.append(x)
        return (x - 2.7) ** 2 + 1.0

    ax, bx, cx, fa, fb, fc = mnbrak(f, 0.0, 1.0)
    assert min(ax, cx) < 2.7 < max(ax, cx) and fb <= min(fa, fc)
    x, fx = brent(f, ax, bx, cx, fb, tol=1e-8)
    assert x == pytest.approx(2.7, abs=1e-7) and fx == pytest.approx(1.0, abs=1e-14)
    assert len(calls) < 30


def sheet():
    atoms = disc(6.0)
    r = np.linalg.norm(atoms.positions[:, :2], axis=1)
    atoms.set_constraint(FixAtoms(mask=r > 5.0))
    atoms.calc = SheetCalculator(thickness=0.5,
                                 potentials=[RepulsivePotential((0.2, 0, 1.5), 5.0)])
    return atoms


def test_the_ftol_stop_and_a_tight_run_reach_newtons_minimum():
    ref = sheet()
    e_ref = relax(ref, fmax=1e-10, prelude=None, log=None).energy
    loose, tight = sheet(), sheet()
    a = RecipesCG(loose, ftol=1e-4, logfile=None)
    assert a.run(fmax=0, steps=5000) and a.ftol_met
    b = RecipesCG(tight, ftol=1e-14, logfile=None)
    b.run(fmax=0, steps=5000)
    assert b.ftol_met
    assert tight.get_potential_energy() == pytest.approx(e_ref, rel=1e-9)
    # the loose stop is where the criterion first fell below 1e-4, well above the minimum
    crit = [h["criterion"] for h in a.history]
    assert crit[-1] <= 1e-4 and all(c > 1e-4 for c in crit[:-1])
    assert loose.get_potential_energy() > e_ref * (1 + 1e-6)
    # one long run tells where every ftol would stop: the tight run passes the loose
    # run's stopping point at the same iteration with the same energy (same path)
    first = next(i for i, h in enumerate(b.history) if h["criterion"] <= 1e-4)
    assert first == len(a.history) - 1
    assert b.history[first]["energy"] == a.history[-1]["energy"]
    with pytest.raises(ValueError, match="ftol"):
        RecipesCG(sheet(), ftol=0.0)
