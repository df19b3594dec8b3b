"""The crescent on a graded sheet (issue 14): the scene's tip disc, its levels, its
potentials per area, its measurements, its stored form."""

import numpy as np
import pytest
from ase.io import read, write

from ase_sheet.analysis.state import load_state
from ase_sheet.mesh.refinement import local_spacing
from ase_sheet.relaxation import relax
from ase_sheet.scenes import ParameterError
from ase_sheet.scenes.base import scene_of
from ase_sheet.scenes.crescent import CrescentScene
from ase_sheet.scenes.crescent.measure import top_share, x_mirror_nodes


@pytest.fixture(scope="module")
def graded_small(_small_relaxed_state, tmp_path_factory):
    """The small scene with its tip disc (r 4 a about x = 0.73 S) at a/2, relaxed from
    the test run's uniform state, written to and read back from a .traj."""
    atoms = load_state(_small_relaxed_state[0])
    scene = scene_of(atoms).replace(tip_radius=4.0)
    graded = scene.prolong(atoms)
    res = relax(graded, fmax=1e-9, prelude=None, log=None)
    path = tmp_path_factory.mktemp("graded") / "g.traj"
    write(path, graded)
    return scene, graded, res, path


def test_the_graded_small_scene_relaxes_from_the_uniform_one_to_a_crescent(graded_small):
    scene, atoms, res, _ = graded_small
    assert res.converged and res.steps < 60  # 15 measured
    assert len(atoms) > 1261  # side 20's nodes, plus the disc's
    assert scene.check(atoms).ok
    m = scene.measure(atoms)
    assert "measurement_error" not in m["flags"] and scene.ok(m)
    # the tip lies in the disc, resolved by its a/2 triangles
    assert abs(m["width"]["tip_x"] - scene.tip_x0) < scene.tip_radius
    assert m["flags"]["lattice_resolved"]


def test_prolongation_onto_the_graded_sheet_is_quadratic_and_symmetric(
        _small_relaxed_state, graded_small):
    """The uniform state carried onto the graded sheet: the nodes both sheets share keep
    their positions, images mirror their masters exactly, and the start's energy lies
    above the relaxed graded state's by a fraction of a linear start's excess (0.26
    measured; Newton 8 steps against 15)."""
    from ase_sheet.constraints import MirrorSymmetry
    from ase_sheet.mesh.lattice import Topology
    from ase_sheet.mesh.shapes import interpolate

    uniform = load_state(_small_relaxed_state[0])
    scene, relaxed, _, _ = graded_small
    start = scene.prolong(uniform)
    from scipy.spatial import cKDTree

    d, shared = cKDTree(scene.sheet().positions).query(scene_of(uniform).sheet().positions)
    assert d.max() < 1e-9  # every uniform node is a node of the graded sheet
    assert np.array_equal(start.positions[shared], uniform.positions)
    mirror = next(c for c in start.constraints if isinstance(c, MirrorSymmetry))
    assert mirror.max_asymmetry(start) == 0.0
    flat = scene_of(uniform).sheet()
    linear = start.copy()
    scene.apply(linear)
    linear.set_positions(interpolate(flat.positions, Topology.from_atoms(flat).triangles,
                                     uniform.positions, scene.sheet().positions))
    e = relaxed.get_potential_energy()
    assert start.get_potential_energy() - e < 0.5 * (linear.get_potential_energy() - e)


def test_a_graded_state_comes_back_from_its_trajectory(graded_small):
    scene, atoms, _, path = graded_small
    back = load_state(read(path))
    assert scene_of(back) == scene and scene_of(back).coarse_levels == scene.coarse_levels
    assert back.get_potential_energy() == atoms.get_potential_energy()
    assert np.array_equal(back.get_forces(), atoms.get_forces())


def test_uniform_scenes_keep_their_stored_form_and_levels():
    """Stored crescent states predate the tip disc: a uniform scene writes exactly the
    keys it wrote before.  Its cold start has two coarser levels (side 30 with the tip
    disc at a, then side 30 uniform); the side-120 similar scene four; a graded scene
    the uniform sheet first."""
    from ase_sheet.scenes.multilevel import levels_of

    def offered(scene):
        return len(levels_of(scene, scene.coarse_levels, at_most=True)) - 1

    uniform = CrescentScene.create()
    assert set(uniform.todict()) == {"side", "thickness", "separation", "amplitude", "xi",
                                     "k", "J"}
    assert offered(uniform) == 2
    assert offered(uniform.replace(side=120, thickness=0.204, separation=60.0,
                                   amplitude=256.0, xi=2.0)) == 4
    graded = uniform.replace(tip_radius=10.0)
    assert graded.coarser() == uniform and offered(graded) == 3
    assert {"tip_radius", "tip_levels"} <= set(graded.todict())


@pytest.mark.parametrize("kwargs, name", [
    ({"tip_radius": 40.0}, "tip_radius"),  # beyond the sheet
    ({"tip_radius": 6.0, "tip_levels": 3}, "tip_levels"),  # innermost 1.5 a
    ({"tip_radius": 6.0, "tip_levels": 1.5}, "tip_levels"),
    ({"tip_radius": 6.0, "tip_levels": 2, "tip_inner": 7.0}, "tip_inner"),  # outside
    ({"tip_radius": 6.0, "tip_levels": 2, "tip_inner": 1.0}, "tip_inner"),  # under 2 a
    ({"tip_inner": 5.0}, "tip_inner"),  # no disc
])
def test_a_tip_disc_that_cannot_be_built_is_refused_naming_its_parameter(kwargs, name):
    with pytest.raises(ParameterError) as err:
        CrescentScene.create(**kwargs)
    assert err.value.parameter == name


