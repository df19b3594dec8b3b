"""Meshes cut from the triangular lattice, and their boundaries, on what geometry and
topology say they must be."""

import numpy as np
import pytest

from ase_sheet import SheetCalculator, hexagonal_sheet, sheet_from_triangles
from ase_sheet.mesh.lattice import Topology
from ase_sheet.mesh.shapes import annulus, boundary_edges, boundary_nodes, cut, disc, rectangle


def euler(atoms) -> int:
    """V - E + F: 1 for a disc-like sheet, 0 for one with a hole."""
    t = Topology.from_atoms(atoms)
    return t.n_nodes - t.n_bonds + len(t.triangles)


def lattice_points(radius_in, radius_out, spacing=1.0):
    """Independent count of triangular-lattice points with r in [in, out]."""
    n = int(radius_out / spacing) + 3
    i, j = np.meshgrid(np.arange(-2 * n, 2 * n + 1), np.arange(-2 * n, 2 * n + 1))
    x, y = spacing * (i + j / 2), spacing * j * np.sqrt(3) / 2
    r = np.hypot(x, y)
    return int(((r >= radius_in - 1e-9) & (r <= radius_out + 1e-9)).sum())


@pytest.mark.parametrize("radius,spacing", [(6.0, 1.0), (10.5, 1.0), (5.0, 0.5)])
def test_disc(radius, spacing):
    a = disc(radius, spacing)
    r = np.linalg.norm(a.positions[:, :2], axis=1)
    assert len(a) == lattice_points(0, radius, spacing) and r.max() <= radius + 1e-9
    assert euler(a) == 1
    rim = boundary_nodes(a)
    assert r[rim].min() > radius - 2 * spacing  # the boundary is the rim
    area = len(Topology.from_atoms(a).triangles) * np.sqrt(3) / 4 * spacing**2
    assert area == pytest.approx(np.pi * radius**2, rel=4 * spacing / radius)


def test_annulus_has_one_hole_and_two_rims():
    a = annulus(4.0, 9.0)
    r = np.linalg.norm(a.positions[:, :2], axis=1)
    assert len(a) == lattice_points(4.0, 9.0) and r.min() >= 4.0 - 1e-9
    assert euler(a) == 0
    rim = r[boundary_nodes(a)]
    assert (rim < 5.0).any() and (rim > 8.0).any() and not ((rim > 5.0) & (rim < 8.0)).any()
    with pytest.raises(ValueError, match="two spacings"):
        annulus(4.0, 5.0)


def test_rectangle_and_boundary_of_a_hexagon():
    a = rectangle(12.0, 5.0)
    p = a.positions
    assert np.abs(p[:, 0]).max() <= 6.0 and np.abs(p[:, 1]).max() <= 2.5 + 1e-9
    assert np.ptp(p[:, 0]) >= 11.0 and euler(a) == 1
    hexa = hexagonal_sheet(5)
    assert len(boundary_nodes(hexa)) == 6 * 5 and len(boundary_edges(hexa)) == 6 * 5
    with pytest.raises(ValueError, match="positive length"):
        rectangle(-1.0, 3.0)
    with pytest.raises(ValueError, match="nothing left"):
        cut(hexa, np.zeros(len(hexa), dtype=bool))


def test_thickness_is_refused_on_a_mesh_that_is_not_equilateral():
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [1, 2, 0]], dtype=float)
    atoms = sheet_from_triangles(pos, [[0, 1, 2], [1, 3, 2]])
    atoms.calc = SheetCalculator(thickness=0.1)
    with pytest.raises(ValueError, match="equilateral"):
        atoms.get_potential_energy()
    atoms.calc = SheetCalculator(J=1e-3)  # per-hinge J is the user's to choose
    assert atoms.get_potential_energy() == pytest.approx(0.0, abs=1e-25)  # flat, at rest
    sheet = disc(4.0)  # cut from the lattice: equilateral, thickness is fine
    sheet.calc = SheetCalculator(thickness=0.1)
    assert sheet.get_potential_energy() == pytest.approx(0.0, abs=1e-25)


