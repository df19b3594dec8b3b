"""Red-green refinement (issue 14, item 1): conforming, symmetric, nested, stored."""

import numpy as np
import pytest
from ase.io import read, write

from ase_sheet import MirrorSymmetry, SheetCalculator, hexagonal_sheet
from ase_sheet.mesh.lattice import Topology
from ase_sheet.mesh.refinement import local_spacing, refine
from ase_sheet.mesh.shapes import interpolate


def _disc(r):
    return lambda c: np.hypot(c[:, 0], c[:, 1]) < r


def _edge_use(topo: Topology) -> np.ndarray:
    """How many triangles use each bond."""
    n = topo.n_nodes
    key = np.sort(np.concatenate([topo.triangles[:, [0, 1]], topo.triangles[:, [1, 2]],
                                  topo.triangles[:, [2, 0]]]), axis=1)
    _, count = np.unique(key[:, 0] * n + key[:, 1], return_counts=True)
    return count


def _angles(sheet):
    topo = Topology.from_atoms(sheet)
    p, t = sheet.positions, topo.triangles
    out = []
    for k in range(3):
        u = p[t[:, (k + 1) % 3]] - p[t[:, k]]
        v = p[t[:, (k + 2) % 3]] - p[t[:, k]]
        out.append(np.degrees(np.arccos(np.einsum("ij,ij->i", u, v) / (
            np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1)))))
    return np.concatenate(out)


def test_refining_every_triangle_is_the_lattice_of_half_the_spacing():
    coarse = hexagonal_sheet(4)
    fine = refine(coarse, np.ones(len(Topology.from_atoms(coarse).triangles), bool))
    ref = hexagonal_sheet(8, spacing=0.5)
    assert {tuple(r) for r in np.round(fine.positions, 9)} == \
        {tuple(r) for r in np.round(ref.positions, 9)}
    assert len(Topology.from_atoms(fine).bonds) == len(Topology.from_atoms(ref).bonds)
    assert np.allclose(local_spacing(fine), 0.5)


def test_a_local_refinement_is_conforming_symmetric_and_at_rest():
    sheet = hexagonal_sheet(10)
    fine = refine(sheet, _disc(4.0))
    topo = Topology.from_atoms(fine)
    # a disc stays a disc (V - E + F = 1) and no node hangs on an edge: every edge is
    # used by two triangles except the outer boundary's, which refinement left alone
    assert topo.n_nodes - len(topo.bonds) + len(topo.triangles) == 1
    use = _edge_use(topo)
    assert use.max() == 2
    assert (use == 1).sum() == (_edge_use(Topology.from_atoms(sheet)) == 1).sum() == 60
    # only equilateral and bisected (30-60-90) triangles
    ang = np.round(_angles(fine), 6)
    assert set(np.unique(ang)) <= {30.0, 60.0, 90.0} and (ang == 90.0).any()
    spacing = np.round(local_spacing(fine), 9)
    assert set(np.unique(spacing)) == {0.5, round(np.sqrt(3) / 2, 9), 1.0}
    MirrorSymmetry.from_atoms(fine, pin="center")  # raises if a node has no image
    fine.calc = SheetCalculator(k=1.0, thickness=0.1)
    assert fine.get_potential_energy() == pytest.approx(0.0, abs=1e-20)
    assert np.abs(fine.get_forces()).max() < 1e-12


def test_levels_nest_and_a_region_outside_the_last_level_is_refused():
    one = refine(hexagonal_sheet(10), _disc(4.0))
    two = refine(one, _disc(2.0))
    assert np.isclose(local_spacing(two).min(), 0.25)
    assert _edge_use(Topology.from_atoms(two)).max() == 2
    with pytest.raises(ValueError, match="closure triangles of an earlier level"):
        refine(one, _disc(4.3))  # reaches the first level's green ring
    with pytest.raises(ValueError, match="flat reference sheet"):
        bent = one.copy()
        bent.positions[:, 2] += 0.1 * bent.positions[:, 0]
        refine(bent, _disc(2.0))
    with pytest.raises(ValueError, match="must return"):
        refine(one, lambda c: np.ones(3, bool))
    with pytest.raises(ValueError, match="triangle indices"):
        refine(one, np.array([10**6]))


