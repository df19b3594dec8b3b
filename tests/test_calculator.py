"""SheetCalculator behaviour: ASE protocol, caching, the energy split, bad input."""

import json

import numpy as np
import pytest
from ase.io.jsonio import encode

from ase_sheet import RepulsivePotential, SheetCalculator, hexagonal_sheet, sheet_from_triangles
from ase_sheet.mesh.lattice import Topology


def test_hexagonal_sheet_geometry():
    for side in (1, 4, 60):
        atoms = hexagonal_sheet(side)
        assert len(atoms) == 3 * side * (side + 1) + 1
    atoms = hexagonal_sheet(4, spacing=0.5)
    p = atoms.positions
    assert np.any(np.all(p == 0.0, axis=1))
    corners = [(2, 0), (-2, 0), (1, np.sqrt(3)), (-1, -np.sqrt(3))]
    for cx, cy in corners:
        assert np.min(np.hypot(p[:, 0] - cx, p[:, 1] - cy)) < 1e-12
    assert (p[:, 1] == 0).sum() == 2 * 4 + 1
    topo = Topology.from_atoms(atoms)
    np.testing.assert_allclose(topo.rest_lengths, 0.5, rtol=1e-12)
    # Euler: V - E + F = 1 for a disc; every interior edge is a hinge
    assert len(atoms) - topo.n_bonds + len(topo.triangles) == 1
    assert topo.n_hinges == topo.n_bonds - 6 * 4


def test_energy_split_and_per_node_energies(small_loaded):
    atoms = small_loaded
    calc = atoms.calc
    e = atoms.get_potential_energy()
    split = calc.get_energy_split(atoms)
    assert set(split) == {"stretching", "bending", "potential"}
    assert sum(split.values()) == pytest.approx(e, rel=1e-13)
    assert min(split.values()) > 0
    per_node = atoms.get_potential_energies()
    assert per_node.sum() == pytest.approx(e, rel=1e-12)
    parts = calc.get_node_energies(atoms)
    for k, v in parts.items():
        assert v.sum() == pytest.approx(split[k], rel=1e-12)
    # stretching map: half of each spring to each end
    topo = calc.topology
    d = np.linalg.norm(
        atoms.positions[topo.bonds[:, 1]] - atoms.positions[topo.bonds[:, 0]], axis=1
    )
    es = 0.5 * 1.3 * (d - topo.rest_lengths) ** 2
    ref = np.zeros(len(atoms))
    np.add.at(ref, topo.bonds[:, 0], es / 2)
    np.add.at(ref, topo.bonds[:, 1], es / 2)
    np.testing.assert_allclose(calc.get_stretching_energies(atoms), ref, rtol=1e-12)
    # each potential's net force is the sum of its pushes on the nodes, here from the
    # formula directly: U = A / (d^8 + xi^8), F_i = 8 A d^6 (r_i - c) / (d^8 + xi^8)^2
    tf = calc.get_term_forces(atoms)
    assert tf.shape == (2, 3)
    for got, term in zip(tf, calc.terms, strict=True):
        r = atoms.positions - term.center
        d2 = (r**2).sum(axis=1)
        push = 8 * term.amplitude * d2[:, None] ** 3 * r / (d2**4 + term.xi**8)[:, None] ** 2
        np.testing.assert_allclose(got, push.sum(axis=0), rtol=1e-12, atol=1e-14)
    # and the two terms' pushes plus the elastic forces (which sum to zero) are the total
    np.testing.assert_allclose(tf.sum(axis=0), atoms.get_forces().sum(axis=0), atol=1e-12)


def test_parameter_change_invalidates_results(small_loaded):
    atoms = small_loaded
    e1 = atoms.get_potential_energy()
    atoms.calc.set(J=0.8)
    e2 = atoms.get_potential_energy()
    assert e2 > e1
    atoms.calc.set(thickness=0.1)
    assert atoms.calc.parameters["J"] is None
    assert atoms.calc.J[0] == pytest.approx(1.3 * 0.1**2 / 8)
    atoms.calc.set(potentials=[])
    assert atoms.calc.get_energy_split(atoms)["potential"] == 0.0
    with pytest.raises(AttributeError):
        RepulsivePotential((0, 0, 0), 1.0).amplitude = 2.0


