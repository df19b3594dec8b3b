"""A second-order optimiser for sheets: trust-region Newton on the exact sparse Hessian.

Works in the reduced coordinates q that the constraints leave free (x = x0 + P q):
MirrorSymmetry (masters only, plane nodes without y, the pin without x) and the ASE
constraints that act node by node (FixAtoms, FixCartesian, FixedPlane, FixedLine).
"""

from __future__ import annotations

import time
import zlib

import numpy as np
import scipy.sparse as sp
from ase import Atoms
from ase.constraints import FixAtoms, FixCartesian, FixedLine, FixedPlane
from ase.optimize.optimize import Optimizer

from .constraints import MirrorSymmetry

#: Relative energy change below which an energy difference is taken as round-off: a
#: sum of ~1e4-1e5 terms, each good to a few ulp, is good to ~1e-12 of its size.
ROUNDOFF = 1e-11


#: ASE constraints whose ``adjust_forces`` projects each node's force on its own (a
#: linear, node-by-node projection): :func:`reduction_matrix` reads that projection off
#: the constraint instead of knowing its parameters.  Others (FixCom, FixBondLength,
#: Hookean, ...) couple nodes or are not linear and are refused.
NODE_PROJECTIONS = (FixAtoms, FixCartesian, FixedPlane, FixedLine)

_MIRROR = np.diag([1.0, -1.0, 1.0])  # y -> -y: an image moves as its master, mirrored


def _forbidden(atoms: Atoms, c) -> np.ndarray:
    """(N, 3, 3) per-node Gram matrix (I - P)^T (I - P) of the directions constraint
    ``c`` forbids, with P its per-node force projection (read off ``adjust_forces``)."""
    n = len(atoms)
    cols = []
    for k in range(3):
        f = np.zeros((n, 3))
        f[:, k] = 1.0
        c.adjust_forces(atoms, f)
        cols.append(f)
    Q = np.eye(3) - np.stack(cols, axis=2)  # Q[i] = I - P_i
    return np.einsum("nki,nkj->nij", Q, Q)


