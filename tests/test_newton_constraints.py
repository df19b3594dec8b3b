"""SheetNewton with ASE's node-by-node constraints, alone and with MirrorSymmetry.

A hexagonal sheet (side 6) pushed up near its centre, the centre node held in x and y
(FixCartesian: no rigid sliding away from the push) and its rim held in four ways; each
Newton minimum is checked against ASE's L-BFGS under the same constraints (energies to
1e-8: neighbouring states of this sheet differ by far more) and for what the
constraint promises."""

import numpy as np
import pytest
import scipy.sparse as sp
from ase.constraints import FixAtoms, FixCartesian, FixCom, FixedLine, FixedPlane
from ase.optimize import LBFGS

from ase_sheet import MirrorSymmetry, RepulsivePotential, SheetCalculator, hexagonal_sheet, linalg
from ase_sheet.linalg import ReducedHessian, reduction_matrix
from ase_sheet.newton import SheetNewton

N = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)  # a mirror-invariant oblique direction


def sheet():
    atoms = hexagonal_sheet(6)
    atoms.positions[:, 2] = 0.05 * np.cos(atoms.positions[:, 0])  # not flat
    atoms.calc = SheetCalculator(thickness=0.3,
                                 potentials=[RepulsivePotential((0.3, 0.0, -1.5), 5.0)])
    return atoms


def rim(atoms):
    return np.flatnonzero(np.linalg.norm(atoms.positions[:, :2], axis=1) > 5.4)


CONSTRAINTS = {
    "FixAtoms": lambda a: FixAtoms(indices=rim(a)),
    "FixCartesian z": lambda a: FixCartesian(rim(a), mask=(False, False, True)),
    "FixedPlane oblique": lambda a: FixedPlane(rim(a), N),
    "FixedLine oblique": lambda a: FixedLine(rim(a), N),
}


@pytest.mark.parametrize("mirror", [False, True], ids=["alone", "with MirrorSymmetry"])
@pytest.mark.parametrize("name", list(CONSTRAINTS))
def test_newton_minimum_matches_lbfgs_and_keeps_the_constraint(name, mirror):
    states = []
    for opt in ("newton", "lbfgs"):
        atoms = sheet()
        centre = int(np.argmin(np.linalg.norm(atoms.positions, axis=1)))
        cons = [FixCartesian([centre], mask=(True, True, False)), CONSTRAINTS[name](atoms)]
        if mirror:
            cons.insert(0, MirrorSymmetry.from_atoms(atoms))
        atoms.set_constraint(cons)
        x0 = atoms.positions.copy()
        if opt == "newton":
            assert SheetNewton(atoms, logfile=None).run(fmax=1e-10, steps=100)
        else:
            assert LBFGS(atoms, logfile=None, alpha=1.0).run(fmax=1e-7, steps=20000)
        states.append((atoms, x0))
    (a, x0), (b, _) = states
    assert a.get_potential_energy() < sheet().get_potential_energy()  # it moved
    assert a.get_potential_energy() == pytest.approx(b.get_potential_energy(), rel=1e-8)
    d = (a.positions - x0)[rim(a)]
    if name == "FixAtoms":
        assert np.abs(d).max() == 0.0
    elif name == "FixCartesian z":
        assert np.abs(d[:, 2]).max() == 0.0
    elif name == "FixedPlane oblique":
        assert np.abs(d @ N).max() < 1e-12 and np.abs(d).max() > 1e-6
    else:  # along N only
        assert np.abs(d - np.outer(d @ N, N)).max() < 1e-12 and np.abs(d).max() > 1e-6
    if mirror:
        assert a.constraints[0].max_asymmetry(a.positions) < 1e-12


def test_reduction_matrix_columns_span_exactly_the_allowed_motions():
    """P's columns are orthonormal at nodes with an oblique constraint, and P P^T is
    the projection that ASE's own adjust_forces applies (alone, no mirror)."""
    atoms = sheet()
    atoms.set_constraint(FixedPlane(rim(atoms), N))
    P = reduction_matrix(atoms).toarray()
    np.testing.assert_allclose(P.T @ P, np.eye(P.shape[1]), atol=1e-12)
    f = np.random.default_rng(0).standard_normal((len(atoms), 3))
    g = f.copy()
    atoms.constraints[0].adjust_forces(atoms, g)
    np.testing.assert_allclose((P @ (P.T @ f.ravel())).reshape(-1, 3), g, atol=1e-12)
    assert P.shape[1] == 3 * len(atoms) - len(rim(atoms))


