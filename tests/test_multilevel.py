"""The multilevel cold start: coarser similar scenes, prolongation, the fallback."""

import numpy as np
import pytest

from ase_sheet.relaxation import relax
from ase_sheet.scenes import multilevel
from ase_sheet.scenes.crescent import CrescentScene, restrict
from ase_sheet.scenes.crescent import levels as crescent_levels
from ase_sheet.scenes.crescent import scene as crescent_scene
from ase_sheet.scenes.multilevel import levels_of, multilevel_start


def test_the_coarser_crescent_halves_every_length_and_refuses_what_escapes():
    fine = CrescentScene.create()  # the standard scene
    c = fine.coarser()
    assert (c.side, c.thickness, c.separation, c.xi, c.k) == (30, 0.051, 15.0, 0.5, 1.0)
    assert c.amplitude == pytest.approx(1.0 / 256, rel=1e-15)
    # the tip disc at the fine spacing (ADAPT_RADIUS S), then the similar scene uniform
    assert (c.tip_radius, c.tip_levels, c.tip_x0) == (10.0, 1, pytest.approx(10.95))
    assert c.coarser() == c.replace(tip_radius=0.0)
    assert c.coarser().coarser() is None  # xi would be 0.25 a: the sheet slipped past
    assert CrescentScene.create(side=61, separation=30).coarser() is None  # odd side
    assert CrescentScene.create(side=40).coarser() is None  # side 20 < MIN_COARSE_SIDE
    assert CrescentScene.create(side=80, span=30.0).coarser().span == 15.0
    # a disc that would leave the coarse sheet (S = 41: x 15.0 + r 13.7 > 25.0): none
    assert CrescentScene.create(separation=41.0).coarser().tip_radius == 0.0
    with pytest.raises(ValueError, match="offers 2 coarser level"):
        levels_of(fine, 3)
    assert len(levels_of(fine, 4, at_most=True)) == 3
    with pytest.raises(ValueError, match="levels must be"):
        levels_of(fine, -1)


def _smooth(atoms, lift):
    """A smooth, doubly curved shape held ``lift`` a above the centres' plane (in the
    scene's own lattice units)."""
    p = atoms.positions
    r2 = (p[:, 0] ** 2 + p[:, 1] ** 2) / (len(atoms) ** 0.5) ** 2
    p[:, 2] = lift + 0.8 * np.sin(3.0 * r2) * (len(atoms) ** 0.5 / 105.0)
    atoms.positions = p
    return atoms


def test_the_coarser_scene_has_a_quarter_of_every_energy_of_the_same_shape():
    """The similarity the multilevel start rests on: the same physical shape on the
    coarser scene (the fine state restricted) has a quarter of each energy.  Negative
    control: the lattice check's A * 512^-1 per halving (fixed xi) halves the
    potential's share instead."""
    fine = CrescentScene.create()
    fa = _smooth(fine.build(), lift=4.0)
    coarse = fine.coarser().coarser()  # the similar scene, uniform
    ca = coarse.build()
    ca.positions = restrict(fa.positions, fine.side)
    ef, ec = fa.calc.get_energy_split(fa), ca.calc.get_energy_split(ca)
    for term in ("stretching", "bending", "potential"):
        assert ef[term] > 0
        assert ec[term] / ef[term] == pytest.approx(0.25, rel=0.01), term
    other = coarse.replace(amplitude=fine.amplitude / 512, xi=fine.xi).build()
    other.positions = ca.positions
    ratio = other.calc.get_energy_split(other)["potential"] / ef["potential"]
    assert ratio == pytest.approx(0.125, rel=0.05)


def test_prolong_keeps_the_coarse_nodes_and_the_pin():
    fine = CrescentScene.create()
    coarse = fine.coarser().coarser()
    for pin in (True, False):
        ca = coarse.build(pin=pin)
        fa = fine.prolong(ca)
        assert len(fa) == len(fine.build())
        mirror = fa.constraints[0]
        assert (mirror.pin is not None) == pin
        back = restrict(fa.positions, fine.side)
        assert np.abs(back - ca.positions).max() < 1e-12
        assert fa.info["crescent"]["side"] == 60  # the fine scene's record


def test_a_coarse_state_that_fails_its_check_falls_back_to_the_cold_start(monkeypatch):
    """Negative control of the driver: the small scene's coarser level (side 10, below
    MIN_COARSE_SIDE, allowed here) escapes its potentials; the start must then be the
    fine scene's own cone, not the escaped shape."""
    monkeypatch.setattr(crescent_levels, "MIN_COARSE_SIDE", 10)
    scene = CrescentScene.create(side=20, separation=10.0, amplitude=0.003)
    atoms, report = multilevel_start(scene, 2)  # side 10 first: it escapes, so it ends there
    assert len(report) == 1 and report[0]["nodes"] == 331
    assert not report[0]["ok"] and report[0]["dropped"]
    assert "escaped" in report[0]["check"]
    assert np.array_equal(atoms.positions, scene.build().positions)
    same, none = multilevel_start(scene, 0)
    assert none == [] and np.array_equal(same.positions, atoms.positions)


