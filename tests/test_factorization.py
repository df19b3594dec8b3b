"""The factorisation backends: the same solves and inertia from SuperLU and PARDISO,
the floor on pivots, the pattern kept, bad choices refused."""

import numpy as np
import pytest
import scipy.sparse as sp

from ase_sheet import factorization, pardiso
from ase_sheet.factorization import BACKEND_VARIABLE, Factorizer, available_backends

BACKENDS = available_backends()


def path_laplacian(n: int = 200) -> sp.csr_matrix:
    lap = sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]).tolil()
    lap[0, 0] = lap[n - 1, n - 1] = 1.0
    return lap.tocsr()


def grid_matrix(m: int = 30, shift: float = 0.0) -> sp.csr_matrix:
    """A 2-D five-point Laplacian (m^2 unknowns), with a random symmetric perturbation
    of its off-diagonal values so that no two eigenvalues coincide, plus ``shift`` I."""
    one = path_laplacian(m)
    A = (sp.kron(one, sp.identity(m)) + sp.kron(sp.identity(m), one)).tocsr()
    rng = np.random.default_rng(1)
    off = sp.triu(A, 1)
    off.data *= 1 - 0.3 * rng.random(off.nnz)  # diagonally dominant: positive definite
    A = (off + off.T + sp.diags(A.diagonal())).tocsr()
    return (A + shift * sp.identity(A.shape[0])).tocsr()


@pytest.mark.parametrize("backend", BACKENDS)
def test_solves_and_inertia_agree_with_dense_algebra(backend):
    """On an indefinite matrix (a grid Laplacian shifted below 7 of its eigenvalues) the
    solve matches numpy's to 1e-10 and the inertia counts numpy's eigenvalues; in a
    nested-dissection order as in any other."""
    A = grid_matrix(20)
    w = np.linalg.eigvalsh(A.toarray())
    shift = 0.5 * (w[6] + w[7])  # between the 7th and 8th eigenvalue
    M = (A - shift * sp.identity(A.shape[0])).tocsr()
    b = np.random.default_rng(0).standard_normal(M.shape[0])
    exact = np.linalg.solve(M.toarray(), b)
    for perm in (np.arange(M.shape[0]), np.random.default_rng(2).permutation(M.shape[0])):
        f = Factorizer(M, perm, backend=backend)(M)
        assert f.backend == backend
        assert np.linalg.norm(f.solve(b) - exact) <= 1e-10 * np.linalg.norm(exact)
        assert (f.negative, f.positive, f.small) == (7, M.shape[0] - 7, 0)
        assert not f.definite()
    control = Factorizer(A, np.arange(A.shape[0]), backend=backend)(A + 1e-3 * sp.identity(
        A.shape[0]))
    assert control.definite() and control.negative == 0


@pytest.mark.parametrize("definite", [False, True])
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_pivot_below_the_floor_is_counted_small(backend, definite):
    """A singular path Laplacian plus 1e-15 of its scale has a pivot at round-off: not
    definite (PARDISO's Cholesky accepts that pivot, 1.8e-13: the floor must catch it).
    Control: plus 1e-3 it is."""
    lap = path_laplacian()
    fz = Factorizer(lap, np.arange(lap.shape[0]), backend=backend, floor=1e-12,
                    definite=definite)
    assert fz(lap + 1e-15 * sp.identity(lap.shape[0])).small == 1
    assert fz(lap + 1e-3 * sp.identity(lap.shape[0])).definite()



@pytest.mark.parametrize("backend", BACKENDS)
def test_a_definite_factorizer_says_when_a_matrix_is_not(backend):
    """With ``definite`` (Cholesky in PARDISO) an indefinite matrix gets no factor:
    definite() False and, with PARDISO, no inertia and a refused solve; the same
    Factorizer then factors a definite matrix of the pattern, whose solve matches
    numpy's to 1e-10."""
    A = grid_matrix(12)
    n = A.shape[0]
    w = np.linalg.eigvalsh(A.toarray())
    fz = Factorizer(A, np.random.default_rng(2).permutation(n), backend=backend,
                    definite=True)
    bad = fz((A - 0.5 * (w[2] + w[3]) * sp.identity(n)).tocsr())
    assert not bad.definite()
    if backend == "pardiso":
        assert bad.negative is None
        with pytest.raises(RuntimeError, match="not positive definite"):
            bad.solve(np.ones(n))
    good = fz((A + 1e-3 * sp.identity(n)).tocsr())
    assert good.definite() and good.negative == 0 and good.small == 0
    b = np.random.default_rng(0).standard_normal(n)
    exact = np.linalg.solve((A + 1e-3 * sp.identity(n)).toarray(), b)
    assert np.linalg.norm(good.solve(b) - exact) <= 1e-10 * np.linalg.norm(exact)

