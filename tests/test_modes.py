"""Minima you can trust: vanishing forces make a stationary point, and the verdict of
``ase_sheet.modes`` says which (the inertia of the reduced Hessian, the lowest
eigenpairs, the rigid motions left free), checked against dense eigenvalues."""

import warnings

import numpy as np
import pytest
from ase.constraints import FixAtoms

from ase_sheet import MirrorSymmetry, SheetCalculator, hexagonal_sheet, meshes, relax
from ase_sheet.modes import lowest_modes, reduced_hessian


def _compressed_disc(bump: float = 0.0):
    """A disc of radius 8 whose clamped rim (r > 7) is pulled in by 2 %: flat, it is
    stationary and unstable (it wants to buckle)."""
    atoms = meshes.disc(8.0)
    r = np.linalg.norm(atoms.positions[:, :2], axis=1)
    atoms.positions[:, :2] *= 0.98
    atoms.positions[:, 2] = bump * np.cos(0.5 * np.pi * np.minimum(r / 7.0, 1.0)) ** 2
    atoms.set_constraint(FixAtoms(mask=r > 7.0))
    atoms.calc = SheetCalculator(thickness=0.1)
    return atoms


def _annulus():
    """An annulus whose inner rim is pulled in by 10 % (hoop compression, both rims
    clamped): flat, it is stationary and wants to wrinkle."""
    atoms = meshes.annulus(4.0, 12.0)
    r = np.linalg.norm(atoms.positions[:, :2], axis=1)
    atoms.positions[r < 4.5, :2] *= 0.9
    atoms.set_constraint(FixAtoms(mask=(r < 4.5) | (r > 11.5)))
    atoms.calc = SheetCalculator(thickness=0.1)
    return atoms


