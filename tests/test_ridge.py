"""The ridge scene: the frame holds, the ridge forms, and its numbers behave as a
stretching ridge's (Lobkovsky 1996) at a small size."""

import numpy as np
import pytest

from ase_sheet import meshes, relax
from ase_sheet.scenes import RidgeScene, scene_of
from ase_sheet.scenes.ridge import fold

SMALL = dict(length=24.0, width=24.0, angle=1.0)


@pytest.fixture(scope="module")
def thick_and_thin():
    """X = 24, alpha = 1 at h = 0.05, then continued to h = 0.025 (X/h 480, 960)."""
    scene = RidgeScene(**SMALL, thickness=0.05)
    atoms = scene.build()
    assert relax(atoms, fmax=1e-9, log=None).converged
    m1 = scene.measure(atoms)
    thin = scene.replace(thickness=0.025)
    thin.apply(atoms)
    assert relax(atoms, fmax=1e-9, log=None).converged
    return (scene, m1), (thin, thin.measure(atoms), atoms)


def test_the_frame_holds_and_the_state_is_mirror_symmetric(thick_and_thin):
    _, (scene, _, atoms) = thick_and_thin
    frame = meshes.boundary_nodes(scene.mesh)
    assert np.array_equal(atoms.positions[frame], fold(scene.mesh.positions[frame], 1.0))
    p = atoms.positions
    mirror = {tuple(np.round(q[:2] * [1, -1], 6)): i
              for i, q in enumerate(scene.mesh.positions)}
    img = [mirror[tuple(np.round(q[:2], 6))] for q in scene.mesh.positions]
    assert np.allclose(p[img] * [1, -1, 1], p, atol=1e-12)
    assert type(scene_of(atoms)) is RidgeScene and scene_of(atoms).thickness == 0.025


def test_a_stretching_ridge_forms(thick_and_thin):
    """Stretching gathers along the ridge, its midpoint bulges into the fold, and the
    bending / stretching ratio of the middle half lies near Lobkovsky's 5 (6.51 here at
    X/h = 960; a sheet that only bends would give infinity, one that only stretches 0)."""
    _, (scene, m, atoms) = thick_and_thin
    r = m["ridge"]
    assert scene.check(atoms).ok and r["sag"] > 0.05
    assert 5.0 < r["bending_over_stretching_middle"] < 8.0
    s = atoms.calc.get_node_energies(atoms)["stretching"]
    x, y = scene.mesh.positions[:, 0], scene.mesh.positions[:, 1]
    middle = np.abs(x) <= 6
    near = middle & (np.abs(y) <= 4)
    # a sixth of the middle's area (|y| <= 4 of 12) holds most of its stretching
    assert s[near].sum() > 0.6 * s[middle].sum()


def test_thinner_ridges_scale_towards_the_theory(thick_and_thin):
    """E/kappa grows with X/h with a local exponent below the asymptotic 1/3 (0.22
    measured); sag and radius shrink like h^(1/3) (0.38 and 0.31)."""
    (_, m1), (_, m2, _) = thick_and_thin
    a, b = m1["ridge"], m2["ridge"]
    slope = np.log(b["energy_over_kappa"] / a["energy_over_kappa"]) / np.log(2)
    assert 0.15 < slope < 1 / 3
    for key in ("sag", "radius_mid"):
        p = np.log(a[key] / b[key]) / np.log(2)
        assert 0.25 < p < 0.45, (key, p)


def test_angle_continuation_reaches_the_cold_state():
    """Continuing alpha 0.7 -> 1.0 lands where a cold start at 1.0 does (the frame is
    put at the new angle however the predictor moved it)."""
    cold = RidgeScene(**SMALL, thickness=0.05)
    a = cold.build()
    relax(a, fmax=1e-10, log=None)
    warm = cold.replace(angle=0.7)
    b = warm.build()
    relax(b, fmax=1e-10, log=None)
    b.positions += 0.01 * np.sin(b.positions)  # a predictor's error, frame included
    cold.apply(b)
    relax(b, fmax=1e-10, log=None)
    assert b.get_potential_energy() == pytest.approx(a.get_potential_energy(), rel=1e-10)


def test_refusals():
    with pytest.raises(ValueError, match="angle"):
        RidgeScene(angle=3.2)
    atoms = RidgeScene(**SMALL).build()
    with pytest.raises(ValueError, match="length changes the mesh"):
        RidgeScene(length=30.0, width=24.0).apply(atoms)