def test_the_refined_topology_travels_through_a_traj(tmp_path):
    fine = refine(refine(hexagonal_sheet(8), _disc(3.5)), _disc(1.5))
    write(tmp_path / "g.traj", fine)
    back = read(tmp_path / "g.traj")
    a, b = Topology.from_atoms(fine), Topology.from_atoms(back)
    assert np.array_equal(a.triangles, b.triangles)
    assert np.array_equal(a.hinges, b.hinges)
    assert np.allclose(a.rest_lengths, b.rest_lengths, rtol=0, atol=1e-15)


def test_a_state_carried_onto_the_refined_sheet_keeps_a_linear_shape():
    coarse = hexagonal_sheet(8)
    fine = refine(coarse, _disc(3.0))
    shape = coarse.positions.copy()
    shape[:, 2] = 0.2 * shape[:, 0] - 0.1 * shape[:, 1]
    moved = interpolate(coarse.positions, Topology.from_atoms(coarse).triangles, shape,
                        fine.positions)
    f = fine.positions
    assert np.abs(moved[:, 2] - (0.2 * f[:, 0] - 0.1 * f[:, 1])).max() < 1e-12


def test_area_weights_are_one_inside_a_uniform_sheet_and_sum_to_its_area():
    from ase_sheet.mesh.refinement import area_weights

    sheet = hexagonal_sheet(12)
    w = area_weights(sheet)
    r = np.hypot(sheet.positions[:, 0], sheet.positions[:, 1])
    assert np.allclose(w[r < 10], 1.0, rtol=0, atol=1e-12)
    assert w.sum() * np.sqrt(3) / 2 == pytest.approx(3 * np.sqrt(3) / 2 * 12**2, rel=1e-12)
    fine = refine(sheet, _disc(5.0))
    wf = area_weights(fine)
    rf = np.hypot(fine.positions[:, 0], fine.positions[:, 1])
    assert np.allclose(wf[rf < 3.5], 0.25, rtol=0, atol=1e-12)
    assert wf.sum() == pytest.approx(w.sum(), rel=1e-12)  # refining keeps the area


def _pushed(sheet, weights):
    from ase_sheet import RepulsivePotential

    a = sheet.copy()
    a.calc = SheetCalculator(k=1.0, J=0.01, potentials=[
        RepulsivePotential((0.3, 0.1, -2.0), 1.0, xi=1.0, weights=weights)])
    return a.get_forces().sum(axis=0), a.get_potential_energy()


def test_a_potential_per_area_pushes_a_graded_sheet_as_the_uniform_one():
    """Issue 14, item 3: with area weights, refining the sheet under a potential
    changes neither its total force nor its energy (6e-6 and 2e-4 measured, at 2 a
    from the centre); without them the twice-refined sheet is pushed 16x harder
    (negative control)."""
    from ase_sheet.mesh.refinement import area_weights

    uniform = hexagonal_sheet(12)
    graded = refine(refine(hexagonal_sheet(12), _disc(7.0)), _disc(4.0))
    fu, eu = _pushed(uniform, area_weights(uniform))
    fg, eg = _pushed(graded, area_weights(graded))
    assert fg[2] == pytest.approx(fu[2], rel=1e-4)
    assert eg == pytest.approx(eu, rel=1e-3)
    f_raw, _ = _pushed(graded, None)
    assert f_raw[2] > 10 * fu[2]


