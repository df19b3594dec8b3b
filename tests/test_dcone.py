"""The d-cone scene at its default size on the coarse lattice (R = 16 a, disc 24 a,
h = 0.1 a, d = 1.6 a, spacing 1): balanced, buckled, conical.  The state is the main
example's (``examples/dcone.py``), read back from its ``.traj`` in this process."""

import contextlib
import io

import numpy as np
import pytest

from ase_sheet import relax
from ase_sheet.analysis.state import load_state
from ase_sheet.scenes import DConeScene, ParameterError, scene_of


@pytest.fixture(scope="module")
def dcone(tmp_path_factory):
    from examples.dcone import main

    path = tmp_path_factory.mktemp("dcone") / "dcone.traj"
    with contextlib.redirect_stdout(io.StringIO()) as out:
        printed = main(["-o", str(path)])
    assert printed["converged"] and printed["ok"]
    assert f"F = {printed['force']:.6g} k a" in out.getvalue()
    assert (path.parent / "dcone_dcone.png").stat().st_size > 1000
    atoms = load_state(path)
    scene = scene_of(atoms)
    m = scene.measure(atoms)
    assert m["dcone"]["force"] == pytest.approx(printed["force"], rel=1e-9)
    return scene, atoms, m


@pytest.mark.slow  # the d-cone example at its default size (13 s): CI's slow tier
def test_the_push_is_balanced_by_the_ring(dcone):
    """Displacement control: the centre's reaction is the ring's net force."""
    scene, atoms, m = dcone
    d = m["dcone"]
    assert d["force"] > 0
    assert d["force"] == pytest.approx(d["ring_force"], rel=1e-6)
    assert atoms.positions[scene.centre(), 2] == -scene.depth


@pytest.mark.slow  # the d-cone example at its default size (13 s): CI's slow tier
def test_a_sector_about_the_mirror_axis_lifts_off(dcone):
    scene, atoms, m = dcone
    assert scene.check(atoms).ok
    lifted = m["dcone"]["lifted_angle"]
    assert 60 < lifted < 180  # one sector, neither axisymmetric nor two-fold
    f, theta, take_off = scene._contact(atoms)
    assert take_off == pytest.approx(lifted / 2)
    touching = f > 1e-3 * f.max()
    # contact all the way round the far side, none inside the lifted sector
    assert np.abs(theta[touching]).max() > 170
    assert not np.any(touching & (np.abs(theta) < lifted / 2 - 1e-9))
    p = atoms.positions
    rim = np.abs(np.hypot(p[:, 0], p[:, 1]) - scene.support) < 1
    assert p[rim & (p[:, 0] > 0) & (np.abs(p[:, 1]) < 1), 2].max() > 1.0  # lifted a


@pytest.mark.slow  # the d-cone example at its default size (13 s): CI's slow tier
def test_the_generators_are_straight_and_bend_like_one_over_r(dcone):
    """On the contact side the sheet is a cone: along the generator -x between the core
    and the ring z(r) is a straight line (deviation < 1 % of d); its curvature across
    the generator falls off like r^-0.89 here (theory -1; a core-free cone is -1)."""
    scene, atoms, m = dcone
    flat = scene.mesh.positions
    on = (np.abs(flat[:, 1]) < 1e-9) & (flat[:, 0] < -4) & (flat[:, 0] > -0.9 * scene.support)
    x, z = -flat[on, 0], atoms.positions[on, 2]
    fit = np.polyfit(x, z, 1)
    assert np.abs(z - np.polyval(fit, x)).max() < 0.01 * scene.depth
    # it rests on the ring's top (z = 0 at r = R) and rises like d/R (0.094 here: the
    # core rounds the tip, so the line does not pass through the held centre)
    assert abs(np.polyval(fit, scene.support)) < 0.05 * scene.depth
    assert fit[0] == pytest.approx(scene.depth / scene.support, rel=0.1)
    assert -1.2 < m["dcone"]["generator_curvature_slope"] < -0.7


@pytest.mark.slow  # the d-cone example at its default size (13 s): CI's slow tier
def test_depth_continuation_moves_the_centre_and_lowers_the_force(dcone):
    scene, atoms, m = dcone
    a = load_state(atoms)
    shallow = scene.replace(depth=1.2)
    shallow.apply(a)
    assert a.positions[scene.centre(), 2] == -1.2
    assert relax(a, fmax=1e-9, log=None).converged
    assert scene_of(a).depth == 1.2
    assert 0 < shallow.measure(a)["dcone"]["force"] < m["dcone"]["force"]


def test_refusals():
    with pytest.raises(ParameterError, match="inside the disc"):
        DConeScene(radius=16.0, support=16.0)
    atoms = DConeScene(radius=12.0, support=8.0).build()
    with pytest.raises(ValueError, match="radius changes the mesh"):
        DConeScene(radius=14.0, support=8.0).apply(atoms)


def test_a_sheet_off_the_ring_is_no_dcone_and_still_measures():
    """Negative control: the disc lifted clear of the ring touches nothing; the check
    says so and the measurements come back (contact ones NaN) instead of failing."""
    scene = DConeScene(radius=12.0, support=8.0)
    atoms = scene.build()
    atoms.positions[:, 2] += 5.0
    c = scene.check(atoms)
    assert not c.ok and "does not touch" in c.message
    d = scene.measure(atoms)["dcone"]
    assert np.isnan(d["lifted_angle"]) and np.isnan(d["ring_takeoff_excess_ratio"])
    assert d["ring_force"] == 0.0
