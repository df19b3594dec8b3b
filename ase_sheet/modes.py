"""The lowest modes of a state in the coordinates its constraints leave free, and what
they say: a minimum, a saddle (with its index), or undetermined (and why).

Vanishing forces make a stationary point, not a minimum: a flat disc compressed by a
clamped rim is stationary and unstable.  The Hessian is reduced with the map Newton
uses (:func:`~ase_sheet.linalg.reduction_matrix`: mirror symmetry, fixed and
constrained nodes), scaled so that its eigenvalues are curvatures per unit
displacement of the full sheet (d^2E / |dx|^2, k units), and factored once with
symmetric pivoting: the signs of the factor's diagonal are the inertia (Sylvester's
law), so the number of eigenvalues below ``-tol`` is exact whatever Lanczos finds.
The lowest eigenpairs then come from shift-invert Lanczos (ARPACK) on that factor.
Rigid motions the constraints leave free and the energy does not resist are
recognised (their curvature corrected for the residual forces) and named, and the
index is counted beside them (on their complement, from the same factor and one
solve per motion); other eigenvalues within ``tol`` of zero leave the verdict
undetermined.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.sparse as sp
from ase import Atoms

from .calculator import sheet_calculator
from .factorization import Factorizer, factorizer_for
from .linalg import PIVOT_FLOOR, ReducedHessian, order_for, reduction_matrix, shifted

#: Default tolerance on an eigenvalue, relative to the largest diagonal entry of the
#: reduced Hessian (k): curvatures within it of zero are not told from zero.  Free
#: rigid motions come out at ~1e-16 of it; the standard crescent's softest mode is
#: 7e-9 of it (docs/guide/modes.md), real and resolved.
RELATIVE_TOL = 1e-12

#: ARPACK's restarts at most (each up to 2k + 8 solves; relax()'s verdict on the standard
#: state takes 13 solves in all): a deep saddle of a flat annulus whose shift lay far
#: below its lowest eigenvalue once iterated for over 400 s.
ARPACK_MAXITER = 300

#: Seconds the Lanczos run of one verdict may take by default: none.  The restarts bound
#: the work in solves already; a wall-clock limit would make a verdict depend on how
#: fast and how loaded the host is (and cut a million-node sheet's short), so it is a
#: caller's choice (``time_limit``).
MODES_TIME_LIMIT: float | None = None


class _Unresolved(RuntimeError):
    """Lanczos stopped at its bound; ``index``: the inertia's count, known already."""

    def __init__(self, message: str, index: int | None):
        super().__init__(message)
        self.index = index


RIGID_MOTIONS = ("translation x", "translation y", "translation z",
                 "rotation about x", "rotation about y", "rotation about z")


@dataclass
class Verdict:
    """What a state is (:func:`lowest_modes`).

    ``kind``: "minimum", "saddle" or "undetermined"; ``index``: eigenvalues below
    ``-tol`` beside the free rigid motions (a saddle's index; exact, from the inertia);
    ``lowest``: the lowest eigenvalues found (k, ascending, recognised zero modes
    included); ``zero_modes``: the rigid motions left free that cost no energy; ``tol``
    (k); ``note``: why, in words; ``modes``: (m, N, 3) the mode shapes of ``lowest``
    (unit norm), not stored.
    """

    kind: str
    index: int
    lowest: list
    zero_modes: list
    tol: float
    note: str
    wall_time: float
    modes: np.ndarray | None = field(default=None, repr=False)

    def todict(self) -> dict:
        d = asdict(self)
        d.pop("modes")
        return d

    def line(self) -> str:
        """One line for a status report."""
        return verdict_line(self.todict())


def verdict_line(d: dict) -> str:
    """One line for a status report from a :meth:`Verdict.todict`."""
    low = ", ".join(f"{v:.3e}" for v in d["lowest"][:3])
    index = f" of index {d['index']}" if d["index"] else ""
    return f"{d['kind']}{index} (lowest eigenvalue(s) {low} k; {d['note']})"