def test_fields_and_their_export_on_a_bent_disc(tmp_path):
    """A disc bent onto a cylinder of radius R: mean curvature 1/(2R) and Gaussian 0
    inside, bending density ~ kappa/(2R^2) (kappa = sqrt(3) J/2; the lattice's value at
    this fine a/R), node areas summing to the rest area; written as .vtu and read back."""
    meshio = pytest.importorskip("meshio")
    from ase_sheet.analysis.fields import node_areas, sheet_fields, write_fields

    R = 30.0
    atoms = disc(8.0)
    x = atoms.positions[:, 0].copy()
    atoms.positions[:, 0] = R * np.sin(x / R)
    atoms.positions[:, 2] = R * (1 - np.cos(x / R))
    J = 0.01
    atoms.calc = SheetCalculator(J=J)
    area = node_areas(atoms)
    n_tri = len(Topology.from_atoms(atoms).triangles)
    assert area.sum() == pytest.approx(n_tri * np.sqrt(3) / 4, rel=1e-12)
    point, cell = sheet_fields(atoms)
    ok = np.isfinite(cell["mean_curvature"])
    assert ok.sum() > 100
    np.testing.assert_allclose(cell["mean_curvature"][ok], 1 / (2 * R), rtol=1e-3)
    assert np.abs(cell["gaussian_curvature"][ok]).max() < 1e-6
    inner = np.linalg.norm(atoms.positions[:, :2], axis=1) < 5.0  # full hinge stars
    kappa = np.sqrt(3) * J / 2
    np.testing.assert_allclose(point["bending_density"][inner], kappa / (2 * R**2), rtol=0.05)
    out = write_fields(tmp_path / "disc.vtu", atoms)
    back = meshio.read(out)
    assert len(back.points) == len(atoms)
    np.testing.assert_allclose(back.point_data["bending_energy"], point["bending_energy"])
    np.testing.assert_allclose(back.cell_data["k1"][0], cell["k1"])


def test_cli_export_writes_a_vtu_of_the_small_crescent(small_crescent_run, tmp_path, capsys):
    meshio = pytest.importorskip("meshio")
    from ase_sheet.cli import main

    out = tmp_path / "c.vtu"
    assert main(["export", str(small_crescent_run[0]), str(out)]) == 0
    mesh = meshio.read(out)
    assert {"stretching_density", "bending_density", "displacement"} <= set(mesh.point_data)
    assert np.nanmax(np.abs(mesh.cell_data["mean_curvature"][0])) > 0.05  # the tip
    # the hexagon keeps its rest state: the displacement is the state's own shape
    from ase_sheet.analysis.state import load_state
    from ase_sheet.mesh.lattice import rest_positions

    state = load_state(small_crescent_run[0])
    np.testing.assert_allclose(mesh.point_data["displacement"],
                               state.positions - rest_positions(state.info["ase_sheet"]))
    assert {"stress_1", "stress_2", "strain_xx", "moment_1"} <= set(mesh.cell_data)
    assert np.nanmax(mesh.cell_data["stress_1"][0]) > 0  # stretched somewhere
    assert main(["export", str(tmp_path / "missing.traj"), str(out)]) == 2