def test_coarse_levels_relax_with_the_generic_and_the_scene_options(monkeypatch):
    """Every coarse level gets multilevel.COARSE_OPTIONS (the shift bound) and the
    scene's own coarse_options (the crescent: no refactorisation on a poor step); the
    scene's own level is not relaxed here at all."""
    monkeypatch.setattr(crescent_levels, "MIN_COARSE_SIDE", 10)
    seen = []

    def recording(atoms, **kw):
        seen.append(kw)
        return relax(atoms, **kw)

    monkeypatch.setattr(multilevel, "relax", recording)
    scene = CrescentScene.create(side=20, separation=10.0, amplitude=0.003)
    multilevel_start(scene, 1)
    assert len(seen) == 1
    assert seen[0]["shift_bound"] is True and seen[0]["refactor_on_poor_step"] is False


def test_the_cli_refuses_more_levels_than_the_scene_offers(capsys, tmp_path, monkeypatch):
    from ase_sheet.cli import main

    monkeypatch.chdir(tmp_path)  # not beside a crescent.traj of the README's main job
    assert main(["crescent", "--side", "60", "--coarse-levels", "3", "--quiet"]) == 2
    assert "--coarse-levels" in capsys.readouterr().err


def test_interpolate_is_exact_for_linear_fields_and_second_order_otherwise():
    from ase_sheet import meshes
    from ase_sheet.mesh.lattice import Topology

    coarse, fine = meshes.disc(10, 1.0), meshes.disc(10, 0.5)
    tri = Topology.from_atoms(coarse).triangles
    x, y = coarse.positions[:, 0], coarse.positions[:, 1]
    fx, fy = fine.positions[:, 0], fine.positions[:, 1]
    linear = np.c_[x, y, 0.3 * x - 0.2 * y + 1.0]
    out = meshes.interpolate(coarse.positions, tri, linear, fine.positions)
    assert np.abs(out - np.c_[fx, fy, 0.3 * fx - 0.2 * fy + 1.0]).max() < 1e-12
    # a quadratic is not reproduced (negative control) but, inside the coarse disc, its
    # error is set by the coarse spacing: |f''| a^2 / 8 at most, 0.1 / 8 here; beyond
    # the coarse disc's edge it is extrapolated
    quad = meshes.interpolate(coarse.positions, tri, (0.05 * x**2)[:, None], fine.positions)
    err = np.abs(quad[:, 0] - 0.05 * fx**2)
    inside = np.hypot(fx, fy) < 9.0
    assert 1e-3 < err[inside].max() <= 0.1 / 8 + 1e-12
    assert err.max() < 0.1


def test_quadratic_interpolation_is_exact_for_quadratics_and_third_order_otherwise():
    """order 2 reproduces any quadratic (where order 1 errs by 1e-2, the control) and
    keeps a node's own value; a cubic's error falls about 8x per halved spacing."""
    from ase_sheet import meshes
    from ase_sheet.mesh.lattice import Topology

    fine = meshes.disc(10, 0.5)
    fx, fy = fine.positions[:, 0], fine.positions[:, 1]

    def quad(x, y):
        return np.c_[0.05 * x**2 - 0.03 * x * y + 0.02 * y**2 + 0.3 * x + 1.0, x, y]

    errs = []
    for spacing in (1.0, 0.5):
        coarse = meshes.disc(10, spacing)
        tri = Topology.from_atoms(coarse).triangles
        x, y = coarse.positions[:, 0], coarse.positions[:, 1]
        at = meshes.disc(10, spacing / 2).positions
        if spacing == 1.0:
            out = meshes.interpolate(coarse.positions, tri, quad(x, y), fine.positions,
                                     order=2)
            assert np.abs(out - quad(fx, fy)).max() < 1e-11
            lin = meshes.interpolate(coarse.positions, tri, quad(x, y), fine.positions)
            assert np.abs(lin - quad(fx, fy)).max() > 1e-2
            noisy = quad(x, y) + np.random.default_rng(0).normal(size=(len(x), 3))
            back = meshes.interpolate(coarse.positions, tri, noisy, coarse.positions,
                                      order=2)
            assert np.array_equal(back, noisy)
        cubic = (0.01 * x**3)[:, None]
        out = meshes.interpolate(coarse.positions, tri, cubic, at, order=2)
        inside = np.hypot(at[:, 0], at[:, 1]) < 8.0
        errs.append(np.abs(out[inside, 0] - 0.01 * at[inside, 0] ** 3).max())
    assert 5.0 < errs[0] / errs[1] < 12.0
    with pytest.raises(ValueError, match="order"):
        meshes.interpolate(coarse.positions, tri, cubic, at, order=3)