@pytest.mark.parametrize("products", [False, True], ids=["map", "products"])
@pytest.mark.parametrize("mirror", [False, True], ids=["alone", "with MirrorSymmetry"])
@pytest.mark.parametrize("name", list(CONSTRAINTS))
def test_the_reduced_hessian_is_p_transpose_h_p_and_follows_a_new_pattern(
        name, mirror, products, monkeypatch):
    """ReducedHessian(P)(H) equals the dense P^T H P (oblique constraints give P rows
    with several entries), and a Hessian with another pattern (an extra coupling) is
    reduced by a new map, not the stale one; the same by the two sparse products used
    above REDUCTION_MAP_MAX entries (no map built)."""
    from ase_sheet import linalg

    if products:
        monkeypatch.setattr(linalg, "REDUCTION_MAP_MAX", 0)
    atoms = sheet()
    cons = [CONSTRAINTS[name](atoms)]
    if mirror:
        cons.insert(0, MirrorSymmetry.from_atoms(atoms))
    atoms.set_constraint(cons)
    atoms.rattle(0.02, seed=3)
    P = reduction_matrix(atoms)
    reduce = ReducedHessian(P)
    H = atoms.calc.get_hessian(atoms)
    dense = P.T.toarray() @ H.toarray() @ P.toarray()
    np.testing.assert_allclose(reduce(H).toarray(), dense, rtol=0, atol=1e-13 * np.abs(dense).max())
    free = np.setdiff1d(np.arange(len(atoms)), rim(atoms))
    x = atoms.positions[free, 0]
    i, j = 3 * free[np.argmin(x)] + 2, 3 * free[np.argmax(x)] + 2  # far apart: a new pattern
    extra = sp.csr_matrix(([0.7, 0.7], ([i, j], [j, i])), shape=H.shape)
    dense2 = P.T.toarray() @ (H + extra).toarray() @ P.toarray()
    assert not np.allclose(dense2, dense)
    np.testing.assert_allclose(reduce(H + extra).toarray(), dense2, rtol=0,
                               atol=1e-13 * np.abs(dense2).max())
    np.testing.assert_allclose(reduce(H).toarray(), dense, rtol=0, atol=1e-13 * np.abs(dense).max())
    assert (reduce._pattern is None) == products


def test_a_new_newton_on_the_same_sheet_reuses_the_reduction_and_another_p_does_not():
    """A study builds a SheetNewton per point: the second reduction on the same P and
    pattern reuses the first's map; a P with other values (one column's sign
    flipped) gets its own, and the right matrix."""
    atoms = sheet()
    atoms.set_constraint([MirrorSymmetry.from_atoms(atoms), FixAtoms(indices=rim(atoms))])
    P = reduction_matrix(atoms)
    H = atoms.calc.get_hessian(atoms)
    first, again = ReducedHessian(P), ReducedHessian(P.copy())
    first(H)
    again(H)
    assert again._G is first._G
    flipped = P.tocsc(copy=True)
    flipped.data[flipped.indptr[0]:flipped.indptr[1]] *= -1.0
    other = ReducedHessian(flipped.tocsr())
    got = other(H).toarray()
    assert other._G is not first._G
    dense = flipped.T.toarray() @ H.toarray() @ flipped.toarray()
    assert not np.allclose(dense, first(H).toarray())
    np.testing.assert_allclose(got, dense, rtol=0, atol=1e-13 * np.abs(dense).max())


def test_constraints_it_cannot_reduce_are_refused():
    atoms = sheet()
    atoms.set_constraint(FixCom())
    with pytest.raises(NotImplementedError, match="not FixCom"):
        SheetNewton(atoms, logfile=None)