def reduced_hessian(atoms: Atoms) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """(H_r (n, n), P (3N, n)): the Hessian (k units) in the coordinates the
    constraints leave free, dx = P dq, as Newton uses it.  NotImplementedError for a
    constraint the reduction does not handle."""
    P = reduction_matrix(atoms)
    return ReducedHessian(P)(atoms.calc.get_hessian(atoms)), P


def rigid_motions(positions: np.ndarray) -> dict[str, np.ndarray]:
    """Name -> (N, 3) unit displacement of the six rigid motions of ``positions``."""
    c = positions - positions.mean(axis=0)
    out = {}
    for k in range(3):
        t = np.zeros_like(c)
        t[:, k] = 1.0
        out[RIGID_MOTIONS[k]] = t
    for k in range(3):
        axis = np.zeros(3)
        axis[k] = 1.0
        out[RIGID_MOTIONS[3 + k]] = np.cross(axis, c)
    return {n: v / np.linalg.norm(v) for n, v in out.items() if np.linalg.norm(v) > 0}


def _factor(factorizer: Factorizer, A: sp.csr_matrix):
    """A's factor with symmetric pivoting: (factor, negatives), the count of negative
    pivots being A's count of negative eigenvalues (Sylvester); None for the count when
    the factorisation cannot tell (SuperLU pivoted off the diagonal, or a pivot at
    round-off)."""
    factor = factorizer(A)
    if factor.negative is None or factor.small:
        return factor, None
    return factor, factor.negative