def test_the_levels_radii_halve_or_run_evenly_to_tip_inner():
    """Halving by default (the published graded states' sheets); with ``tip_inner`` the
    radii run evenly from tip_radius to it, and the sheet is refined accordingly: the
    finest spacing reaches out to the innermost radius and no further."""
    scene = CrescentScene.create(side=20, separation=10.0, tip_radius=8.0, tip_levels=3)
    assert scene.tip_radii == (8.0, 4.0, 2.0)
    even = scene.replace(tip_inner=6.0)
    assert even.tip_radii == (8.0, 7.0, 6.0)
    assert "tip_inner" not in scene.todict() and even.todict()["tip_inner"] == 6.0
    for sc in (scene, even):
        flat = sc.sheet()
        fine = local_spacing(flat) < 0.126
        r = np.hypot(flat.positions[fine, 0] - sc.tip_x0, flat.positions[fine, 1])
        assert sc.tip_radii[-1] - 0.5 < r.max() < sc.tip_radii[-1] + 0.5
    assert CrescentScene.create(side=20, separation=10.0).tip_radii == ()


def test_the_mirror_map_of_a_graded_sheet():
    """x -> -x images by flat position: an involution where it exists; the tip disc on
    one side leaves its new nodes without one (-1); a uniform sheet pairs every node."""
    atoms = CrescentScene.create(side=20, separation=10.0, tip_radius=4.0).build()
    image = x_mirror_nodes(atoms)
    has = image >= 0
    assert np.array_equal(image[image[has]], np.flatnonzero(has))
    assert (~has).sum() == len(atoms) - 1261  # every node the disc added
    uniform = CrescentScene.create(side=20, separation=10.0).build()
    assert (x_mirror_nodes(uniform) >= 0).all()


def test_top_share_by_area():
    """Equal areas give the node count's answer; a node split in four (a quarter of
    the area, a quarter of the energy each) does not change the share."""
    e = np.array([8.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    assert top_share(e, 0.1) == top_share(e, 0.1, np.ones(10)) == pytest.approx(8 / 17)
    split = np.concatenate([[2.0] * 4, e[1:]])
    assert top_share(split, 0.1, np.concatenate([[0.25] * 4, np.ones(9)])) == \
        pytest.approx(8 / 17)
    assert top_share(split, 0.1) != pytest.approx(8 / 17)  # per node it does


def test_adapt_refines_about_the_measured_tip_until_the_quantities_settle(small_relaxed):
    """relax -> refine -> relax on the small scene: each level one tip level deeper,
    centred on the tip it measured; the energy's change falls level by level (4.5e-3,
    6.7e-4 measured); a loose tolerance stops at the first level within it, a tight one
    at the refinement budget."""
    from ase_sheet.scenes import adapt

    atoms, _ = small_relaxed
    scene = scene_of(atoms)
    opts = {"row_spacing": 1.0}  # rows that exist on every level
    fine, last, levels = adapt(scene, atoms, quantities=("energy", "width"), tol=1e-6,
                               max_levels=2, measure_options=opts)
    assert [lv["scene"].get("tip_levels", 0) if lv["scene"].get("tip_radius") else 0
            for lv in levels] == [0, 1, 2]
    assert levels[-1]["stopped"].startswith("2 refinements made")
    assert levels[1]["nodes"] < levels[2]["nodes"] == len(fine)
    m = last.measure(fine, **opts)
    assert abs(m["width"]["tip_flat_x"] - last.tip_x0) < last.tip_radius / 4
    e = [lv["changes"]["energy"] for lv in levels[1:]]
    assert e[1] < e[0]
    _, _, loose = adapt(scene, load_state(atoms), quantities=("energy",), tol=0.02,
                        max_levels=3, measure_options=opts)
    assert len(loose) == 2 and loose[-1]["stopped"].startswith("every quantity")


def test_refined_keeps_every_ring_away_from_the_tip():
    """Each adaptive level adds half the spacing inside the innermost disc, which stays
    at ADAPT_RADIUS S about the measured tip, while the coarser rings move out by
    ADAPT_GAP S; a level whose discs would leave the sheet is not offered, nor one
    without a measured tip."""
    from ase_sheet.scenes.crescent.levels import ADAPT_GAP, ADAPT_RADIUS

    scene = CrescentScene.create(side=20, separation=10.0)
    m = {"width": {"tip_flat_x": -7.3}}  # either side of x = 0: the disc goes to |x|
    one = scene.refined(m)
    two = one.refined(m)
    inner = round(ADAPT_RADIUS * 10.0, 2)
    assert one.tip_radii == (inner,) and one.tip_x0 == 7.3
    assert two.tip_radii == pytest.approx((inner + ADAPT_GAP * 10.0, inner), abs=0.01)
    assert len(two.sheet()) > len(one.sheet())
    # a third level's outer ring, 6.67 + 2 * 1.33 a about x = 7.3, would pass the
    # sheet's edge at 16.3 a; on a larger sheet it is offered
    assert two.refined(m) is None
    big = CrescentScene.create(side=30, separation=10.0).refined(m).refined(m).refined(m)
    assert big.tip_radii == pytest.approx(
        (inner + 2 * ADAPT_GAP * 10.0, inner + ADAPT_GAP * 10.0, inner), abs=0.01)
    assert scene.refined({}) is None