@pytest.mark.skipif("pardiso" not in BACKENDS, reason="MKL does not load here")
def test_pardiso_keeps_its_analysis_and_refuses_other_patterns():
    """One Factorizer factors many matrices of its pattern, also one whose sum dropped
    exact zeros (a subset of the pattern); a later factor replaces the earlier (its solve
    is refused), and a matrix with entries outside the pattern is refused."""
    A = grid_matrix(10, shift=1.0)
    n = A.shape[0]
    fz = Factorizer(A, np.arange(n), backend="pardiso")
    b = np.ones(n)
    first = fz(A)
    x = first.solve(b)
    B = A.copy()
    B.data[B.indices != np.repeat(np.arange(n), np.diff(B.indptr))] = 0.0
    B.eliminate_zeros()  # the diagonal only: a subset of the pattern
    second = fz(B)
    assert np.allclose(second.solve(b), b / B.diagonal(), rtol=1e-12)
    with pytest.raises(RuntimeError, match="replaced"):
        first.solve(b)
    assert np.allclose(fz(A).solve(b), x, rtol=1e-12)
    wider = (A + sp.csr_matrix(([1.0, 1.0], ([0, n - 1], [n - 1, 0])), shape=A.shape)).tocsr()
    with pytest.raises(factorization.PatternError, match="outside"):
        fz(wider)
    fz.release()



@pytest.mark.skipif("pardiso" not in BACKENDS, reason="MKL does not load here")
def test_a_recycled_analysis_is_handed_out_again_for_its_pattern_and_order_only(monkeypatch):
    """factorizer_for gives back the recycled Factorizer of the same pattern and order
    (its factors solve to the bit as a fresh analysis's; an old factor's solve is
    refused), and a new one for another order or pattern, while the first is in use,
    in another thread, or when its factor is above RECYCLE_MAX_BYTES; at most
    IDLE_KEPT are kept."""
    import threading

    from ase_sheet import factorization as fz

    fz._idle().clear()
    A = grid_matrix(12, shift=1.0)
    n = A.shape[0]
    perm = np.random.default_rng(3).permutation(n)
    b = np.random.default_rng(4).standard_normal(n)
    fresh = Factorizer(A, perm, backend="pardiso")
    x = fresh(A).solve(b)
    fresh.recycle()  # not from factorizer_for: released, not kept
    assert fresh._pardiso is None and not fz._idle()
    first = fz.factorizer_for(A, perm, backend="pardiso")
    assert fz.factorizer_for(A, perm, backend="pardiso") is not first  # in use: a new one
    old = first(A)
    first.recycle()
    with pytest.raises(RuntimeError, match="recycled"):
        old.solve(b)
    elsewhere = []
    worker = threading.Thread(target=lambda: elsewhere.append(
        fz.factorizer_for(A, perm, backend="pardiso")))
    worker.start()
    worker.join()
    assert elsewhere[0] is not first  # the idle ones are this thread's
    again = fz.factorizer_for(A, perm, backend="pardiso")
    assert again is first
    assert np.array_equal(again(A).solve(b), x)
    again.recycle()
    assert fz.factorizer_for(A, np.arange(n), backend="pardiso") is not first
    wider = (A + sp.csr_matrix(([1.0, 1.0], ([0, n - 1], [n - 1, 0])), shape=A.shape)).tocsr()
    assert fz.factorizer_for(wider, perm, backend="pardiso") is not first
    for k in range(fz.IDLE_KEPT + 2):
        fz.factorizer_for(grid_matrix(5 + k, 1.0), np.arange((5 + k) ** 2),
                          backend="pardiso").recycle()
    assert len(fz._idle()) == fz.IDLE_KEPT and first not in fz._idle().values()
    assert first._pardiso is None  # the oldest idle one was released
    monkeypatch.setattr(fz, "RECYCLE_MAX_BYTES", 0)
    big = fz.factorizer_for(A, perm, backend="pardiso")
    big(A)
    big.recycle()
    assert big._pardiso is None and big not in fz._idle().values()
    fz._idle().clear()