def lowest_modes(atoms: Atoms, k: int = 4, tol: float | None = None,
                 order: np.ndarray | None = None,
                 time_limit: float | None = MODES_TIME_LIMIT) -> Verdict:
    """The verdict on ``atoms`` (its SheetCalculator's exact Hessian) from its ``k``
    lowest eigenpairs in the constraints' reduced coordinates; ``tol`` (k): curvatures
    within it of zero (default :data:`RELATIVE_TOL` times the largest diagonal entry).
    Costs one factorisation of the reduced Hessian and a shift-invert Lanczos run (more
    factorisations at a saddle, to get below its lowest eigenvalue).  ``order``: a
    fill-reducing order of the reduced coordinates to reuse (SheetNewton's ``order``).
    Lanczos is bounded (:data:`ARPACK_MAXITER` restarts, and ``time_limit`` seconds if
    given): past either the verdict is a saddle where the inertia shows one, else
    undetermined, and its note says why."""
    t0 = time.perf_counter()
    sheet_calculator(atoms, "lowest_modes")
    try:
        Hr, P = reduced_hessian(atoms)
    except NotImplementedError as exc:
        return Verdict("undetermined", 0, [], [], 0.0, str(exc), time.perf_counter() - t0)
    if Hr.shape[0] == 0:  # every coordinate fixed: nothing can move, nothing lowers E
        return Verdict("minimum", 0, [], [], 0.0, "no free coordinates",
                       time.perf_counter() - t0)
    M = (P.T @ P).tocsr()  # the metric of the reduced coordinates: |dx|^2 = dq^T M dq
    m = M.diagonal()
    if abs(M - sp.diags(m)).max() > 0 or not np.all(m > 0):
        return Verdict("undetermined", 0, [], [], 0.0, "the reduction's columns are not "
                       "orthogonal: no curvatures", time.perf_counter() - t0)
    d = 1.0 / np.sqrt(m)
    A = (sp.diags(d) @ Hr @ sp.diags(d)).tocsr()  # eigenvalues: d^2E / |dx|^2
    n = A.shape[0]
    scale = float(np.abs(A.diagonal()).max()) or 1.0
    tol = RELATIVE_TOL * scale if tol is None else float(tol)
    free = _zero_modes(atoms, P, Hr, m, tol)
    zero = list(free)
    # the free rigid motions in A's coordinates (y = sqrt(m) q, |y| = |dx|), orthonormal
    W = np.linalg.qr(np.stack([np.sqrt(m) * q for q in free.values()], axis=1))[0] \
        if free else None
    # past the free rigid motions, so that a soft mode beyond them is seen
    want = int(min(max(k, 2, len(zero) + 1), n))
    if n <= DENSE:
        w, V = np.linalg.eigh(A.toarray())
        vals, vecs = w[:want], V[:, :want]
        if W is None:
            index = int(np.count_nonzero(w < -tol))
        else:  # on the complement of the free rigid motions
            Z = np.linalg.qr(W, mode="complete")[0][:, W.shape[1]:]
            index = int(np.count_nonzero(np.linalg.eigvalsh(Z.T @ A.toarray() @ Z) < -tol))
    else:
        try:
            index, vals, vecs = _lowest_sparse(atoms, P, A, tol, min(want, n - 1), order,
                                               W, time_limit)
        except _Unresolved as exc:  # the index is known; the eigenvalues are not
            kind = "saddle" if exc.index else "undetermined"
            return Verdict(kind, int(exc.index or 0), [], [], tol, str(exc),
                           time.perf_counter() - t0)
        if index is None:
            return Verdict("undetermined", 0, [], [], tol, "the factorisation pivoted off "
                           "the diagonal: no inertia", time.perf_counter() - t0)
    want = len(vals)
    full = (P @ (d[:, None] * vecs)).T.reshape(want, len(atoms), 3)
    full /= np.linalg.norm(full.reshape(want, -1), axis=1)[:, None, None]
    soft = int(np.count_nonzero(np.abs(vals) <= tol))
    if index:
        kind, note = "saddle", f"{index} eigenvalue(s) below -{tol:.1e} k"
    elif soft > len(zero):
        kind = "undetermined"
        note = (f"{soft - len(zero)} curvature(s) within {tol:.1e} k of zero that are "
                "no rigid motion: flat to this tolerance, not shown to be a minimum")
    else:
        kind = "minimum"
        beside = " beside the free rigid motions" if np.any(vals < -tol) else ""
        note = f"no eigenvalue below {-tol:.1e} k{beside}" + (
            f"; free rigid motions: {', '.join(zero)}" if zero else "")
    return Verdict(kind, int(index), [float(v) for v in vals], zero, tol, note,
                   time.perf_counter() - t0, full)


#: Up to this many reduced coordinates the eigenvalues are found densely (exact, and
#: ARPACK needs k < n).
DENSE = 60

#: ARPACK's relative tolerance on the shift-inverted eigenvalues, with a Lanczos basis
#: of max(2 k + 8, 12) vectors: on the standard state (k = 2, relax()'s verdict) 13
#: solves instead of the 21 of the defaults (tol 0, i.e. machine precision, basis 20),
#: the eigenvalues the same to 1e-15 relative (round-off in them is ~3e-8 for the
#: lowest: the solve's backward error eps |A| over lambda 2e-8).
ARPACK_TOL = 1e-12