def test_band_energies_and_a_line_profile_on_a_bent_disc():
    """On a disc bent onto a cylinder of radius R: the bands' sums add up to the totals,
    bending lives where the sheet is curved (all of it here) in proportion to area, and
    the height along y = 0 is R (1 - cos(x / R))."""
    from ase_sheet.analysis.fields import band_energies, line_profile

    R = 20.0
    atoms = disc(8.0)
    x = atoms.positions[:, 0].copy()
    atoms.positions[:, 0] = R * np.sin(x / R)
    atoms.positions[:, 2] = R * (1 - np.cos(x / R))
    atoms.calc = SheetCalculator(thickness=0.2)
    r = np.linalg.norm(atoms.positions[:, :2], axis=1)
    bands = band_energies(atoms, r, [0.0, 2.0, 4.0, 6.0, 8.5])
    split = atoms.calc.get_energy_split(atoms)
    assert bands["bending"].sum() == pytest.approx(split["bending"], rel=1e-12)
    assert bands["nodes"].sum() == len(atoms)
    per_node = bands["bending"][:3] / bands["nodes"][:3]  # inner bands: full hinge stars
    np.testing.assert_allclose(per_node, per_node.mean(), rtol=0.05)
    s, z = line_profile(atoms, atoms.positions[:, 2], (-7.0, 0.0), (7.0, 0.0), width=0.1)
    assert len(s) >= 13
    np.testing.assert_allclose(z, R * (1 - np.cos(np.arcsin((s - 7.0) / R))), atol=1e-9)
    with pytest.raises(ValueError, match="increasing"):
        band_energies(atoms, r, [1.0, 1.0])


def test_boat_is_a_sheet_with_two_cone_points_and_relaxes_to_a_ridge():
    """Lobkovsky's boat: two 60-degree wedges cut and joined give a disc-like sheet
    (Euler 1) whose only interior nodes with five triangles are the two apexes, every
    bond at the lattice length; relaxed, its stretching gathers on the ridge between
    the apexes (Lobkovsky et al. 1995)."""
    from ase_sheet.mesh.shapes import boat
    from ase_sheet.relaxation import relax

    sheet = boat(24.0, 12.0, 8.0)
    topo = Topology.from_atoms(sheet)
    assert euler(sheet) == 1
    assert np.all(topo.rest_lengths == 1.0)
    degree = np.bincount(topo.triangles.ravel(), minlength=len(sheet))
    interior = np.setdiff1d(np.arange(len(sheet)), boundary_nodes(sheet))
    apexes = interior[degree[interior] == 5]
    half = 2 * np.sqrt(3)  # 8 a rounded to the lattice: 2 x 2 sqrt(3)
    np.testing.assert_allclose(np.sort(sheet.positions[apexes, 0]), [-half, half], atol=1e-12)
    assert np.all(degree[interior] >= 5) and len(apexes) == 2
    sheet.calc = SheetCalculator(thickness=0.1)
    r = relax(sheet, fmax=1e-8, log=None)
    assert r.converged
    stretch = sheet.calc.get_node_energies(sheet)["stretching"]
    top = sheet.positions[np.argsort(stretch)[-4:]]
    # along the ridge: within the apexes, near the ridge line, far from the rim
    flat = boat(24.0, 12.0, 8.0).positions  # the same node order, start positions
    ridge = (np.abs(flat[:, 0]) <= half + 1.0) & (np.abs(flat[:, 1]) <= 1.0)
    assert ridge[np.argsort(stretch)[-4:]].all(), top
    with pytest.raises(ValueError, match="apex"):
        boat(24.0, 12.0, 1.0)


def test_analyze_measures_a_sheet_without_a_scene_generically(tmp_path, capsys):
    """A sheet built by hand (a disc under gravity on a wall, no scene record): `analyze`
    reports its convergence and energies instead of failing inside crescent code (it
    raised 'rest positions are kept for hexagonal sheets only' before scenes)."""
    import json

    from ase.constraints import FixAtoms

    from ase_sheet import BodyForce, PlaneWall, SheetCalculator, meshes, relax
    from ase_sheet.cli import main

    atoms = meshes.disc(5.0)
    atoms.set_constraint(FixAtoms(indices=meshes.boundary_nodes(atoms)))
    atoms.calc = SheetCalculator(thickness=0.5, potentials=[
        BodyForce((0, 0, -1e-3)), PlaneWall((0, 0, -0.2), (0, 0, 1), stiffness=5.0)])
    path = tmp_path / "disc.traj"
    assert relax(atoms, fmax=1e-9, trajectory=str(path), log=None).converged
    assert main(["analyze", str(path)]) == 0
    out = capsys.readouterr().out
    assert "generic measurements only" in out and "converged" in out
    got = json.loads((tmp_path / "disc_analysis.json").read_text())
    assert got["flags"]["converged"] and got["state"]["energy_split"]["potential"] < 0


