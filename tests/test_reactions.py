"""Every support's reaction (ase_sheet.analysis.reactions) balances the loads."""

import numpy as np
import pytest
from ase.constraints import FixAtoms

from ase_sheet import RepulsivePotential, SheetCalculator, meshes, relax
from ase_sheet.analysis.reactions import reactions


def _pushed_disc():
    a = meshes.disc(8.0)
    a.set_constraint(FixAtoms(indices=meshes.boundary_nodes(a)))
    a.calc = SheetCalculator(J=1.0, potentials=[RepulsivePotential((0, 0, 1.2), 0.05)])
    a.positions[:, 2] -= 0.01 * (64 - np.sum(a.positions[:, :2] ** 2, 1)) / 64
    return a


def test_a_clamped_rim_holds_what_the_indenter_pushes():
    a = _pushed_disc()
    before = reactions(a)
    # control: away from equilibrium the balance is what the free nodes still feel
    assert np.abs(before["balance"] - a.get_forces().sum(axis=0)).max() < 1e-12
    assert np.abs(before["balance"]).max() > 1e-4
    assert relax(a, log=None, fmax=1e-10).converged
    r = reactions(a)
    push = r["terms"][0][1]
    assert push[2] < -1e-3  # the indenter pushes down ...
    assert r["held_total"] == pytest.approx(-push, abs=1e-10)  # ... the rim holds it up
    assert np.abs(r["balance"]).max() < 1e-9
    name, total, per_node = r["constraints"][0]
    assert name == "FixAtoms" and np.allclose(total, r["held_total"], atol=1e-12)
    free = np.setdiff1d(np.arange(len(a)), meshes.boundary_nodes(a))
    assert np.abs(per_node[free]).max() == 0.0  # only held nodes react


def test_the_mirror_pin_reaction_is_the_constraints_own(small_relaxed):
    atoms, _ = small_relaxed
    r = reactions(atoms)
    name, total, _ = r["constraints"][0]
    assert name == "MirrorSymmetry"
    assert total[0] == pytest.approx(atoms.constraints[0].pin_reaction, rel=1e-12)
    assert np.abs(r["balance"]).max() < 1e-9


def test_a_state_read_by_plain_ase_is_refused_not_balanced_against_nothing(tmp_path):
    """Read by plain ASE the terms are unknown: the balance came out equal to the load,
    as if the state were far from equilibrium, without a word."""
    from ase.io import read, write

    a = _pushed_disc()
    relax(a, log=None, fmax=1e-10)
    write(tmp_path / "d.traj", a)
    plain = read(tmp_path / "d.traj")
    with pytest.raises(ValueError, match="reactions need the external terms' forces, and "
                                         "these atoms have a SinglePointCalculator"):
        reactions(plain)
    from ase_sheet.analysis.state import load_state

    assert np.abs(reactions(load_state(tmp_path / "d.traj"))["balance"]).max() < 1e-9