def _lowest_sparse(atoms: Atoms, P, A: sp.csr_matrix, tol: float, want: int, order,
                   W: np.ndarray | None = None,
                   time_limit: float | None = MODES_TIME_LIMIT):
    """(index, the ``want`` lowest eigenvalues, their vectors) of ``A``: the index from
    the inertia of A + tol I (on the complement of W's free rigid motions,
    :func:`_index_beside`), then shifts down to below the lowest eigenvalue and
    shift-invert Lanczos there; index None when the factor cannot tell."""
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigsh

    n = A.shape[0]
    Pc = P.tocsc()
    node = Pc.indices[Pc.indptr[:-1]] // 3
    perm = (order if order is not None and len(order) == n
            else order_for(atoms.positions[node, :2], A))
    factorizer = factorizer_for(A, perm, floor=PIVOT_FLOOR)
    try:
        sigma, index = -tol, None
        for _ in range(40):  # down to a shift below the lowest eigenvalue
            lu, negatives = _factor(factorizer, shifted(A, -sigma))
            if negatives is None:
                return None, None, None
            if index is None:  # eigenvalues below -tol
                index = _index_beside(negatives, lu.solve, W)
            if negatives == 0:
                break
            sigma *= 10.0
        deadline = None if time_limit is None else time.perf_counter() + time_limit

        def solve(v):
            if deadline is not None and time.perf_counter() > deadline:
                raise _Unresolved(f"Lanczos stopped after {time_limit:g} s (the time "
                                  "limit): no eigenvalues", index)
            return lu.solve(np.asarray(v, float).ravel())

        op = LinearOperator((n, n), dtype=float, matvec=solve)
        v0 = np.random.default_rng(0).standard_normal(n)  # ARPACK's own start is random
        try:
            vals, vecs = eigsh(A, k=want, sigma=sigma, which="LM", OPinv=op, v0=v0,
                               ncv=min(n, max(2 * want + 8, 12)), tol=ARPACK_TOL,
                               maxiter=ARPACK_MAXITER)
        except ArpackNoConvergence:
            raise _Unresolved(f"Lanczos did not converge in {ARPACK_MAXITER} restarts "
                              f"(shift {sigma:.2g} k): no eigenvalues", index) from None
    finally:
        factorizer.recycle()
    order = np.argsort(vals)
    return index, vals[order], vecs[:, order]


def _zero_modes(atoms: Atoms, P, Hr, m: np.ndarray, tol: float) -> dict[str, np.ndarray]:
    """Name -> reduced coordinates q (|P q| = 1) of the rigid motions the reduction
    keeps (dx = P dq exactly) that cost no energy: whose curvature, corrected for the
    residual forces, is within ``tol`` of zero.

    A rotation-invariant energy is constant along a rotation x(theta), so along its
    straight tangent u = dx/dtheta it curves by u.H.u = -g.(d^2x/dtheta^2) (g the
    gradient): zero only where the forces vanish.  A free sheet relaxed to fmax 1e-9
    has rotations curving by ~1e-11 k so (the boat of tests/test_meshes.py); the sum
    u.H.u + g.(d^2x/dtheta^2) is zero to round-off for any state."""
    g = -atoms.get_forces(apply_constraint=False)
    c = atoms.positions - atoms.positions.mean(axis=0)
    out = {}
    for name, u in rigid_motions(atoms.positions).items():
        q = (P.T @ u.ravel()) / m  # least squares: P's columns are orthogonal
        if np.linalg.norm(P @ q - u.ravel()) > 1e-8:
            continue  # the constraints forbid it
        curvature = float(q @ (Hr @ q))
        if name.startswith("rotation"):
            axis = np.eye(3)[RIGID_MOTIONS.index(name) - 3]
            speed = np.linalg.norm(np.cross(axis, c))  # u's normalisation
            curvature += float(np.sum(g * np.cross(axis, np.cross(axis, c)))) / speed**2
        if abs(curvature) / (q @ (m * q)) <= tol:
            out[name] = q
    return out


def _index_beside(negatives: int, solve, W: np.ndarray | None) -> int:
    """Eigenvalues below -tol of A on the complement of W's columns, from B = A + tol I's
    count of negative pivots and k solves with B: the inertia of B + c W W^T is
    In(B) + In(-I/c - W^T B^-1 W) - In(-I/c) (Haynsworth's additivity of Schur
    complements), so as c grows its negatives are negatives(B) + positives(G) - k,
    G = W^T B^-1 W."""
    if W is None:
        return negatives
    G = W.T @ np.column_stack([solve(w) for w in W.T])
    positives = int(np.count_nonzero(np.linalg.eigvalsh(0.5 * (G + G.T)) > 0))
    return negatives + positives - W.shape[1]
