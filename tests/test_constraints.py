"""MirrorSymmetry: exactness under ASE optimisers, serialisation, errors, the pin."""

import json
import subprocess
import sys

import numpy as np
import pytest
from ase.optimize import FIRE, LBFGS
from ase.optimize.sciopt import SciPyFminCG

from ase_sheet import MirrorSymmetry, RepulsivePotential, SheetCalculator, hexagonal_sheet
from ase_sheet.io import read_row, write_row


def symmetric_loaded_sheet(side=5, pin=None):
    atoms = hexagonal_sheet(side)
    p = atoms.positions
    p[:, 2] = 0.2 * np.cos(p[:, 0] / 3.0) * np.cos(p[:, 1] / 4.0)  # mirror-symmetric start
    atoms.positions = p
    atoms.set_constraint(MirrorSymmetry.from_atoms(atoms, pin=pin))
    # asymmetric load: the potentials are not mirror images of each other
    pots = [RepulsivePotential((1.0, 1.5, 1.2), 2.0), RepulsivePotential((-2.0, -0.7, -1.0), 1.0)]
    atoms.calc = SheetCalculator(k=1.0, thickness=0.5, potentials=pots)
    return atoms


def mirror_error(atoms):
    return atoms.constraints[0].max_asymmetry(atoms.positions)


@pytest.mark.parametrize(
    "make",
    [
        lambda a: SciPyFminCG(a, logfile=None),
        lambda a: LBFGS(a, logfile=None, maxstep=0.1),
        lambda a: FIRE(a, logfile=None, dt=0.05, maxstep=0.1),
    ],
    ids=["SciPyFminCG", "LBFGS", "FIRE"],
)
def test_symmetry_is_exact_through_200_steps(make):
    atoms = symmetric_loaded_sheet()
    e0 = atoms.get_potential_energy()
    opt = make(atoms)
    worst = [0.0]
    opt.attach(lambda: worst.__setitem__(0, max(worst[0], mirror_error(atoms))))
    try:
        opt.run(fmax=1e-12, steps=200)
    except Exception as exc:  # SciPy CG may stop early on a converged line search
        if type(exc).__name__ != "Converged":
            raise
    assert worst[0] == 0.0
    assert mirror_error(atoms) == 0.0
    assert atoms.get_potential_energy() < e0 - 1e-3  # it really moved


def test_projected_forces_are_symmetric_and_consistent():
    atoms = symmetric_loaded_sheet(pin="center")
    c = atoms.constraints[0]
    raw = atoms.get_forces(apply_constraint=False)
    f = atoms.get_forces()
    m, s = c.pairs.T
    np.testing.assert_array_equal(f[s], f[m] * [1, -1, 1])
    assert np.all(f[c.plane, 1] == 0.0) and f[c.pin, 0] == 0.0
    np.testing.assert_allclose(f[m], 0.5 * (raw[m] + raw[s] * [1, -1, 1]))
    # the pin's reaction cancels the x force it removed
    assert c.pin_reaction == pytest.approx(-raw[c.pin, 0])
    # projected force = gradient along symmetric displacements
    d = np.random.default_rng(1).normal(size=raw.shape)
    d[s] = d[m] * [1, -1, 1]
    d[c.plane, 1] = 0
    d[c.pin, 0] = 0
    x0 = atoms.positions.copy()
    atoms.set_positions(x0 + 1e-6 * d, apply_constraint=False)
    ep = atoms.get_potential_energy()
    atoms.set_positions(x0 - 1e-6 * d, apply_constraint=False)
    em = atoms.get_potential_energy()
    assert -(ep - em) / 2e-6 == pytest.approx((f * d).sum(), rel=1e-6)


def test_pin_holds_x_and_removed_dof():
    atoms = symmetric_loaded_sheet(pin="center")
    c = atoms.constraints[0]
    x_pin = atoms.positions[c.pin, 0]
    LBFGS(atoms, logfile=None, maxstep=0.1).run(fmax=1e-4, steps=50)
    assert atoms.positions[c.pin, 0] == x_pin
    free = 3 * len(atoms) - c.get_removed_dof(atoms)
    # free coordinates: 3 per off-plane master, x and z on the plane, minus the pin
    assert free == 3 * len(c.pairs) + 2 * len(c.plane) - 1