def test_the_dcone_coarser_doubles_the_spacing_and_prolongs_a_symmetric_state():
    from ase_sheet.scenes import DConeScene

    scene = DConeScene.create(radius=8.0, support=5.0, spacing=0.25)
    assert scene.coarser().spacing == 0.5 and scene.coarser().coarser().spacing == 1.0
    assert scene.coarser().coarser().coarser() is None  # spacing 2 > the tube (1 a)
    coarse = scene.coarser().build()
    coarse.positions[:, 2] += 0.1 * np.cos(coarse.positions[:, 0])  # y-symmetric change
    fine = scene.prolong(coarse)
    assert len(fine) == len(scene.mesh)
    p = fine.positions
    assert p[scene.centre(), 2] == -scene.depth
    # mirror images of each other: the same z (the constraint's pairs)
    mirror = fine.constraints[0]
    assert np.abs(p[mirror.pairs[:, 0], 2] - p[mirror.pairs[:, 1], 2]).max() < 1e-12


def test_a_study_cold_start_whose_fine_state_fails_the_check_starts_again(monkeypatch):
    """The studies' cold start: a state reached from a coarser level that fails the
    scene's check is not kept; the scene's own start decides (here the coarse start is
    replaced by a flat sheet 10 a above the centres, which stays there, escaped)."""
    from ase_sheet.studies import chain as series_module
    from ase_sheet.studies.series import Series

    def fake(scene, levels, start=None, **_):
        atoms = scene.build()
        atoms.positions[:, 2] = 10.0
        return atoms, [{"level": 1, "ok": True, "nodes": 0, "wall_time": 0.0}]

    monkeypatch.setattr(multilevel, "multilevel_start", fake)
    monkeypatch.setattr(crescent_scene.CrescentScene, "coarse_levels", 1)
    monkeypatch.setattr(crescent_levels, "MIN_COARSE_SIDE", 10)
    s = Series("cold", [{"thickness": 0.102}], scene="crescent",
               fixed={"side": 20, "separation": 10.0, "amplitude": 0.003})
    atoms, rec = series_module._cold(s, {"thickness": 0.102})
    assert "failure" not in rec and rec["converged"]
    assert "escaped" in rec["coarse_levels"][0]["fine_check"]
    assert CrescentScene.create(**SMALL_KW).check(atoms).ok


SMALL_KW = {"side": 20, "separation": 10.0, "amplitude": 0.003}


def test_the_cli_relaxes_from_the_start_state_when_the_coarse_path_fails_the_check(
        monkeypatch, tmp_path, capsys):
    """``ase-sheet <scene>``: a state reached from a coarser level that fails the check
    is relaxed again from the start state, and the output says so."""
    import json

    from ase_sheet import cli

    def fake(scene, levels, start=None, **_):
        atoms = scene.build()
        atoms.positions[:, 2] = 10.0  # stays clear of the centres: escaped
        return atoms, [{"level": 1, "ok": True, "nodes": 0, "wall_time": 0.0}]

    monkeypatch.setattr(multilevel, "multilevel_start", fake)
    out = tmp_path / "c.traj"
    args = ["crescent", "--side", "20", "--separation", "10", "--amplitude", "0.003",
            "--coarse-levels", "0", "-o", str(out), "--quiet"]
    assert cli.main(args) == 0
    text = capsys.readouterr().out
    assert "crescent found" in text and "relaxed from the start state" in text
    summary = json.loads(out.with_suffix(".json").read_text())
    assert "escaped" in summary["coarse_levels"][0]["fine_check"]