def test_unchanged_positions_are_not_recomputed(small_loaded, monkeypatch):
    atoms = small_loaded
    atoms.get_forces()
    calls = []
    orig = atoms.calc.evaluate
    monkeypatch.setattr(atoms.calc, "evaluate", lambda *a: calls.append(1) or orig(*a))
    atoms.get_forces()
    atoms.get_potential_energy()
    assert calls == []
    atoms.positions = atoms.positions + 1e-9
    atoms.get_forces()
    assert calls == [1]
    assert atoms.calc.check_state(atoms) == []


def test_todict_is_small_and_json():
    atoms = hexagonal_sheet(10)
    atoms.calc = SheetCalculator(thickness=0.1, potentials=[RepulsivePotential((1, 2, 3), 0.5)])
    atoms.get_forces()
    d = atoms.calc.todict()
    text = json.dumps(json.loads(encode(d)))
    assert len(text) < 400  # no topology in the parameters
    rebuilt = SheetCalculator(**d)
    atoms2 = atoms.copy()
    atoms2.calc = rebuilt
    assert atoms2.get_potential_energy() == pytest.approx(atoms.get_potential_energy())


def test_generic_triangulation_is_reoriented_and_flat_is_stress_free():
    # a hexagon fan with one triangle given clockwise
    ang = np.arange(6) * np.pi / 3
    pos = np.vstack([[0, 0, 0], np.stack([np.cos(ang), np.sin(ang), 0 * ang], axis=1)])
    tri = [[0, 1 + i, 1 + (i + 1) % 6] for i in range(6)]
    tri[2] = tri[2][::-1]
    atoms = sheet_from_triangles(pos, tri)
    topo = Topology.from_atoms(atoms)
    p = atoms.positions
    nz = np.cross(
        p[topo.triangles[:, 1]] - p[topo.triangles[:, 0]],
        p[topo.triangles[:, 2]] - p[topo.triangles[:, 0]],
    )[:, 2]
    assert np.all(nz > 0)
    assert topo.n_hinges == 6
    atoms.calc = SheetCalculator(J=1.0)
    assert abs(atoms.get_potential_energy()) < 1e-25
    atoms.positions[0, 2] = 0.3
    assert atoms.get_potential_energy() > 0
    back = Topology.from_atoms(atoms.copy())
    np.testing.assert_array_equal(back.triangles, topo.triangles)


BAD_TRIANGLES = [
    ([[0, 1, 9]], "do not exist"),
    ([[0, 1, 1]], "repeat a node"),
    ([[0, 1, 2]], "zero-area"),
    ([[0, 1, 3], [0, 1, 4], [0, 1, 2]], "more than two"),
]


@pytest.mark.parametrize("tri,msg", BAD_TRIANGLES)
def test_bad_triangulations_are_rejected(tri, msg):
    pos = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [0, -1, 0]]
    if msg == "more than two":
        pos[2] = [0.5, 0.0, 1.0]
    n = 3 if msg == "do not exist" else 5
    with pytest.raises(ValueError, match=msg):
        sheet_from_triangles(pos[:n], tri)