def test_non_symmetric_lattice_is_rejected_with_node_names():
    atoms = hexagonal_sheet(3)
    atoms.positions[5, 0] += 0.1
    with pytest.raises(ValueError, match=r"not mirror symmetric.*\[5\]"):
        MirrorSymmetry.from_atoms(atoms)
    with pytest.raises(ValueError, match="mirror plane"):
        MirrorSymmetry.from_atoms(hexagonal_sheet(3), pin=0)


def test_copy_keeps_constraint_and_slicing_never_drops_it():
    atoms = symmetric_loaded_sheet(pin="center")
    c = atoms.constraints[0]
    dup = atoms.copy()
    assert isinstance(dup.constraints[0], MirrorSymmetry)
    np.testing.assert_array_equal(dup.constraints[0].pairs, c.pairs)
    assert isinstance(c.copy(), MirrorSymmetry) and c.copy().pin == c.pin
    perm = np.random.default_rng(3).permutation(len(atoms))
    shuffled = atoms[perm]
    sc = shuffled.constraints[0]
    assert sc.max_asymmetry(shuffled.positions) == 0.0
    np.testing.assert_array_equal(shuffled.positions[sc.pin], atoms.positions[c.pin])
    with pytest.raises(ValueError, match="separates mirror pairs"):
        atoms[:7]


def test_db_round_trip_keeps_constraint_and_topology(tmp_path):
    from ase.db import connect

    atoms = symmetric_loaded_sheet(pin="center")
    atoms.get_forces()
    db = connect(tmp_path / "s.db")
    rid = write_row(db, atoms, h=0.5)
    row = db.get(id=rid)
    plain = row.toatoms()  # what ASE alone makes of it: no constraint it cannot rebuild
    assert plain.constraints == [] and np.array_equal(plain.positions, atoms.positions)
    back = read_row(row)  # ase_sheet puts the MirrorSymmetry back
    assert isinstance(back.constraints[0], MirrorSymmetry)
    assert back.constraints[0].pin == atoms.constraints[0].pin
    np.testing.assert_array_equal(back.constraints[0].pairs, atoms.constraints[0].pairs)
    back.calc = SheetCalculator(**row.calculator_parameters)
    assert back.get_potential_energy() == pytest.approx(atoms.get_potential_energy(), rel=1e-14)
    plain_id = db.write(atoms)  # a plain ASE write cannot keep atoms.info ...
    with pytest.raises(ValueError, match="no sheet topology"):
        read_row(db.get(id=plain_id))  # ... and reading it back says so


SCRIPT = """
import json, sys
import ase.io
atoms = ase.io.read(sys.argv[1])
c = atoms.constraints
print(json.dumps({
    "constraints": [type(x).__name__ for x in c],
    "pin": c[0].pin,
    "asym": c[0].max_asymmetry(atoms.positions),
    "energy": atoms.get_potential_energy(),
    "fmax": float(abs(atoms.get_forces()).max()),
    "info": atoms.info.get("ase_sheet"),
    "frames": len(ase.io.read(sys.argv[1], ":")),
    "params": atoms.calc.parameters["thickness"],
}))
"""


def test_trajectory_from_optimizer_reads_back_in_fresh_process(tmp_path):
    atoms = symmetric_loaded_sheet(pin="center")
    path = tmp_path / "run.traj"
    opt = LBFGS(atoms, logfile=None, trajectory=str(path), maxstep=0.1)
    opt.run(fmax=1e-3, steps=15)
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(path)], capture_output=True, text=True, check=True
    )
    got = json.loads(out.stdout)
    assert got["constraints"] == ["MirrorSymmetry"]
    assert got["pin"] == atoms.constraints[0].pin
    assert got["asym"] == 0.0
    assert got["energy"] == pytest.approx(atoms.get_potential_energy(), rel=1e-12)
    assert got["frames"] == opt.nsteps + 1
    assert got["info"]["lattice"] == "hexagonal"
    assert got["params"] == 0.5


@pytest.mark.parametrize(
    "first",
    ["import ase_sheet.constraints", "from ase_sheet.scenes import crescent", "import ase.io"],
)
def test_registration_in_a_fresh_process_whatever_is_imported_first(first):
    code = (
        f"{first}\n"
        "import ase_sheet, ase.constraints\n"
        "from ase.constraints import dict2constraint\n"
        "from ase_sheet import MirrorSymmetry\n"
        "c = dict2constraint({'name': 'MirrorSymmetry', 'kwargs': {'pairs': [[0, 1]], "
        "'plane': [2]}})\n"
        "assert isinstance(c, MirrorSymmetry), c\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