def _radii(atoms):
    r = np.hypot(atoms.positions[:, 0], atoms.positions[:, 1])
    return r, r[boundary_nodes(atoms)]


@pytest.mark.parametrize("radius, spacing", [(100.0, 1.0), (100.0, 2.0), (25.0, 0.25),
                                             (30.0, 1.0), (13.0, 0.5)])
def test_a_disc_is_a_disc_at_any_size_and_spacing(radius, spacing):
    """Its rim lies within one spacing of R and it holds the nodes of its area (the
    lattice's sqrt3/2 a^2 per node, up to a boundary term of a ring one spacing wide).
    Before the fix, disc(30) was a hexagon of inradius 27.7 with 3085 nodes."""
    d = disc(radius, spacing)
    _, rim = _radii(d)
    assert rim.max() <= radius + 1e-9 and rim.min() >= radius - spacing
    area_nodes = np.pi * radius**2 / (np.sqrt(3) / 2 * spacing**2)
    ring_nodes = 2 * np.pi * radius / spacing  # a boundary term: one ring of nodes
    assert abs(len(d) - area_nodes) <= ring_nodes


def test_an_annulus_is_an_annulus_at_any_size():
    a = annulus(40.0, 100.0, 1.0)
    r, rim = _radii(a)
    outer, inner = rim[rim > 70], rim[rim < 70]
    assert outer.max() <= 100 + 1e-9 and outer.min() >= 99.0
    assert inner.min() >= 40 - 1e-9 and inner.max() <= 41.0
    area_nodes = np.pi * (100**2 - 40**2) / (np.sqrt(3) / 2)
    assert abs(len(a) - area_nodes) <= 2 * np.pi * (100 + 40)


def test_peak_position_on_any_spacing():
    """The vertex of the parabola through three unevenly spaced samples of a parabola is
    its peak; samples that do not curve down give the middle point."""
    from ase_sheet.analysis.fields import peak_position

    x = np.array([-0.5, 0.1, 1.3])
    assert peak_position(x, -(x - 0.3) ** 2) == pytest.approx(0.3, abs=1e-12)
    assert peak_position(x, (x - 0.3) ** 2) == 0.1


@pytest.mark.parametrize("half", [(30, 5), (5, 30), (3.65, 1.55), (1, 1)])
def test_a_box_is_the_same_sheet_as_the_box_cut_from_a_hexagon(half):
    """lattice_box builds at the box's own size what cutting it from a hexagon as wide
    as its diagonal gave: the same nodes, order and triangles."""
    from ase_sheet.mesh.lattice import lattice_box
    from ase_sheet.mesh.shapes import cut

    pos, tri = lattice_box(*half)
    hexa = hexagonal_sheet(int(np.ceil(np.hypot(*half) / (np.sqrt(3) / 2))) + 2)
    p = hexa.positions
    inside = (np.abs(p[:, 0]) <= half[0] + 1e-9) & (np.abs(p[:, 1]) <= half[1] + 1e-9)
    ref = cut(hexa, inside)
    used = np.unique(tri)
    new = -np.ones(len(pos), dtype=np.int64)
    new[used] = np.arange(len(used))
    assert np.array_equal(pos[used], ref.positions)
    assert np.array_equal(new[tri], Topology.from_atoms(ref).triangles)


def test_a_long_strip_is_built_at_its_own_size():
    """rectangle(2000, 10) was refused as needing 29.9 GiB (cut from a hexagon of side
    2300); rectangle(400, 10) took 14.5 s and 0.85 GiB."""
    strip = rectangle(2000, 10)
    assert len(strip) == 22005
    x, y = strip.positions[:, 0], strip.positions[:, 1]
    assert x.min() == -1000 and x.max() == 1000 and np.abs(y).max() <= 5
