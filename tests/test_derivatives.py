"""Forces = -grad E and Hessian = -d(forces)/dr by central differences, per term and total."""

import numpy as np
import pytest

from ase_sheet import RepulsivePotential, SheetCalculator

H = 1e-5


def fd_forces(atoms):
    x0 = atoms.positions.copy()
    out = np.zeros_like(x0)
    for i in range(len(atoms)):
        for c in range(3):
            for sgn in (1, -1):
                x = x0.copy()
                x[i, c] += sgn * H
                atoms.positions = x
                out[i, c] -= sgn * atoms.get_potential_energy() / (2 * H)
    atoms.positions = x0
    return out


def fd_hessian(atoms):
    x0 = atoms.positions.copy()
    n3 = x0.size
    out = np.zeros((n3, n3))
    for j in range(n3):
        x = x0.copy().ravel()
        x[j] += H
        atoms.positions = x.reshape(-1, 3)
        fp = atoms.get_forces(apply_constraint=False).ravel()
        x[j] -= 2 * H
        atoms.positions = x.reshape(-1, 3)
        fm = atoms.get_forces(apply_constraint=False).ravel()
        out[:, j] = -(fp - fm) / (2 * H)
    atoms.positions = x0
    return out


TERMS = {
    "springs": dict(k=1.3, J=0.0),
    "hinges": dict(k=0.0, J=0.4),
    "potentials": dict(
        k=0.0,
        J=0.0,
        potentials=[
            RepulsivePotential((0.5, 0.3, 0.9), 0.7, xi=1.0),
            RepulsivePotential((-1.2, 0.4, -0.8), 0.4, xi=1.3),
        ],
    ),
}


@pytest.mark.parametrize("term", [*TERMS, "total"])
def test_forces_and_hessian_match_finite_differences(small_loaded, term):
    atoms = small_loaded
    if term != "total":
        atoms.calc = SheetCalculator(**TERMS[term])
    f = atoms.get_forces()
    assert np.abs(f).max() > 1e-3  # the state is really loaded
    err = np.abs(fd_forces(atoms) - f).max() / np.abs(f).max()
    assert err <= 1e-6, err
    hess = atoms.calc.get_hessian(atoms)
    dense = hess.toarray()
    assert np.abs(dense - dense.T).max() <= 1e-12 * np.abs(dense).max()
    herr = np.abs(fd_hessian(atoms) - dense).max() / np.abs(dense).max()
    assert herr <= 1e-6, herr


def test_hessian_vector_product(small_loaded, rng):
    atoms = small_loaded
    v = rng.normal(size=(len(atoms), 3))
    hv = atoms.calc.hessian_vector_product(v, atoms)
    assert hv.shape == v.shape
    np.testing.assert_allclose(hv.ravel(), atoms.calc.get_hessian(atoms) @ v.ravel(), rtol=1e-14)
    # the product is the directional derivative of -forces
    f0 = atoms.get_forces(apply_constraint=False)
    x0 = atoms.positions.copy()
    atoms.positions = x0 + 1e-6 * v
    fp = atoms.get_forces(apply_constraint=False)
    atoms.positions = x0 - 1e-6 * v
    fm = atoms.get_forces(apply_constraint=False)
    atoms.positions = x0
    np.testing.assert_allclose(hv, -(fp - fm) / 2e-6, atol=1e-6 * np.abs(hv).max())
    assert np.abs(f0).max() > 0


def test_hessian_follows_positions(small_loaded):
    atoms = small_loaded
    h1 = atoms.calc.get_hessian(atoms).toarray()
    atoms.positions = atoms.positions * 1.01
    h2 = atoms.calc.get_hessian(atoms).toarray()
    assert np.abs(h1 - h2).max() > 1e-4


def test_per_hinge_and_per_bond_arrays(small_loaded):
    atoms = small_loaded
    atoms.get_forces()
    topo = atoms.calc.topology
    kb = np.linspace(0.5, 1.5, topo.n_bonds)
    jh = np.linspace(0.1, 0.3, topo.n_hinges)
    atoms.calc = SheetCalculator(k=kb, J=jh)
    f = atoms.get_forces()
    err = np.abs(fd_forces(atoms) - f).max() / np.abs(f).max()
    assert err <= 1e-6


def test_bending_hessian_is_symmetric_to_the_bit(small_loaded):
    """The hinge kernel writes each off-diagonal block once and its mirror as the
    transpose: H = H^T exactly (a product M^T Hf M summed entry by entry is symmetric
    only to round-off, ~1e-18 here), so matrix-vector products and PARDISO's upper
    triangle see one matrix."""
    atoms = small_loaded
    atoms.calc = SheetCalculator(**TERMS["hinges"])
    hess = atoms.calc.get_hessian(atoms)
    assert abs(hess).max() > 1e-3
    assert abs(hess - hess.T).max() == 0.0
