"""Red-green refinement (issue 14, item 1): conforming, symmetric, nested, stored."""

import numpy as np
import pytest
from ase.io import read, write

from ase_sheet import MirrorSymmetry, SheetCalculator, hexagonal_sheet
from ase_sheet.lattice import Topology
from ase_sheet.meshes import interpolate
from ase_sheet.refinement import local_spacing, refine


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
    # the same h on every level needs issue 14's transition treatment: until then the
    # calculator refuses thickness on a graded sheet instead of a wrong J
    with pytest.raises(ValueError, match="equilateral mesh"):
        fine.calc = SheetCalculator(k=1.0, thickness=0.1)
        fine.get_potential_energy()
    fine.calc = SheetCalculator(k=1.0, J=0.01)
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
