"""Rest dihedral angles: a sheet curved or folded at rest (E = J (1 - cos(theta - theta0)))."""

import numpy as np
import pytest
from ase.io import read, write

from ase_sheet import SheetCalculator, dihedral_angles, meshes, reference_shape, relax
from ase_sheet.mesh.lattice import Topology


def _fd(atoms, fn, h=1e-5):
    """Central differences of fn(atoms) over every coordinate: (3N, *fn.shape)."""
    x0 = atoms.positions.copy()
    out = []
    for j in range(x0.size):
        vals = []
        for sgn in (1, -1):
            x = x0.copy().ravel()
            x[j] += sgn * h
            atoms.positions = x.reshape(-1, 3)
            vals.append(np.asarray(fn(atoms), dtype=float))
        out.append((vals[0] - vals[1]) / (2 * h))
    atoms.positions = x0
    return np.array(out)


def _cylinder(sheet, radius):
    """The flat sheet rolled about the y axis: arc length x -> angle x / radius."""
    out = sheet.copy()
    x, y = sheet.positions[:, 0], sheet.positions[:, 1]
    out.positions = np.stack([radius * np.sin(x / radius), y,
                              radius * (1 - np.cos(x / radius))], axis=1)
    return out


@pytest.fixture
def rough():
    sheet = meshes.rectangle(3.2, 2.8)
    rng = np.random.default_rng(5)
    sheet.positions += 0.15 * rng.normal(size=sheet.positions.shape)
    return sheet


def test_forces_and_hessian_match_finite_differences(rough):
    nh = Topology.from_atoms(rough).n_hinges
    theta0 = np.random.default_rng(2).uniform(-1.2, 1.2, nh)
    rough.calc = SheetCalculator(k=0.0, J=0.7, rest_angles=theta0)
    f = rough.get_forces()
    assert np.abs(f).max() > 0.05
    fd_f = -_fd(rough, lambda a: a.get_potential_energy()).reshape(f.shape)
    assert np.allclose(f, fd_f, atol=1e-7)
    hess = rough.calc.get_hessian(rough).toarray()
    assert np.allclose(hess, hess.T, atol=1e-12)
    fd_h = -_fd(rough, lambda a: a.get_forces().ravel())
    assert np.allclose(hess, fd_h, atol=1e-6)


def test_zero_rest_angles_are_the_flat_kernel_and_others_are_not(rough):
    """Positive control: theta0 = 0 gives the flat sheet's energy, forces and Hessian;
    negative: any theta0 != 0 changes them."""
    nh = Topology.from_atoms(rough).n_hinges
    flat = SheetCalculator(J=0.4)
    zero = SheetCalculator(J=0.4, rest_angles=np.zeros(nh))
    some = SheetCalculator(J=0.4, rest_angles=np.full(nh, 0.05))
    e, f, h = [], [], []
    for calc in (flat, zero, some):
        rough.calc = calc
        e.append(rough.get_potential_energy())
        f.append(rough.get_forces())
        h.append(calc.get_hessian(rough).toarray())
    assert e[1] == pytest.approx(e[0], rel=1e-14)
    assert np.allclose(f[1], f[0], rtol=0, atol=1e-14)
    assert np.allclose(h[1], h[0], rtol=0, atol=1e-13)
    assert abs(e[2] - e[0]) > 1e-3 * abs(e[0])
    assert np.abs(f[2] - f[0]).max() > 1e-3


def test_dihedral_angle_of_a_fold_is_its_angle_and_signed():
    sheet = meshes.rectangle(6, 4)  # bonds along x: the row y = 0 is a lattice line
    x = sheet.positions[:, 1]
    for fold in (0.4, -0.4, 2.5):
        bent = sheet.copy()  # fold the half y > 0 about the x axis by `fold`
        p = bent.positions
        right = x > 1e-9
        p[right, 1] = x[right] * np.cos(fold)
        p[right, 2] = x[right] * np.sin(fold)
        bent.positions = p
        theta = dihedral_angles(bent)
        topo = Topology.from_atoms(sheet)
        on_crease = np.all(np.abs(x[topo.hinges[:, :2]]) < 1e-9, axis=1)
        assert on_crease.sum() >= 3
        assert np.allclose(np.abs(theta[on_crease]), abs(fold), atol=1e-12)
        assert np.allclose(theta[~on_crease], 0.0, atol=1e-12)
        if fold == 0.4:
            sign = np.sign(theta[on_crease])
            assert np.all(sign == sign[0])
        else:  # the opposite fold has the opposite sign (0.4 vs -0.4)
            assert np.all(np.sign(theta[on_crease]) == (-sign if fold < 0 else sign))


def test_a_sheet_curved_at_rest_relaxes_to_its_rest_shape(tmp_path):
    """A strip whose rest shape is a cylinder of radius 4, started flat with free edges,
    rolls up into it: energy to ~0 and the rest curvature, from the stored `.traj`."""
    sheet = meshes.rectangle(8, 4)
    rest = reference_shape(_cylinder(sheet, 4.0))
    sheet.positions[:, 2] += 1e-3 * np.sin(sheet.positions[:, 1])  # leave the flat saddle
    sheet.calc = SheetCalculator(k=1.0, J=0.05, **rest)
    e_flat = sheet.get_potential_energy()
    assert e_flat > 1e-3
    res = relax(sheet, fmax=1e-9)
    assert res.converged
    # at the rest shape every term is a difference at round-off: |E| of a few ulp of
    # the terms' scale (+-6.9e-18 = 2^-57, seen with either factorisation backend),
    # twelve orders below the flat start's
    assert abs(sheet.get_potential_energy()) < 1e-14 * e_flat
    assert np.abs(sheet.get_forces()).max() < 1e-12
    theta = dihedral_angles(sheet)
    assert np.allclose(np.abs(theta), np.abs(rest["rest_angles"]), atol=1e-8)
    # the record: rest angles travel with the calculator through a .traj
    write(tmp_path / "roll.traj", sheet)
    back = read(tmp_path / "roll.traj")
    calc = SheetCalculator.from_parameters(back.calc.parameters)
    assert np.allclose(calc.parameters["rest_angles"], rest["rest_angles"], atol=0)
    back.calc = calc
    assert abs(back.get_potential_energy() - sheet.get_potential_energy()) <= 1e-20


def test_bad_rest_angles_are_refused(rough):
    nh = Topology.from_atoms(rough).n_hinges
    with pytest.raises(ValueError, match="rest_angles must have shape"):
        rough.calc = SheetCalculator(J=1.0, rest_angles=np.zeros(nh + 1))
        rough.get_potential_energy()
    with pytest.raises(ValueError, match="finite angles"):
        SheetCalculator(J=1.0, rest_angles=np.full(nh, np.nan))
    with pytest.raises(ValueError, match="finite angles"):
        SheetCalculator(J=1.0, rest_angles=0.3)