def test_refactor_on_poor_step_is_an_option_of_relax_and_sheet_newton():
    """relax(..., refactor_on_poor_step=False) reaches SheetNewton (the crescent's
    coarser levels use it): over the same 30 steps from the cone start it factorises
    less often than the default, which refreshes on every poor step, and both go
    downhill.  (That the final state is the same is shown on the standard scene by
    the golden test, whose cold start now takes this path.)  An unknown option is
    still refused."""
    from ase_sheet.relaxation import make_optimizer, relax
    from ase_sheet.scenes import CrescentScene

    scene = CrescentScene.create(side=20, separation=10.0, amplitude=0.003)
    counts = {}
    for flag in (True, False):
        atoms = scene.build()
        e0 = atoms.get_potential_energy()
        opt = make_optimizer("newton", atoms, refactor_on_poor_step=flag)
        assert opt.refactor_on_poor_step is flag
        opt.run(fmax=1e-12, steps=30)
        assert atoms.get_potential_energy() < e0
        counts[flag] = opt.factorizations
    assert counts[False] < counts[True]
    atoms = scene.build()
    assert relax(atoms, fmax=1e-3, log=None, refactor_on_poor_step=False).fmax_ok
    with pytest.raises(TypeError, match="unknown option"):
        relax(scene.build(), log=None, refactor=False)


def test_a_retry_with_a_smaller_radius_replays_the_cg_iterations_bit_for_bit():
    """After a rejected step SheetNewton shrinks the radius and solves again with the
    same Hessian, gradient and preconditioner: the trace of the first solve gives the
    same step, bit for bit, with no triangular solve, for radii that end CG at each
    iteration.  Control: the radius matters (each gives a different, shorter step), so
    the replay is not handing back the old step."""
    from ase_sheet.scenes import CrescentScene

    atoms = CrescentScene.create(side=20, separation=10.0, amplitude=0.003).build()
    opt = SheetNewton(atoms, logfile=None)
    g = -(opt.PT @ atoms.get_forces(apply_constraint=False).ravel())
    H = (opt.PT @ atoms.calc.get_hessian(atoms) @ opt.P).tocsr()
    # a preconditioner far from H (shifted by 3x its largest diagonal), as a stale
    # one is: CG needs several iterations
    opt.sigma = 3.0 * float(np.abs(H.diagonal()).max())
    opt._refactor(H)

    class Counting:  # the factorisation, counting its solves
        def __init__(self, lu):
            self.lu, self.calls = lu, 0

        def solve(self, v):
            self.calls += 1
            return self.lu.solve(v)

    opt._lu = Counting(opt._lu)
    big, its_big, boundary = opt._steihaug(H, g, 1e6, trace := [])
    assert its_big == len(trace) >= 4 and not boundary
    norms = [np.sqrt(t[4]) for t in trace]  # |z_k|_M, growing with k
    steps = []
    for k in range(len(trace) - 1):
        radius = 0.5 * (norms[k] + norms[k + 1])  # ends CG at iteration k + 2
        fresh = opt._steihaug(H, g, radius)
        calls = opt._lu.calls
        replayed = opt._steihaug(H, g, radius, trace)
        assert opt._lu.calls == calls  # no solves
        assert replayed[1:] == fresh[1:] == (k + 2, True)
        assert np.array_equal(replayed[0], fresh[0])
        steps.append(replayed[0])
    assert all(not np.array_equal(a, b) for a, b in zip(steps[:-1], steps[1:], strict=True))
    assert all(np.linalg.norm(s) < np.linalg.norm(big) + 1e-12 for s in steps)
    # the M-norms CG carries by recurrence are the explicit ones, |z|_M^2 = z.M.z, to
    # 1e-9 (control: a direction's own norm is not its iterate's, so the entries differ)
    M = opt._M
    for z, d, _, z_new, zz, _, (zMz, zMd, dMd) in trace:
        assert zz == pytest.approx(z_new @ (M @ z_new), rel=1e-9)
        assert zMz == pytest.approx(z @ (M @ z), rel=1e-9, abs=1e-12 * zz)
        assert zMd == pytest.approx(z @ (M @ d), rel=1e-9, abs=1e-9 * np.sqrt(zz * dMd))
        assert dMd == pytest.approx(d @ (M @ d), rel=1e-9)
    assert trace[1][4] != pytest.approx(trace[1][6][2], rel=1e-3)
    for radius in (0.3 * norms[0], 0.5 * (norms[1] + norms[2])):  # a boundary step's norm
        p, _, boundary = opt._steihaug(H, g, radius)
        assert boundary and np.sqrt(p @ (M @ p)) == pytest.approx(radius, rel=1e-9)


