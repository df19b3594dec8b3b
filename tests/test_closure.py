"""The lattice's continuum on graded sheets (issue 14, item 2): the closure triangles'
membrane, discrete-shells hinge weights, and the calculator's use of them."""

import numpy as np
import pytest
from ase.io import read, write

from ase_sheet import RepulsivePotential, SheetCalculator, hexagonal_sheet
from ase_sheet.mesh.lattice import INFO_KEY, sheet_from_triangles
from ase_sheet.mesh.refinement import CLOSURE_KEY, RED_GREEN, area_weights, refine
from ase_sheet.mesh.shapes import boundary_nodes

STRAIN = np.array([[0.1, 0.04], [0.04, -0.05]])  # 10 %: far beyond linear elasticity


def _disc(r):
    return lambda c: np.hypot(c[:, 0], c[:, 1]) < r


def _springs_only(sheet):
    """The same mesh without the closure treatment: springs and J on every bond/hinge."""
    out = sheet.copy()
    out.info[INFO_KEY] = {k: v for k, v in sheet.info[INFO_KEY].items() if k != CLOSURE_KEY}
    return out


def _strained(sheet, eps=STRAIN):
    a = sheet.copy()
    a.positions[:, :2] += a.positions[:, :2] @ eps.T
    a.calc = SheetCalculator(k=1.3, J=0.005)
    return a


def test_a_uniform_strain_of_any_size_leaves_a_graded_sheet_at_rest_inside():
    """The patch test: every triangle has the lattice's energy density, so a 10 %
    uniform strain gives the uniform sheet's stretching energy (same free edge) and
    forces at round-off on every interior node (6e-15 measured); springs on the closure
    triangles leave forces of 0.1 there (negative control)."""
    uniform = hexagonal_sheet(10)
    graded = refine(refine(uniform, _disc(6.0)), _disc(3.0))
    a, b = _strained(uniform), _strained(graded)
    assert b.calc.get_energy_split(b)["stretching"] == pytest.approx(
        a.calc.get_energy_split(a)["stretching"], rel=1e-12)
    inner = np.setdiff1d(np.arange(len(b)), boundary_nodes(b))
    assert np.abs(b.get_forces()[inner]).max() < 1e-12
    c = _strained(_springs_only(graded))
    assert np.abs(c.get_forces()[inner]).max() > 1e-2


def test_graded_forces_and_hessian_by_central_differences(rng, monkeypatch):
    """Two levels (every closure type), thickness, a per-area potential, a random
    state: forces and the Hessian match central differences (step 1e-6: the error
    falls as its square, 1.3e-5 / 1.3e-7 / 2e-9 at 1e-4 / 1e-5 / 1e-6 measured)."""
    import test_derivatives
    from test_derivatives import fd_forces, fd_hessian

    monkeypatch.setattr(test_derivatives, "H", 1e-6)

    sheet = refine(refine(hexagonal_sheet(4), _disc(2.6)), _disc(1.2))
    atoms = sheet.copy()
    atoms.positions += rng.normal(scale=0.08, size=atoms.positions.shape)
    atoms.calc = SheetCalculator(k=1.3, thickness=0.4, potentials=[
        RepulsivePotential((0.2, 0.1, -1.5), 0.5, xi=1.0, weights=area_weights(sheet))])
    f = atoms.get_forces()
    assert np.abs(f - fd_forces(atoms)).max() < 1e-7 * max(1.0, np.abs(f).max())
    H = atoms.calc.get_hessian(atoms).toarray()
    assert np.abs(H - H.T).max() < 1e-12
    assert np.abs(H - fd_hessian(atoms)).max() < 1e-6 * max(1.0, np.abs(H).max())


def test_one_thickness_bends_every_level_as_the_continuum():
    """kappa = sqrt3 J / 2 on every level: a graded sheet of thickness h bent into a
    cylinder of radius 8 stores kappa/2R^2 per area inside (within 1.5 %: the closure
    ring adds 1.1 % here, measured; examples/graded_continuum.py), while J scaled with the
    spacing (J/4 on the fine level, as if J were per area) stores 35 % less
    (negative control)."""
    R, h = 8.0, 0.3
    sheet = refine(hexagonal_sheet(16), _disc(8.0))
    a = sheet.copy()
    u = a.positions[:, 0].copy()
    a.positions[:, 0] = R * np.sin(u / R)
    a.positions[:, 2] = R * (1 - np.cos(u / R))
    inner = np.hypot(*sheet.positions[:, :2].T) < 12.0
    area = area_weights(sheet)[inner].sum() * np.sqrt(3) / 2
    kappa = np.sqrt(3) / 2 * h * h / 8  # k = 1
    a.calc = SheetCalculator(k=1.0, thickness=h)
    density = a.calc.get_node_energies(a)["bending"][inner].sum() / area
    assert density == pytest.approx(kappa / (2 * R * R), rel=0.015)
    # the control: the springs-only mesh with J/4 on hinges between fine triangles
    c = _springs_only(a)
    from ase_sheet.mesh.lattice import Topology
    topo = Topology.from_atoms(c)
    fine = (topo.rest_lengths < 0.75)
    ends = topo.hinges[:, :2]
    key = {tuple(sorted(b)): i for i, b in enumerate(topo.bonds.tolist())}
    per_hinge = np.where([fine[key[tuple(sorted(e))]] for e in ends.tolist()], 0.25, 1.0)
    c.calc = SheetCalculator(k=1.0, J=h * h / 8 * per_hinge)
    wrong = c.calc.get_node_energies(c)["bending"][inner].sum() / area
    assert wrong < 0.7 * kappa / (2 * R * R)


def test_graded_sheets_keep_their_treatment_through_a_trajectory(tmp_path):
    sheet = refine(hexagonal_sheet(6), _disc(3.0))
    write(tmp_path / "g.traj", sheet)
    back = read(tmp_path / "g.traj")
    assert back.info[INFO_KEY][CLOSURE_KEY] == RED_GREEN
    e = [_strained(s).get_potential_energy() for s in (sheet, back, _springs_only(sheet))]
    assert e[1] == e[0] and abs(e[2] - e[0]) > 1e-3 * e[0]


def test_what_a_graded_sheet_refuses():
    sheet = refine(hexagonal_sheet(4), _disc(2.0))
    from ase_sheet.mesh.lattice import Topology
    nb = Topology.from_atoms(sheet).n_bonds
    for kwargs, match in (({"k": np.ones(nb), "J": 1.0}, "k is one number"),
                          ({"J": 1.0, "rest_lengths": np.ones(nb)}, "rest_lengths")):
        a = sheet.copy()
        a.calc = SheetCalculator(**kwargs)
        with pytest.raises(ValueError, match=match):
            a.get_potential_energy()
    # a mesh that is not red-green but claims to be: named, not silently mistreated
    p = np.array([[0, 0, 0], [1, 0, 0], [0.3, 0.8, 0], [1.2, 0.9, 0]], float)
    odd = sheet_from_triangles(p, [[0, 1, 2], [1, 3, 2]])
    odd.info[INFO_KEY][CLOSURE_KEY] = RED_GREEN
    odd.calc = SheetCalculator(k=1.0, J=1.0)
    with pytest.raises(ValueError, match="triangle 0 has rest sides"):
        odd.get_potential_energy()