def test_weighted_potential_derivatives_and_the_unweighted_path(rng):
    """Forces and Hessian of a weighted potential by central differences; weights of
    one give the unweighted kernel's numbers to the bit; wrong weights are refused."""
    from test_derivatives import fd_forces, fd_hessian

    from ase_sheet import RepulsivePotential

    atoms = hexagonal_sheet(2)
    atoms.positions += rng.normal(scale=0.2, size=atoms.positions.shape)
    w = rng.uniform(0.2, 1.5, len(atoms))
    atoms.calc = SheetCalculator(k=0.0, J=0.0, potentials=[
        RepulsivePotential((0.4, -0.2, 0.9), 0.7, xi=1.0, weights=w)])
    f = atoms.get_forces(apply_constraint=False)
    assert np.abs(f - fd_forces(atoms)).max() < 1e-7 * max(1.0, np.abs(f).max())
    H = atoms.calc.get_hessian(atoms).toarray()
    assert np.abs(H - fd_hessian(atoms)).max() < 1e-6
    results = []
    for weights in (None, np.ones(len(atoms))):
        b = atoms.copy()
        b.calc = SheetCalculator(k=1.0, J=0.1, potentials=[
            RepulsivePotential((0.4, -0.2, 0.9), 0.7, xi=1.0, weights=weights)])
        results.append((b.get_potential_energy(), b.get_forces(),
                        b.calc.get_hessian(b).toarray()))
    assert results[0][0] == results[1][0]
    assert np.array_equal(results[0][1], results[1][1])
    assert np.array_equal(results[0][2], results[1][2])
    with pytest.raises(ValueError, match="one finite number >= 0 per node"):
        RepulsivePotential((0, 0, 1), 1.0, weights=[1.0, -1.0])
    b.calc = SheetCalculator(k=1.0, J=0.1, potentials=[
        RepulsivePotential((0, 0, 1), 1.0, weights=np.ones(3))])
    with pytest.raises(ValueError, match="3 weights; the sheet has"):
        b.get_potential_energy()


def test_weights_travel_with_the_state(tmp_path):
    from ase_sheet import RepulsivePotential
    from ase_sheet.analysis.state import load_state
    from ase_sheet.mesh.refinement import area_weights

    g = refine(hexagonal_sheet(6), _disc(3.0))
    g.calc = SheetCalculator(k=1.0, J=0.01, potentials=[
        RepulsivePotential((0, 0, -2), 1.0, weights=area_weights(g))])
    g.positions[:, 2] += 0.01 * g.positions[:, 0] ** 2
    write(tmp_path / "w.traj", g)
    back = load_state(tmp_path / "w.traj")
    assert np.array_equal(back.calc.terms[0].weights, g.calc.terms[0].weights)
    assert back.get_potential_energy() == g.get_potential_energy()


def test_weights_are_stored_packed_bit_exact_and_the_list_form_still_reads():
    """A graded sheet's weights packed (pack_array) come back bit for bit and take a
    small fraction of the list form's text; a stored list (the form written before)
    rebuilds the same term; a packed array of the wrong size is refused."""
    import json

    from ase_sheet import RepulsivePotential
    from ase_sheet.mesh.refinement import area_weights
    from ase_sheet.terms import PACKED, term_from_dict, unpack_array

    w = area_weights(refine(refine(hexagonal_sheet(20), _disc(8.0)), _disc(4.0)))
    term = RepulsivePotential((0, 0, -2), 1.0, weights=w)
    stored = term.todict()
    assert PACKED in stored["kwargs"]["weights"]
    assert np.array_equal(term_from_dict(json.loads(json.dumps(stored))).weights, w)
    as_list = {**stored, "kwargs": {**stored["kwargs"], "weights": w.tolist()}}
    assert np.array_equal(term_from_dict(as_list).weights, w)
    assert len(json.dumps(stored)) < len(json.dumps(as_list)) / 10
    bad = {**stored["kwargs"]["weights"], "size": len(w) + 1}
    with pytest.raises(ValueError, match="holds"):
        unpack_array(bad)