def reduction_matrix(atoms: Atoms) -> sp.csr_matrix:
    """P (3N, n): symmetric, constraint-respecting displacements dx = P dq.

    Handles MirrorSymmetry (with its pin) and, alone or with it, the ASE constraints
    that act node by node (:data:`NODE_PROJECTIONS`: FixAtoms, FixCartesian,
    FixedPlane, FixedLine), in one way: each node's forbidden directions are read off
    the constraint's force projection, an image node forbids (mirrored) what its
    master may not do, and each free node gets one column per direction left.  Any
    other constraint raises ``NotImplementedError`` rather than being ignored.
    """
    n = len(atoms)
    G = np.zeros((n, 3, 3))  # per node: Gram matrix of the forbidden directions
    image_of = np.full(n, -1, dtype=np.int64)  # master -> its image
    is_image = np.zeros(n, dtype=bool)
    for c in atoms.constraints:
        if isinstance(c, MirrorSymmetry):
            image_of[c.pairs[:, 0]] = c.pairs[:, 1]
            is_image[c.pairs[:, 1]] = True
            G[c.plane, 1, 1] += 1.0
            if c.pin is not None:
                G[c.pin, 0, 0] += 1.0
        elif isinstance(c, NODE_PROJECTIONS):
            G += _forbidden(atoms, c)
        else:
            names = ", ".join(t.__name__ for t in (MirrorSymmetry, *NODE_PROJECTIONS))
            raise NotImplementedError(
                f"SheetNewton handles linear node-by-node constraints ({names}), not "
                f"{type(c).__name__}; relax with an ASE optimiser instead"
            )
    masters = np.flatnonzero(image_of >= 0)
    # a master may move only as its image may (the image follows it, mirrored)
    G[masters] += _MIRROR @ G[image_of[masters]] @ _MIRROR
    # one column per direction a free node keeps, in node order; axis-aligned nodes
    # (no constraint, FixAtoms, FixCartesian, the mirror's plane and pin) keep their
    # free Cartesian axes, the others an orthonormal basis of what is left
    diag = np.abs(G - G * np.eye(3)).max(axis=(1, 2)) == 0.0
    keep = (np.diagonal(G, axis1=1, axis2=2) == 0.0) & (diag & ~is_image)[:, None]
    general = np.flatnonzero(~diag & ~is_image)
    bases = {}
    for i in general:
        w, v = np.linalg.eigh(G[i])
        bases[i] = v[:, w <= 1e-12 * max(np.trace(G[i]), 1.0)]
    count = keep.sum(axis=1)
    for i, B in bases.items():
        count[i] = B.shape[1]
    start = np.cumsum(count) - count
    # the axis-aligned nodes at once: node i's kept axis c is its column start + rank
    node, axis = np.nonzero(keep)
    rank = (np.cumsum(keep, axis=1) - 1)[node, axis]
    rows, cols, vals = [3 * node + axis], [start[node] + rank], [np.ones(len(node))]
    for i, B in bases.items():
        r, j = np.nonzero(B)
        rows.append(3 * i + r)
        cols.append(start[i] + j)
        vals.append(B[r, j])
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    # an image repeats its master's columns, mirrored
    image = image_of[rows // 3]
    m = image >= 0
    axis_m = rows[m] % 3
    rows = np.concatenate([rows, 3 * image[m] + axis_m])
    cols = np.concatenate([cols, cols[m]])
    vals = np.concatenate([vals, np.diagonal(_MIRROR)[axis_m] * vals[m]])
    return sp.csr_matrix((vals, (rows, cols)), shape=(3 * n, int(count.sum())))


class ReducedHessian:
    """``P^T H P`` (n, n) for a fixed reduction P (3N, n), by one sparse product with
    H's values: which entries of H add (with which signs) into which entry of the
    reduced matrix is worked out once per pattern of H and reused while the pattern
    stays (a calculator's Hessian keeps its pattern): a sixth of the time of the two
    general sparse products it replaces (docs/cold_start.md)."""

    def __init__(self, P: sp.spmatrix):
        self.P = sp.csr_matrix(P)
        self._pattern: tuple[np.ndarray, np.ndarray] | None = None

    def _build(self, H: sp.csr_matrix) -> None:
        key = _fingerprint(self.P, with_data=True) + _fingerprint(H)
        hit = _REDUCTIONS.get(key)
        arrays = (self.P.indptr, self.P.indices, self.P.data, H.indptr, H.indices)
        if hit is not None and all(np.array_equal(x, y)
                                   for x, y in zip(hit["arrays"], arrays, strict=True)):
            self._G, self._indptr, self._indices = hit["G"], hit["indptr"], hit["indices"]
            self._pattern = hit["arrays"][3:]
            return
        self._map(H)
        _REDUCTIONS[key] = {"G": self._G, "indptr": self._indptr, "indices": self._indices,
                            "arrays": (self.P.indptr.copy(), self.P.indices.copy(),
                                       self.P.data.copy(), *self._pattern)}
        while len(_REDUCTIONS) > 2:
            del _REDUCTIONS[next(iter(_REDUCTIONS))]

    def _map(self, H: sp.csr_matrix) -> None:
        P, n3 = self.P, H.shape[0]
        prow = np.diff(P.indptr)
        rows = np.repeat(np.arange(n3), np.diff(H.indptr))
        cols = H.indices.astype(np.int64)

        if prow.max(initial=0) <= 1:  # each coordinate in at most one column (no oblique
            k2 = np.flatnonzero((prow[rows] == 1) & (prow[cols] == 1))  # constraint)
            pa, pb = P.indptr[rows[k2]], P.indptr[cols[k2]]
        else:
            def expand(k, i):
                # each (entry k, coordinate i) once per entry of P's row i: (k, P's entry)
                c = prow[i]
                k2 = np.repeat(k, c)
                first = np.repeat(np.cumsum(c) - c, c)
                at = P.indptr[i][np.repeat(np.arange(len(k)), c)]
                return k2, at + np.arange(len(k2)) - first

            k1, pa = expand(np.arange(len(cols)), rows)
            k2, pb = expand(k1, cols[k1])
            pa = np.repeat(pa, prow[cols[k1]])
        n = P.shape[1]
        keys = P.indices[pa].astype(np.int64) * n + P.indices[pb]
        uniq, entry = np.unique(keys, return_inverse=True)
        self._G = sp.csr_matrix((P.data[pa] * P.data[pb], (entry.ravel(), k2)),
                                shape=(len(uniq), len(cols)))
        self._indptr = np.searchsorted(uniq // n, np.arange(n + 1)).astype(np.int64)
        self._indices = (uniq % n).astype(np.int32)
        self._pattern = (H.indptr.copy(), H.indices.copy())

    def __call__(self, H: sp.spmatrix) -> sp.csr_matrix:
        H = sp.csr_matrix(H)
        if not H.has_sorted_indices:
            H = H.sorted_indices()
        known = self._pattern
        if known is None or not (np.array_equal(known[0], H.indptr)
                                 and np.array_equal(known[1], H.indices)):
            self._build(H)
        n = self.P.shape[1]
        return sp.csr_matrix((self._G @ H.data, self._indices, self._indptr), shape=(n, n))


def _lowest_ritz_value(H: sp.csr_matrix, steps: int = 100) -> float:
    """The lowest Ritz value of symmetric H from ``steps`` Lanczos iterations (fully
    reorthogonalised, from a constant vector): never below H's lowest eigenvalue, by
    Cauchy interlacing, however far from it, and at a fixed cost, which ARPACK run to
    convergence is not on a nearly singular H (docs/cold_start.md)."""
    from scipy.linalg import eigh_tridiagonal

    n = H.shape[0]
    steps = min(steps, n)
    Q = np.empty((steps, n))
    alpha, beta = np.empty(steps), np.empty(steps)
    q = np.full(n, 1.0 / np.sqrt(n))
    m = 0
    for j in range(steps):
        Q[j], m = q, j + 1
        w = H @ q
        alpha[j] = q @ w
        for _ in range(2):  # "twice is enough" (Parlett)
            w -= Q[:m].T @ (Q[:m] @ w)
        beta[j] = np.linalg.norm(w)
        if beta[j] <= 1e-12 * max(abs(alpha[j]), 1.0):
            break
        q = w / beta[j]
    return float(eigh_tridiagonal(alpha[:m], beta[:m - 1], eigvals_only=True,
                                  select="i", select_range=(0, 0))[0])


#: The last two reductions worked out, by the fingerprints of P and of H's pattern: a
#: study's every point builds a new SheetNewton on the same sheet (the map takes ~0.13 s
#: at side 60, a few Newton steps' saving).  A hit is confirmed array by array.
_REDUCTIONS: dict = {}


def _fingerprint(A: sp.csr_matrix, with_data: bool = False) -> tuple:
    arrays = (A.indptr, A.indices, A.data) if with_data else (A.indptr, A.indices)
    return (A.shape, A.nnz) + tuple(zlib.crc32(np.ascontiguousarray(x)) for x in arrays)


def dissection_order(xy: np.ndarray, graph: sp.csr_matrix, leaf: int = 25) -> np.ndarray:
    """A nested-dissection ordering of the unknowns of a sheet (n,) from their (n, 2)
    positions and the Hessian's pattern: halve along the longer extent, order the two
    halves first (recursively) and the separator between them last, down to ``leaf``
    unknowns.  For a 2-D mesh this keeps the fill of the factor low: factorisations
    faster than with SuperLU's MMD and COLAMD orderings on every sheet of
    ``benchmarks/bench_ordering.py`` (docs/bench_ordering.md), where leaves of 25
    instead of 200 unknowns cut factorisation and solve times by 8-35 %.  Any
    permutation is correct; this one is only faster."""
    graph = graph.tocsr()
    out: list[np.ndarray] = []

    def split(idx: np.ndarray) -> None:
        if len(idx) <= leaf:
            out.append(idx)
            return
        c = xy[idx]
        ax = 0 if np.ptp(c[:, 0]) >= np.ptp(c[:, 1]) else 1
        lo = c[:, ax] < np.median(c[:, ax])
        left, right = idx[lo], idx[~lo]
        if len(left) == 0 or len(right) == 0:
            out.append(idx)
            return
        touches = graph[right][:, left].getnnz(axis=1) > 0
        split(left)
        split(right[~touches])
        out.append(right[touches])

    split(np.arange(len(xy)))
    return np.concatenate(out)


class SheetNewton(Optimizer):
    """Trust-region Newton with the exact sparse Hessian, as an ASE Optimizer.

    Each step solves the trust-region subproblem min g.p + p.H.p/2, |p|_M <= Delta
    by Steihaug's truncated conjugate gradients (Nocedal & Wright, Alg. 7.2) in the
    reduced coordinates, preconditioned by a sparse LU of M = H_ref + sigma I taken at
    an earlier step.  The factorisation (~0.26 s at side 60) is reused while it keeps
    CG short and refreshed otherwise; a sparse matrix-vector product and a triangular
    solve (~12 ms) are all a CG iteration costs.  Negative curvature (away from the
    minimum) ends CG at the trust boundary; sigma is raised until M is positive
    definite, which the LU pivot signs show (with ``shift_bound``, from above a
    Lanczos bound when the first factorisation finds H indefinite).  Near the
    minimum M = H, CG takes one iteration and the method is plain Newton (quadratic
    convergence).

    Needs a calculator with ``get_hessian(atoms)`` (:class:`~ase_sheet.SheetCalculator`).
    ``maxstep`` caps the largest node displacement of a step (length units);
    ``net_tol`` (default: fmax) is the extra criterion on the net external force
    (term forces plus the pin reaction); ``refactor_on_poor_step`` (default: the class
    attribute) whether a poor step refreshes the preconditioner; ``shift_bound``:
    when the run's first factorisation fails, skip the shifts a Lanczos bound rules
    out (the same shift, fewer factorisations far from a minimum; up to about one
    factorisation's time wasted where H is only slightly indefinite, so off by
    default).
    Counters after a run:
    ``force_calls``, ``factorizations``, ``cg_iterations``, ``rejected``,
    ``shifts_skipped`` (shifts not tried, known from a Lanczos bound to leave M
    indefinite), ``gradient_judged`` (steps whose energy change was below round-off,
    :data:`ROUNDOFF`, and so were judged by the gradients instead); ``radius`` is Delta.
    """

    defaults = {**Optimizer.defaults, "maxstep": 2.0}
    grow = 2.0  # trust radius factor after a good step that hit the boundary
    shrink = 0.25  # ... after a poor or rejected step
    # A poor step also refreshes the preconditioner.  False refreshes it only when CG
    # needs many iterations: measured on the standard scene from its cone start,
    # 140 -> 33 factorisations and a Newton phase of 140-180 s -> 92 s, but a different
    # path can end in another local minimum, so the default keeps the path the published
    # states were computed with (docs/paper_study.md).
    refactor_on_poor_step = True

    def __init__(
        self,
        atoms: Atoms,
        restart=None,
        logfile="-",
        trajectory=None,
        maxstep: float | None = None,
        net_tol: float | None = None,
        max_cg: int = 40,
        refactor_on_poor_step: bool | None = None,
        shift_bound: bool = False,
        **kwargs,
    ):
        if refactor_on_poor_step is not None:
            self.refactor_on_poor_step = bool(refactor_on_poor_step)
        self.shift_bound = bool(shift_bound)
        self.maxstep = self.defaults["maxstep"] if maxstep is None else float(maxstep)
        self.net_tol = net_tol
        self.max_cg = int(max_cg)
        super().__init__(atoms, restart, logfile, trajectory, **kwargs)
        self.P = reduction_matrix(atoms)
        self.PT = self.P.T.tocsr()
        self._reduce = ReducedHessian(self.P)
        self._perm = None  # fill-reducing order, from the first Hessian's pattern
        self.radius = None
        self.sigma = 0.0
        self._lu = None
        self._M = None
        self.force_calls = 0
        self.factorizations = 0
        self.cg_iterations = 0
        self.rejected = 0
        self.shifts_skipped = 0
        self.gradient_judged = 0
        self.t_hessian = 0.0
        self.t_factor = 0.0

    def initialize(self):
        pass

    def read(self):
        raise NotImplementedError("SheetNewton has no restart file; restart from the atoms")

    def todict(self):
        d = super().todict()
        d["net_tol"] = self.net_tol
        return d

    # ------------------------------------------------------------- convergence
    def release(self) -> None:
        """Drop the factorisation and the matrix it factored (their memory); a later
        step factors again."""
        self._lu = self._M = None

    @property
    def order(self) -> np.ndarray | None:
        """The fill-reducing order of the reduced coordinates (None before the first
        factorisation): what a later factorisation on this sheet can reuse."""
        return self._perm

    def net_external_force(self) -> np.ndarray:
        """Sum of the external terms' forces plus the pin reaction (3,)."""
        return net_external_force(self.atoms)

    def gradient_converged(self, gradient) -> bool:
        if not super().gradient_converged(gradient):
            return False
        tol = self.fmax if self.net_tol is None else self.net_tol
        return bool(np.abs(self.net_external_force()).max() <= tol)

    # ------------------------------------------------------------- linear algebra
    def _refactor(self, H: sp.csr_matrix) -> None:
        from scipy.sparse.linalg import splu

        t = time.perf_counter()
        scale = float(np.abs(H.diagonal()).max()) or 1.0
        sigma = self.sigma
        eye = sp.identity(H.shape[0], format="csr")
        if self._perm is None:
            # each unknown sits at its node's (x, y): the first row of its column in P
            P = self.P.tocsc()
            node = P.indices[P.indptr[:-1]] // 3
            self._perm = dissection_order(self.atoms.positions[node, :2], H)
            self._iperm = np.empty_like(self._perm)
            self._iperm[self._perm] = np.arange(len(self._perm))
        perm = self._perm
        for _ in range(40):
            M = (H + sigma * eye).tocsr() if sigma else H.tocsr()
            self.factorizations += 1
            lu = splu(
                M[perm][:, perm].tocsc(),
                permc_spec="NATURAL",
                diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )
            # symmetric pivoting: U's diagonal is D of M = L D L^T, so its signs are M's inertia
            if np.array_equal(lu.perm_r, lu.perm_c) and np.all(lu.U.diagonal() > 0):
                break
            if sigma == 0.0 and self.shift_bound and not self.factorizations - 1:
                # the run's first factorisation failed: skip the shifts that cannot
                # work (sigma below -lambda_min(H) leaves M indefinite, and Lanczos'
                # lowest Ritz value theta >= lambda_min bounds them): the shift reached
                # is the same, with up to eight factorisations fewer from a far start
                floor = 0.99 * -_lowest_ritz_value(H)
                while max(10.0 * sigma, 1e-9 * scale) < floor:
                    sigma = max(10.0 * sigma, 1e-9 * scale)
                    self.shifts_skipped += 1
            sigma = max(10.0 * sigma, 1e-9 * scale)
        else:
            raise RuntimeError("SheetNewton: could not make the preconditioner positive definite")
        self._lu, self._M = lu, M
        self.sigma = sigma / 10.0 if sigma > 1e-12 * scale else 0.0
        self.t_factor += time.perf_counter() - t

    def _steihaug(self, H, g: np.ndarray, radius: float,
                  trace: list | None = None) -> tuple[np.ndarray, int, bool]:
        """Truncated PCG for the trust-region step: (p, iterations, hit boundary).

        ``trace``: a list that receives each iteration's (z, d, d.H.d, z_new, |z_new|_M^2,
        converged); given back non-empty (the same H, g and preconditioner, a smaller
        radius: a rejected step), the iterations are replayed from it instead of
        recomputed — the same arithmetic, so the same step bit for bit, without solves.
        """
        M = self._M

        def to_boundary(z, d):
            # tau >= 0 with |z + tau d|_M = radius
            Md, Mz = M @ d, M @ z
            a, b, c = d @ Md, 2 * (z @ Md), z @ Mz - radius**2
            return (-b + np.sqrt(max(b * b - 4 * a * c, 0.0))) / (2 * a)

        if trace:
            # a smaller radius ends the same iterations at or before where they ended
            for it, (z, d, dHd, z_new, zz, done) in enumerate(trace, 1):
                if dHd <= 0 or zz >= radius**2:
                    return z + to_boundary(z, d) * d, it, True
                if done:
                    return z_new.copy(), it, False
            return trace[-1][3].copy(), len(trace), False
        record = trace.append if trace is not None else (lambda item: None)
        lu, perm, iperm = self._lu, self._perm, self._iperm

        def solve(v):
            return lu.solve(v[perm])[iperm]

        gnorm = float(np.linalg.norm(g))
        tol = min(0.5, np.sqrt(gnorm)) * gnorm
        z = np.zeros_like(g)
        r = g.copy()
        y = solve(r)
        d = -y
        ry = float(r @ y)

        for it in range(1, self.max_cg + 1):
            Hd = H @ d
            dHd = float(d @ Hd)
            if dHd <= 0:
                record((z, d, dHd, None, np.inf, False))
                return z + to_boundary(z, d) * d, it, True
            alpha = ry / dHd
            z_new = z + alpha * d
            zz = float(z_new @ (M @ z_new))
            if zz >= radius**2:
                record((z, d, dHd, z_new, zz, False))
                return z + to_boundary(z, d) * d, it, True
            r = r + alpha * Hd
            done = float(np.linalg.norm(r)) <= tol
            record((z, d, dHd, z_new, zz, done))
            if done:  # a copy: the caller scales its step in place, the trace keeps it
                return z_new.copy(), it, False
            y = solve(r)
            ry_new = float(r @ y)
            d = -y + (ry_new / ry) * d
            ry = ry_new
            z = z_new
        return z.copy(), self.max_cg, False

    # ------------------------------------------------------------- the step
    def step(self):
        atoms = self.atoms
        x0 = atoms.get_positions().ravel()
        e0 = atoms.get_potential_energy()
        g = -(self.PT @ atoms.get_forces(apply_constraint=False).ravel())
        t = time.perf_counter()
        H = self._reduce(atoms.calc.get_hessian(atoms))
        self.t_hessian += time.perf_counter() - t
        if self._lu is None:
            self._refactor(H)
        if self.radius is None:
            self.radius = max(np.sqrt(2.0 * abs(e0)), 1e-6)
        trace: list = []  # this step's CG iterations, for a retry with a smaller radius
        for _ in range(50):
            replay = bool(trace)
            p, its, boundary = self._steihaug(H, g, self.radius, trace)
            if not replay:
                self.cg_iterations += its
            dx = self.P @ p
            big = float(np.abs(dx).max())
            if big > self.maxstep:
                p *= self.maxstep / big
                dx *= self.maxstep / big
            pred = float(g @ p + 0.5 * p @ (H @ p))
            atoms.set_positions((x0 + dx).reshape(-1, 3))
            self.force_calls += 1
            e1 = atoms.get_potential_energy()
            ared = e1 - e0
            if max(abs(ared), abs(pred)) <= ROUNDOFF * max(abs(e0), abs(e1)):
                # the energy difference is round-off: judge the step by the gradients,
                # (g0 + g1).p / 2 (trapezoidal rule, exact for a quadratic energy)
                g1 = -(self.PT @ atoms.get_forces(apply_constraint=False).ravel())
                ared = 0.5 * float((g + g1) @ p)
                self.gradient_judged += 1
                ok = ared <= 0.0
            else:
                ok = e1 <= e0 + 1e-13 * max(abs(e0), 1e-300)
            if ok and pred < 0:
                rho = ared / pred
                if rho > 0.75 and boundary:
                    self.radius *= self.grow
                elif rho < 0.25:
                    self.radius *= self.shrink
                if its >= self.max_cg // 2 or (self.refactor_on_poor_step and rho < 0.25):
                    self._lu = None  # CG struggled: refactor at the next point
                return
            self.rejected += 1
            atoms.set_positions(x0.reshape(-1, 3))
            self.radius *= self.shrink
            if its > 1 and self.refactor_on_poor_step:
                self._refactor(H)
                trace.clear()  # a new preconditioner: new iterations
        raise RuntimeError("SheetNewton: no acceptable step after 50 trust-radius reductions")


def net_external_force(atoms: Atoms) -> np.ndarray:
    """Net external force on the sheet: term forces plus support reactions, (3,).

    Elastic forces sum to zero, and each support (the mirror pin, FixAtoms) supplies
    minus the force on the coordinates it holds, so this equals the sum of the
    constrained forces over all nodes.  It vanishes at equilibrium; a state whose
    every node is below ``fmax`` can still have it large (a collective soft-mode
    residual), which is why relax() checks both.
    """
    return atoms.get_forces().sum(axis=0)