@pytest.mark.parametrize(
    "kwargs,msg",
    [
        (dict(J=0.1, thickness=0.1), "exactly one"),
        (dict(), "exactly one"),
        (dict(k=-1.0, J=0.1), "k must be"),
        (dict(J=-0.1), "J must be"),
        (dict(thickness=-0.1), "thickness must be"),
        (dict(J=np.nan), "J must be"),
    ],
)
def test_bad_parameters_are_rejected(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        SheetCalculator(**kwargs)


def test_bad_potentials_and_positions_are_rejected():
    with pytest.raises(ValueError, match="xi"):
        RepulsivePotential((0, 0, 0), 1.0, xi=0.0)
    with pytest.raises(ValueError, match="xi"):
        RepulsivePotential((0, 0, 0), 1.0, xi=-1.0)
    with pytest.raises(ValueError, match="center"):
        RepulsivePotential((0, 0), 1.0)
    atoms = hexagonal_sheet(2)
    atoms.calc = SheetCalculator(J=0.1)
    for bad in (np.nan, np.inf):
        p = atoms.positions.copy()
        p[3, 1] = bad
        atoms.positions = p
        with pytest.raises(ValueError, match=r"NaN or inf at nodes \[3\]"):
            atoms.get_forces()
    with pytest.raises(ValueError, match="side"):
        hexagonal_sheet(0)
    with pytest.raises(ValueError, match="no sheet topology"):
        from ase import Atoms

        a = Atoms("H3", positions=np.eye(3))
        a.calc = SheetCalculator(J=0.1)
        a.get_potential_energy()


def test_wrong_sized_arrays_are_rejected():
    atoms = hexagonal_sheet(2)
    atoms.calc = SheetCalculator(k=np.ones(5), J=0.1)
    with pytest.raises(ValueError, match="k has 5 values"):
        atoms.get_forces()


def test_results_hold_ase_properties_only_and_the_hessian_is_one(small_loaded):
    """The calculator stays an ASE calculator: ``results`` keeps declared properties
    only (the energy split, node parts and term forces sit beside them and go with
    them), and the Hessian is the declared ``hessian`` property, cached until the
    positions move."""
    atoms = small_loaded
    calc = atoms.calc
    atoms.get_potential_energies()
    split = calc.get_energy_split(atoms)
    H = calc.get_property("hessian", atoms)
    assert set(calc.results) <= set(calc.implemented_properties)
    assert {"energy", "forces", "energies", "hessian"} <= set(calc.results)
    assert calc.get_hessian(atoms) is H  # cached, not rebuilt
    assert H.shape == (3 * len(atoms),) * 2 and abs(H - H.T).max() < 1e-12
    assert sum(split.values()) == pytest.approx(atoms.get_potential_energy(), rel=1e-14)
    atoms.positions = atoms.positions + 1e-3
    assert calc.get_hessian(atoms) is not H  # a new state, a new Hessian
    calc.reset()
    assert calc.results == {} and calc._extra == {}


def _pattern_by_entries(topo):
    """The Hessian pattern the slow way: every block entry's row-major key, sorted."""
    n3 = 3 * topo.n_nodes
    pairs = []
    for p, q in [(topo.bonds[:, [0, 0, 1, 1]].ravel(), topo.bonds[:, [0, 1, 0, 1]].ravel()),
                 (np.repeat(topo.hinges, 4, axis=1).ravel(), np.tile(topo.hinges, (1, 4)).ravel()),
                 (np.arange(topo.n_nodes), np.arange(topo.n_nodes))]:
        r = np.arange(3)
        rows = 3 * p[:, None, None] + r[None, :, None]
        cols = 3 * q[:, None, None] + r[None, None, :]
        pairs.append((rows * n3 + cols).reshape(len(p), 9))
    keys, slots = np.unique(np.concatenate([k.ravel() for k in pairs]), return_inverse=True)
    sizes = np.cumsum([k.size for k in pairs])[:-1]
    return keys // n3, keys % n3, [s.reshape(-1, 9) for s in np.split(slots.ravel(), sizes)]


@pytest.mark.parametrize("graded", [False, True], ids=["hexagon", "refined disc"])
def test_the_block_wise_hessian_pattern_is_the_entry_wise_one(graded):
    """build_pattern lays the CSR out block by block; it must be exactly the row-major
    pattern of every entry's key sorted, slots included (a hexagon, and a sheet with a
    red-green refined disc: irregular degrees)."""
    from ase_sheet.bonded.pattern import build_pattern
    from ase_sheet.mesh.refinement import refine

    sheet = hexagonal_sheet(8)
    if graded:
        sheet = refine(sheet, lambda c: np.linalg.norm(c - [2.0, 0.0], axis=1) < 3.0)
    topo = Topology.from_atoms(sheet)
    pat = build_pattern(topo)
    rows, cols, (bs, hs, ns) = _pattern_by_entries(topo)
    got_rows = np.repeat(np.arange(pat.shape[0]), np.diff(pat.indptr))
    np.testing.assert_array_equal(got_rows, rows)
    np.testing.assert_array_equal(pat.indices, cols)
    for got, want in [(pat.bond_slots, bs), (pat.hinge_slots, hs), (pat.node_slots, ns)]:
        np.testing.assert_array_equal(got, want)
