"""Symmetries of the energy and the continuum limit of the lattice (paper Sec. III)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ase_sheet import SheetCalculator, hexagonal_sheet, material
from tests.conftest import random_state

SQ3 = np.sqrt(3.0)


def elastic(atoms):
    atoms.calc = SheetCalculator(k=1.0, J=0.3)
    return atoms


def test_flat_sheet_has_no_elastic_energy_or_force():
    atoms = elastic(hexagonal_sheet(6))
    assert abs(atoms.get_potential_energy()) < 1e-25
    assert np.abs(atoms.get_forces()).max() < 1e-12


def test_rigid_motions_leave_energy_unchanged_and_net_force_torque_vanish(rng):
    atoms = elastic(random_state(hexagonal_sheet(5), rng))
    e0 = atoms.get_potential_energy()
    f = atoms.get_forces()
    x = atoms.positions.copy()
    assert np.abs(f).max() > 1e-2
    assert np.abs(f.sum(axis=0)).max() < 1e-12
    torque = np.cross(x - x.mean(axis=0), f).sum(axis=0)
    assert np.abs(torque).max() < 1e-11
    rot = Rotation.from_rotvec([0.4, -1.1, 0.7]).as_matrix()
    for moved in (x + [3.0, -2.0, 7.5], x @ rot.T + [1.0, 2.0, 3.0]):
        atoms.positions = moved
        assert atoms.get_potential_energy() == pytest.approx(e0, rel=1e-12)


def per_area_bending(atoms, J, interior):
    """Bending energy per unit (flat) area from hinges whose nodes all lie in ``interior``.

    An isometric map onto a cylinder is homogeneous, so each of the three hinge
    orientations has one energy; one node of an infinite lattice owns one hinge of each
    orientation and an area sqrt(3)/2 a^2.
    """
    atoms.calc = SheetCalculator(k=1.0, J=J)
    topo = hexagonal_sheet_topology(atoms)
    e = atoms.calc.get_node_energies(atoms)  # warms the calculator
    assert e["bending"].sum() > 0
    flat = hexagonal_sheet(topo["side"]).positions
    h = topo["hinges"]
    ok = interior[h].all(axis=1)
    d = flat[h[:, 1]] - flat[h[:, 0]]
    angle = np.round(np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 180).astype(int)
    per_hinge = hinge_energies(atoms.positions, h, J)
    total = 0.0
    for a in (0, 60, 120):
        sel = ok & (angle == a)
        vals = per_hinge[sel]
        total += vals.mean()
    return total / (SQ3 / 2)


def hexagonal_sheet_topology(atoms):
    from ase_sheet import Topology

    topo = Topology.from_atoms(atoms)
    return {"side": topo.descriptor["side"], "hinges": topo.hinges}


def hinge_energies(pos, h, J):
    n1 = np.cross(pos[h[:, 1]] - pos[h[:, 0]], pos[h[:, 2]] - pos[h[:, 0]])
    n2 = np.cross(pos[h[:, 0]] - pos[h[:, 1]], pos[h[:, 3]] - pos[h[:, 1]])
    n1 /= np.linalg.norm(n1, axis=1)[:, None]
    n2 /= np.linalg.norm(n2, axis=1)[:, None]
    return J * (1 - (n1 * n2).sum(axis=1))


def cylinder(flat, R, axis):
    x, y = flat[:, 0], flat[:, 1]
    out = np.zeros_like(flat)
    if axis == "x":  # axis along the bonds: bend y
        out[:, 0] = x
        out[:, 1] = R * np.sin(y / R)
        out[:, 2] = R * (1 - np.cos(y / R))
    else:  # axis across the bonds: bend x
        out[:, 0] = R * np.sin(x / R)
        out[:, 1] = y
        out[:, 2] = R * (1 - np.cos(x / R))
    return out


@pytest.mark.parametrize("axis", ["x", "y"])
def test_cylinder_bending_energy_is_kappa_over_2R2(axis):
    J = 0.37
    kappa = material.bending_modulus(J)
    errs = []
    for R in (10.0, 20.0, 40.0):
        atoms = hexagonal_sheet(6)
        flat = atoms.positions.copy()
        atoms.positions = cylinder(flat, R, axis)
        interior = np.linalg.norm(flat, axis=1) < 4.5
        w = per_area_bending(atoms, J, interior)
        errs.append(abs(w / (kappa / (2 * R**2)) - 1))
    assert errs[1] <= 1e-3, errs
    # discretisation error ~ (a/R)^2: halves of R cut it by ~4
    assert 3.0 < errs[0] / errs[1] < 5.0 and 3.0 < errs[1] / errs[2] < 5.0, errs


def test_sphere_gives_2kappa_plus_kappa_gaussian():
    J = 0.5
    expected = J / SQ3  # 2 kappa + kappa_G with kappa_G = -(4/3) kappa
    assert 2 * material.bending_modulus(J) + material.gaussian_modulus(J) == pytest.approx(expected)
    R = 60.0
    atoms = hexagonal_sheet(6)
    flat = atoms.positions.copy()
    r = np.linalg.norm(flat[:, :2], axis=1)
    theta = r / R  # azimuthal equidistant: distances from the centre are kept
    phi = np.arctan2(flat[:, 1], flat[:, 0])
    atoms.positions = np.stack(
        [R * np.sin(theta) * np.cos(phi), R * np.sin(theta) * np.sin(phi), R * (1 - np.cos(theta))],
        axis=1,
    )
    interior = r < 2.5
    w = per_area_bending(atoms, J, interior)
    assert w * R**2 == pytest.approx(expected, rel=2e-3)


def stretch_energy_density(exx, eyy):
    atoms = hexagonal_sheet(3)
    atoms.positions = atoms.positions * [1 + exx, 1 + eyy, 1.0]
    atoms.calc = SheetCalculator(k=1.0, J=1.0)
    e = atoms.calc.get_node_energies(atoms)["stretching"]
    centre = int(np.argmin(np.linalg.norm(atoms.positions, axis=1)))
    return e[centre] / (SQ3 / 2)  # interior node: 6 half-springs, area sqrt(3)/2


def test_uniaxial_stretching_gives_Y2D_and_poisson_one_third():
    eps = 1e-5
    # W(exx, eyy) minimised over eyy by a parabola through three points
    ys = np.array([-0.5, -1 / 3, -0.2]) * eps
    ws = np.array([stretch_energy_density(eps, y) for y in ys])
    c2, c1, c0 = np.polyfit(ys, ws, 2)
    eyy = -c1 / (2 * c2)
    wmin = c0 - c1**2 / (4 * c2)
    nu = -eyy / eps
    Y = 2 * wmin / eps**2
    assert nu == pytest.approx(material.POISSON_RATIO, rel=1e-3)
    assert Y == pytest.approx(material.young_modulus_2d(1.0), rel=1e-3)
    assert Y == pytest.approx(2 / SQ3, rel=1e-3)


def test_material_helpers_round_trip():
    assert material.thickness_from_J(material.J_from_thickness(0.102)) == pytest.approx(0.102)
    assert material.J_from_thickness(0.102) == pytest.approx(0.102**2 / 8)
    assert material.bending_modulus(2.0) == pytest.approx(SQ3)