@pytest.mark.skipif("pardiso" not in BACKENDS, reason="MKL does not load here")
def test_an_analysis_on_more_threads_is_redone_before_a_factorisation_on_fewer():
    """PARDISO analysed on 2 threads and then factoring under a one-thread limit (a
    Factorizer made outside relax() and used inside it, or recycled so) crashed the
    process; the Factorizer now analyses again first, and solves as before."""
    from threadpoolctl import threadpool_limits

    from ase_sheet.factorization import mkl_threads

    A = grid_matrix(40, shift=1.0)
    n = A.shape[0]
    b = np.random.default_rng(5).standard_normal(n)
    with threadpool_limits(2, user_api="blas"):
        if mkl_threads() < 2:
            pytest.skip("one core: no analysis on two threads")
        fz = Factorizer(A, np.random.default_rng(6).permutation(n), backend="pardiso")
        x = fz(A).solve(b)
        assert fz._pardiso.threads == 2
    with threadpool_limits(1, user_api="blas"):
        y = fz(A).solve(b)
        assert fz._pardiso.threads == 1
    assert np.linalg.norm(y - x) <= 1e-12 * np.linalg.norm(x)


def test_the_backend_is_chosen_by_the_environment(monkeypatch):
    """The variable picks the backend; an unknown name, or PARDISO where MKL does not
    load, is an error, not a silent fallback."""
    A = grid_matrix(5, shift=1.0)
    monkeypatch.setenv(BACKEND_VARIABLE, "superlu")
    assert Factorizer(A, np.arange(A.shape[0])).backend == "superlu"
    monkeypatch.setenv(BACKEND_VARIABLE, "umfpack")
    with pytest.raises(ValueError, match="umfpack"):
        Factorizer(A, np.arange(A.shape[0]))
    monkeypatch.setenv(BACKEND_VARIABLE, "pardiso")
    monkeypatch.setattr(pardiso, "_MKL", [None])
    with pytest.raises(RuntimeError, match="pip install mkl"):
        Factorizer(A, np.arange(A.shape[0]))
    monkeypatch.delenv(BACKEND_VARIABLE)
    assert Factorizer(A, np.arange(A.shape[0])).backend == "superlu"  # the fallback


@pytest.mark.skipif("pardiso" not in BACKENDS, reason="MKL does not load here")
def test_newton_analyses_a_new_pattern_when_a_term_adds_couplings(monkeypatch):
    """SheetNewton's PARDISO factorizer was made for the first Hessian's pattern; a
    Hessian with a coupling outside it (a term whose couplings move) is factored after
    a new analysis, not refused."""
    from ase_sheet import SheetCalculator, hexagonal_sheet
    from ase_sheet.newton import SheetNewton

    monkeypatch.setenv(BACKEND_VARIABLE, "pardiso")  # also where CI asks for SuperLU

    atoms = hexagonal_sheet(4)
    atoms.calc = SheetCalculator(J=1.0)
    atoms.positions[:, 2] += 0.01 * np.sin(atoms.positions[:, 0])
    opt = SheetNewton(atoms, logfile=None)
    H = opt._reduce(atoms.calc.get_hessian(atoms))
    opt._refactor(H)
    first = opt._factorizer
    n = H.shape[0]
    extra = sp.csr_matrix(([1e-3, 1e-3], ([0, n - 1], [n - 1, 0])), shape=H.shape)
    opt._refactor((H + extra).tocsr())
    assert opt._factorizer is not first
    b = np.ones(n)
    M = opt._M
    assert np.linalg.norm(M @ opt._lu.solve(b) - b) <= 1e-9 * np.linalg.norm(b)


@pytest.mark.parametrize("setting", ["MKL_INTERFACE_LAYER=ILP64", "MKL_THREADING_LAYER=TBB"])
def test_mkl_settings_of_the_environment_cannot_break_newton(setting):
    """``MKL_INTERFACE_LAYER=ILP64`` failed every Newton step (PARDISO error -2); a
    threading layer whose library is missing ended the process.  The binding sets the
    layers it needs."""
    import os
    import subprocess
    import sys

    from ase_sheet.factorization import available_backends

    if "pardiso" not in available_backends():
        pytest.skip("MKL does not load here")
    code = ("from ase_sheet import meshes, SheetCalculator, clamped_edge, relax\n"
            "from ase_sheet.factorization import default_backend\n"
            "s = meshes.disc(8.0); s.set_constraint(clamped_edge(s))\n"
            "s.calc = SheetCalculator(k=1, J=1, pressure=1e-4)\n"
            "print(relax(s, log=None).status, default_backend())\n")
    var, value = setting.split("=")
    env = {k: v for k, v in os.environ.items() if k != "ASE_SHEET_FACTORIZATION"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**env, var: value}, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["converged", "pardiso"], out.stdout + out.stderr