def test_a_lanczos_bound_skips_only_shifts_that_cannot_work(monkeypatch):
    """On an indefinite Hessian (the small scene's cone start) the first factorisation
    fails; with ``shift_bound`` the Lanczos bound then skips shifts below -lambda_min,
    and the shift reached and the factor are those of the plain ramp (the bound
    replaced by 0: no skip; the default, no bound), with fewer factorisations.
    Control: a bound 100x too deep skips a shift that would have worked, and the
    shift differs."""
    from ase_sheet.scenes import CrescentScene

    atoms = CrescentScene.create(side=20, separation=10.0, amplitude=0.003).build()

    def factor(bound=True):
        opt = SheetNewton(atoms, logfile=None, shift_bound=bound)
        opt._refactor(opt._reduce(atoms.calc.get_hessian(atoms)))
        return opt

    bounded = factor()
    assert bounded.shifts_skipped >= 2
    true_ritz = linalg._lowest_ritz_value
    monkeypatch.setattr(linalg, "_lowest_ritz_value", lambda H: 0.0)
    ramp = factor()
    assert ramp.shifts_skipped == 0
    assert ramp.factorizations == bounded.factorizations + bounded.shifts_skipped
    assert ramp.sigma == bounded.sigma > 0
    v = np.random.default_rng(0).standard_normal(len(ramp.order))
    assert np.array_equal(ramp._lu.solve(v), bounded._lu.solve(v))  # the same factor
    monkeypatch.setattr(linalg, "_lowest_ritz_value", lambda H: 100.0 * true_ritz(H))
    assert factor().sigma > bounded.sigma
    monkeypatch.setattr(linalg, "_lowest_ritz_value", true_ritz)
    default = factor(bound=False)  # off by default: the plain ramp
    assert default.shifts_skipped == 0 and default.sigma == bounded.sigma


def test_a_pivot_at_round_off_is_a_zero_and_the_factor_is_shifted():
    """A path graph's Laplacian (singular: its constant vector) plus 1e-15 of its scale
    on the diagonal factors with every pivot "positive", the last at round-off; it must
    be shifted (M's norm along that vector would be no norm).  Control: the same
    Laplacian plus 1e-3 is positive definite and is factored unshifted."""
    from ase_sheet.linalg import shifted_factor

    n = 200
    lap = sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]).tolil()
    lap[0, 0] = lap[n - 1, n - 1] = 1.0
    lap = lap.tocsr()
    perm = np.arange(n)
    _, _, sigma, _, _ = shifted_factor(lap + 1e-15 * sp.identity(n, format="csr"), 0.0, perm)
    assert sigma > 0
    _, _, sigma, _, _ = shifted_factor(lap + 1e-3 * sp.identity(n, format="csr"), 0.0, perm)
    assert sigma == 0.0


def test_a_flat_disc_on_a_ring_it_only_touches_takes_its_first_step():
    """A flat disc resting on a RingSupport (touching it, not pressed into it) under a
    dead pressure: its vertical translation is a zero of the Hessian.  A round-off pivot
    once passed for positive and every trial step was zero ("no acceptable step after
    50 trust-radius reductions" at step 0); now it converges to a minimum."""
    from ase_sheet import DeadPressure, RingSupport, meshes, relax

    atoms = meshes.disc(21.0)
    atoms.set_constraint(MirrorSymmetry.from_atoms(atoms, pin="center"))
    atoms.calc = SheetCalculator(J=1.0, potentials=[
        DeadPressure.on(atoms, (0.0, 0.0, -2.799416848895061e-06)),
        RingSupport((0.0, 0.0, -0.5), 20.0, tube=0.5, stiffness=50.0)])
    res = relax(atoms, fmax=1e-10, prelude=None, log=None)
    assert res.converged and res.steps > 0
    assert atoms.positions[:, 2].min() < -0.04  # it sagged (w0 ~ 0.055 a)
