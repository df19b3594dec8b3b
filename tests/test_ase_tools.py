"""ASE's own tools on a sheet, as docs/guide/relax_and_measure.md says: a db row back to
a live sheet, and ASE's preconditioned optimiser with a preconditioner for the lattice."""

import numpy as np
import pytest
from ase.constraints import FixAtoms

from ase_sheet import SheetCalculator, crescent, meshes
from ase_sheet.analysis.state import StateError, load_state
from ase_sheet.constraints import MirrorSymmetry
from ase_sheet.io import write_row


def test_a_db_row_comes_back_as_a_live_sheet(tmp_path):
    from ase.db import connect

    atoms = crescent(side=12, separation=6.0, amplitude=0.003)
    e = atoms.get_potential_energy()
    db = connect(tmp_path / "x.db")
    back = load_state(db.get(id=write_row(db, atoms)))
    assert isinstance(back.calc, SheetCalculator) and isinstance(back.constraints[0],
                                                                 MirrorSymmetry)
    assert back.get_potential_energy() == pytest.approx(e, rel=1e-14)
    with pytest.raises(StateError, match="no sheet topology"):  # a plain ASE row
        load_state(db.get(id=db.write(atoms)))


def _wavy_disc():
    a = meshes.disc(8.0)
    a.set_constraint(FixAtoms(indices=meshes.boundary_nodes(a)))
    a.positions[:, 2] = 0.1 * np.cos(a.positions[:, 0] / 3)
    a.calc = SheetCalculator(J=1.0, pressure=1e-3)
    return a


def test_ase_preconditioned_lbfgs_needs_the_lattice_spacing():
    """ASE's default preconditioner looks for neighbours through the cell, which a sheet
    does not have (zero cell): it gives up.  Exp(r_NN=spacing) converges."""
    from ase.optimize.precon import Exp, PreconLBFGS

    with pytest.raises(RuntimeError, match="r_cut"):
        PreconLBFGS(_wavy_disc(), logfile=None).run(fmax=1e-6, steps=5)
    a = _wavy_disc()
    opt = PreconLBFGS(a, precon=Exp(r_NN=1.0), logfile=None)
    assert opt.run(fmax=1e-6, steps=200) and np.abs(a.get_forces()).max() <= 1e-6