@pytest.mark.parametrize("build", [_compressed_disc, _annulus])
def test_a_flat_compressed_sheet_is_a_saddle_and_newton_leaves_it(build):
    """Relaxed as before verdicts (``certify="verdict"``) the flat state meets every
    force criterion and used to be called converged; now it is a saddle, and by
    default Newton steps off it along its lowest mode to a buckled minimum."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        flat = build()
        stay = relax(flat, log=None, certify="verdict")
        sheet = build()
        left = relax(sheet, log=None)
    assert stay.fmax_ok and stay.net_ok and np.abs(flat.positions[:, 2]).max() == 0.0
    assert not stay.converged and stay.status == "saddle"
    assert stay.verdict["kind"] == "saddle" and stay.verdict["lowest"][0] < -0.01
    assert flat.info["relaxation"]["converged"] is False  # what analyze reads back
    v = lowest_modes(flat)  # its lowest mode is out of plane: the buckling direction
    assert v.index == stay.verdict["index"] > 0
    assert np.abs(v.modes[0][:, 2]).sum() > 0.99 * np.abs(v.modes[0]).sum()
    assert left.converged and left.saddle_escapes >= 1 and left.energy < stay.energy
    assert left.verdict["kind"] == "minimum" and left.verdict["lowest"][0] > 0
    assert np.abs(sheet.positions[:, 2]).max() > 0.1  # buckled
    assert lowest_modes(sheet).kind == "minimum"


def test_a_bumped_start_buckles_without_a_saddle():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = relax(_compressed_disc(0.01), log=None)
    assert res.converged and res.saddle_escapes == 0 and res.verdict["kind"] == "minimum"


def test_the_inertia_and_the_eigenvalues_agree_with_dense_ones():
    """On a small sheet, every case the verdict can meet: a saddle (compressed and
    flat), a minimum with free rigid motions (a free sheet), a mirror-symmetric one."""
    atoms = hexagonal_sheet(4)
    rng = np.random.default_rng(3)
    atoms.positions[:, 2] = 0.05 * rng.normal(size=len(atoms))
    r = np.linalg.norm(atoms.positions[:, :2], axis=1)
    atoms.positions[:, :2] *= 0.97
    atoms.set_constraint([FixAtoms(mask=r > 3.5)])
    atoms.calc = SheetCalculator(thickness=0.3)
    Hr, P = reduced_hessian(atoms)
    d = 1.0 / np.sqrt((P.T @ P).diagonal())
    dense = np.linalg.eigvalsh(np.diag(d) @ Hr.toarray() @ np.diag(d))
    v = lowest_modes(atoms, k=6)
    assert v.index == int(np.sum(dense < -v.tol)) and v.index > 0
    np.testing.assert_allclose(v.lowest, dense[:len(v.lowest)], atol=1e-10)
    # the mirror halves the coordinates; eigenvalues stay curvatures of the full sheet
    sym = hexagonal_sheet(4)
    sym.set_constraint(MirrorSymmetry.from_atoms(sym, pin="center"))
    sym.calc = SheetCalculator(thickness=0.3)
    full = hexagonal_sheet(4)
    full.calc = SheetCalculator(thickness=0.3)
    ev_full = np.linalg.eigvalsh(full.calc.get_hessian(full).toarray())
    vs = lowest_modes(sym, k=3)
    # each symmetric curvature is one of the full sheet's
    assert all(np.min(np.abs(ev_full - x)) < 1e-10 for x in vs.lowest)


def test_rigid_motions_left_free_are_named_not_taken_for_softness():
    free = meshes.disc(4.0)
    free.calc = SheetCalculator(thickness=0.2)
    v = lowest_modes(free, k=8)
    assert v.kind == "minimum" and len(v.zero_modes) == 6
    sym = meshes.disc(4.0)
    sym.set_constraint(MirrorSymmetry.from_atoms(sym, pin="center"))
    sym.calc = SheetCalculator(thickness=0.2)
    # the mirror keeps x and z translations and the rotation about y; the pin fixes x
    assert lowest_modes(sym, k=6).zero_modes == ["translation z", "rotation about y"]



@pytest.mark.parametrize("dense", [True, False])
def test_free_rotations_curved_by_residual_forces_are_no_saddle(monkeypatch, dense):
    """A free flat disc pulled in by 1e-6 is stable in every internal direction, but its
    residual forces curve the straight tangents of its rotations (u.H.u = -g.d2x/dtheta2,
    ~ -1e-7 k here): counted plainly the state is a saddle of index 3 (the control);
    corrected for the forces, the three rotations are free rigid motions and the
    index beside them is 0, in the dense and the sparse path."""
    from ase_sheet import modes

    if not dense:
        monkeypatch.setattr(modes, "DENSE", 0)
    disc = meshes.disc(4.0)
    disc.positions[:, :2] *= 1 - 1e-6
    disc.calc = SheetCalculator(thickness=0.2)
    v = lowest_modes(disc, k=8)
    Hr, P = reduced_hessian(disc)
    d = 1.0 / np.sqrt((P.T @ P).diagonal())
    plain = np.linalg.eigvalsh(np.diag(d) @ Hr.toarray() @ np.diag(d))
    assert int(np.sum(plain < -v.tol)) == 3  # what an uncorrected count says
    assert v.kind == "minimum" and v.index == 0 and len(v.zero_modes) == 6
    assert "beside the free rigid motions" in v.note
    np.testing.assert_allclose(v.lowest, plain[:8], atol=1e-10)

def test_the_small_crescent_is_a_minimum(small_relaxed):
    atoms, _ = small_relaxed
    v = lowest_modes(atoms)
    assert v.kind == "minimum" and v.lowest[0] > 100 * v.tol and v.zero_modes == []


def test_a_constraint_the_reduction_does_not_handle_is_undetermined():
    from ase.constraints import FixBondLength

    atoms = hexagonal_sheet(2)
    atoms.set_constraint(FixBondLength(0, 1))
    atoms.calc = SheetCalculator(thickness=0.2)
    v = lowest_modes(atoms)
    assert v.kind == "undetermined" and "FixBondLength" in v.note
    with pytest.raises(NotImplementedError):
        reduced_hessian(atoms)


@pytest.mark.slow
def test_the_euler_threshold_of_a_clamped_strip_is_the_narrow_beam_value():
    """The strain where the lowest curvature crosses zero, against beam theory with the
    lattice's moduli (benchmarks/buckling_threshold.py, docs/guide/modes.md): 0.991 of the
    narrow-beam value at W = 32, L = 80 (measured); the wide-plate value is 0.881, so a
    2 % tolerance tells the two apart.  ~5 s."""
    import math
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    from buckling_threshold import THICKNESS, strip, threshold

    from ase_sheet.material import BENDING_POISSON_RATIO, bending_modulus, young_modulus_2d

    _, L_eff = strip(80.0, 32.0, 0.0)
    kappa = bending_modulus(THICKNESS**2 / 8)
    narrow_d = 1 - BENDING_POISSON_RATIO**2  # 8/9: the wide plate's is 1
    narrow = 4 * math.pi**2 * kappa * narrow_d / (young_modulus_2d(1.0) * L_eff**2)
    ratio = threshold(80.0, 32.0, narrow, rounds=11) / narrow
    assert abs(ratio - 1) < 0.02 and abs(ratio * narrow_d - 1) > 0.08


def test_mode_shapes_are_written_for_ase_and_paraview(tmp_path):
    import ase.io

    from ase_sheet.analysis.mode_shapes import AMPLITUDE, write_mode_shapes

    flat = _compressed_disc()
    v = lowest_modes(flat, k=3)
    path = write_mode_shapes(tmp_path / "m.traj", flat, v)
    frames = ase.io.read(path, ":")
    assert len(v.modes) == 3 and len(frames) == 4
    assert frames[1].info["eigenvalue"] == pytest.approx(v.lowest[0])
    moved = np.abs(frames[1].positions - flat.positions).max()
    assert moved == pytest.approx(AMPLITUDE) and frames[1].positions[:, 2].any()
    with pytest.raises(ValueError, match="exists"):
        write_mode_shapes(path, flat, v)
    meshio = pytest.importorskip("meshio")
    mesh = meshio.read(write_mode_shapes(tmp_path / "m.vtu", flat, v))
    np.testing.assert_allclose(mesh.point_data["mode_0"], v.modes[0], atol=1e-12)


@pytest.mark.slow
def test_the_branch_search_lists_every_start_certified(tmp_path):
    """examples/branches.py on a two-point series of the small scene: the published
    state, both cold starts, the lowest mode both ways and continuation from the other
    point, each certified; the published state is one of the minima it lists."""
    from ase_sheet.studies.chain import run_series
    from ase_sheet.studies.paper.study import crescent_series
    from ase_sheet.studies.store import StudyStore
    from examples.branches import table

    points = [{"thickness": h, "separation": 10.0} for h in (0.102, 0.113)]
    series = crescent_series("x/rule", 20, points, "rule", 0.003,
                             {"thickness": 0.102, "separation": 10.0})
    store = StudyStore(str(tmp_path / "s.db"))
    run_series(series, store, log=None)
    lines = table(store, "x/rule#1", 1e-9, None)
    rows = [ln for ln in lines if ln.startswith("| ") and not ln.startswith("| start")]
    labels = [r.split(" | ")[0][2:] for r in rows]
    assert labels == ["published", "cold, cone", "cold, dents", "lowest mode +",
                      "lowest mode -", "continued from below (#0)"]
    assert "| published | converged | minimum |" in rows[0] and "| A |" in rows[0]
    assert all("| minimum |" in r for r in rows if "| converged |" in r)
    assert any("distinct minim" in ln for ln in lines)


def test_the_dense_and_the_sparse_paths_agree(monkeypatch):
    """Below ``DENSE`` coordinates the eigenvalues are dense (ARPACK needs k < n); the
    two paths give the same index and curvatures on the same compressed sheet."""
    from ase_sheet import modes

    atoms = hexagonal_sheet(2)  # 19 nodes, 57 coordinates, free
    atoms.positions[:, :2] *= 0.95
    atoms.positions[:, 2] = 0.02 * np.cos(atoms.positions[:, 0])
    atoms.calc = SheetCalculator(thickness=0.3)
    dense = lowest_modes(atoms, k=8)
    monkeypatch.setattr(modes, "DENSE", 0)
    sparse = lowest_modes(atoms, k=8)
    assert dense.index == sparse.index and dense.zero_modes == sparse.zero_modes
    np.testing.assert_allclose(dense.lowest, sparse.lowest, atol=1e-10)
    assert dense.index > 0 and len(dense.lowest) == 8  # negatives found by both paths


def _clamped_disc():
    from ase_sheet import SheetCalculator, clamped_edge, meshes

    sheet = meshes.disc(6.0)
    sheet.set_constraint(clamped_edge(sheet))
    sheet.calc = SheetCalculator(k=1.0, J=1.0)
    return sheet


def test_lanczos_is_bounded_in_time_and_restarts(monkeypatch):
    """A verdict whose Lanczos run did not end (400 s on a deep saddle) now stops at its
    bound and says undetermined, and why; the control: unbounded, a minimum."""
    import scipy.sparse.linalg as spla

    sheet = _clamped_disc()
    assert lowest_modes(sheet).kind == "minimum"  # the control
    late = lowest_modes(sheet, time_limit=0.0)
    assert late.kind == "undetermined" and "time limit" in late.note and late.lowest == []

    def never(*args, **kwargs):
        raise spla.ArpackNoConvergence("no convergence", np.zeros(0), np.zeros((0, 0)))

    monkeypatch.setattr(spla, "eigsh", never)
    stuck = lowest_modes(sheet)
    assert stuck.kind == "undetermined" and "did not converge in 300 restarts" in stuck.note


def test_a_state_with_no_free_coordinates_is_a_minimum():
    """It crashed with "zero-size array to reduction operation"."""
    from ase.constraints import FixAtoms

    sheet = _clamped_disc()
    sheet.set_constraint(FixAtoms(indices=range(len(sheet))))
    v = lowest_modes(sheet)
    assert v.kind == "minimum" and v.note == "no free coordinates"