def test_a_resolved_crescent_state_is_prolonged_quadratically_an_unresolved_one_linearly():
    """CrescentScene.prolong between uniform sheets: a state whose lattice resolves its
    curvature (a smooth quadratic bowl: its profile's 'width' 1/|C| hundreds of
    spacings) is carried over by the quadratic, exactly, images mirroring their
    masters; a crease (0.67 spacings wide, under three) keeps the linear midpoints
    (the path of the cold starts of dc71903, whose side-30 level is 2.8 wide)."""
    from ase_sheet.constraints import MirrorSymmetry
    from ase_sheet.scenes.crescent import CrescentScene
    from ase_sheet.scenes.crescent.transfer import prolong

    fine = CrescentScene.create(side=120, thickness=0.204, separation=60.0,
                                amplitude=256.0, xi=2.0)
    coarse = fine.coarser().coarser()  # side 60, uniform
    atoms = coarse.build()
    x, y = atoms.positions[:, 0], atoms.positions[:, 1]
    bowl = 0.02 * (x**2 + y**2)  # curvature 0.04 / a
    atoms.positions[:, 2] = bowl
    out = fine.prolong(atoms)
    fx, fy = out.positions[:, 0], out.positions[:, 1]
    assert np.abs(out.positions[:, 2] - 2 * 0.02 * ((fx / 2) ** 2 + (fy / 2) ** 2)).max() < 1e-9
    mirror = next(c for c in out.constraints if isinstance(c, MirrorSymmetry))
    assert mirror.max_asymmetry(out) == 0.0
    crease = -2.0 * np.abs(x - 20.0)  # a kink along x = 20: curvature ~1/a there
    atoms.positions[:, 2] = crease
    out = fine.prolong(atoms)
    assert np.array_equal(out.positions, prolong(atoms.positions, coarse.side))


def test_a_coarse_state_with_its_tip_disc_carries_the_disc_onto_the_fine_lattice():
    """The standard scene's coarser level keeps its tip disc at the fine spacing: its
    disc nodes are fine nodes, so the prolonged sheet takes them bit for bit (lengths
    doubled), and a quadratic field everywhere (the fit is exact for quadratics).
    Control: a crease is exact at the disc's nodes only, not at the fine nodes the
    fit makes outside it."""
    fine = CrescentScene.create()
    coarse = fine.coarser()
    atoms = coarse.build()
    x, y = atoms.positions[:, 0], atoms.positions[:, 1]
    atoms.positions[:, 2] = 0.01 * (x**2 + 2 * y**2)
    out = fine.prolong(atoms)
    fx, fy = out.positions[:, 0], out.positions[:, 1]
    assert np.abs(out.positions[:, 2] - 2 * 0.01 * ((fx / 2) ** 2 + 2 * (fy / 2) ** 2)).max() < 1e-9
    atoms.positions[:, 2] = -np.abs(x - 11.0)  # a crease through the disc
    out = fine.prolong(atoms)
    # which fine nodes are coarse nodes doubled: match by the flat positions
    flat_c, flat_f = 2 * coarse.sheet().positions[:, :2], fine.sheet().positions[:, :2]
    key = {tuple(np.round(p, 6)): i for i, p in enumerate(flat_c)}
    shared = [(i, key[tuple(np.round(p, 6))]) for i, p in enumerate(flat_f)
              if tuple(np.round(p, 6)) in key]
    fi, ci = np.array(shared).T
    in_disc = np.hypot(flat_f[fi, 0] / 2 - coarse.tip_x0, flat_f[fi, 1] / 2) < coarse.tip_radius
    assert in_disc.sum() > 1000  # the disc's nodes are fine nodes
    assert np.array_equal(out.positions[fi], 2 * atoms.positions[ci])
    kink = np.abs(flat_f[:, 0] - 22.0) < 1.0
    made = np.setdiff1d(np.flatnonzero(kink), fi)
    assert len(made) > 0
    assert np.abs(out.positions[made, 2] + 2 * np.abs(flat_f[made, 0] / 2 - 11.0)).max() > 1e-3


def test_a_command_stops_where_the_coarse_level_escaped(monkeypatch, tmp_path, capsys):
    """``crescent --side 120`` alone ran 8 min after its coarse level had escaped in
    9.6 s, and escaped the same way.  The command now stops at the coarse level with
    the reason and the scaled scene to try; the library's cold start (the control,
    above) still falls back to the fine scene's own start."""
    from ase_sheet.cli import main
    from ase_sheet.scenes.multilevel import ColdStartStopped

    monkeypatch.setattr(crescent_levels, "MIN_COARSE_SIDE", 10)
    scene = CrescentScene.create(side=20, separation=10.0, amplitude=0.003)
    with pytest.raises(ColdStartStopped, match="escaped") as stopped:
        multilevel_start(scene, 2, stop_on_escape=True)
    assert stopped.value.report[0]["nodes"] == 331 and not stopped.value.check.branch
    out = tmp_path / "c.traj"
    code = main(["crescent", "--side", "20", "--separation", "10", "--amplitude", "0.003",
                 "--coarse-levels", "1", "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and "the cold start stopped at level 1 (" in err
    assert "nothing written" in err and "Traceback" not in err and not out.exists()
    assert "the standard scene scaled to side 20 (lengths x 0.3333" in err
