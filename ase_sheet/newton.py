"""A second-order optimiser for sheets: trust-region Newton on the exact sparse Hessian.

Works in the reduced coordinates q that the constraints leave free (x = x0 + P q):
MirrorSymmetry (masters only, plane nodes without y, the pin without x) and the ASE
constraints that act node by node (FixAtoms, FixCartesian, FixedPlane, FixedLine).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
from ase import Atoms
from ase.optimize.optimize import Optimizer

from .convergence import net_external_force
from .factorization import Factor, Factorizer, PatternError, factorizer_for
from .linalg import (
    PIVOT_FLOOR,
    ReducedHessian,
    order_for,
    reduction_matrix,
    shifted_factor,
)

#: Relative energy change below which an energy difference is taken as round-off: a
#: sum of ~1e4-1e5 terms, each good to a few ulp, is good to ~1e-12 of its size.
ROUNDOFF = 1e-11


class SheetNewton(Optimizer):
    """Trust-region Newton with the exact sparse Hessian, as an ASE Optimizer.

    Each step solves the trust-region subproblem min g.p + p.H.p/2, |p|_M <= Delta
    by Steihaug's truncated conjugate gradients (Nocedal & Wright, Alg. 7.2) in the
    reduced coordinates, preconditioned by a sparse symmetric factorisation of
    M = H_ref + sigma I taken at an earlier step (:mod:`~ase_sheet.factorization`:
    MKL PARDISO where it loads, else SuperLU).  The factorisation is reused while it
    keeps CG short and refreshed otherwise; a sparse matrix-vector product and a
    triangular solve are all a CG iteration costs.  Negative curvature (away from the
    minimum) ends CG at the trust boundary; sigma is raised until M is positive
    definite, which the factor's pivot signs show (with ``shift_bound``, from above a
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

    defaults = {**Optimizer.defaults, "maxstep": 1.0}
    grow = 2.0  # trust radius factor after a good step that hit the boundary
    shrink = 0.25  # ... after a poor or rejected step
    # A poor step also refreshes the preconditioner.  False refreshes it only when CG
    # needs many iterations: measured on the standard scene from its cone start,
    # 140 -> 33 factorisations and a Newton phase of 140-180 s -> 92 s, but a different
    # path can end in another local minimum, so the default keeps the path the published
    # states were computed with (docs/results/paper_study.md).
    refactor_on_poor_step = True
    # CG iterations after which the preconditioner is refreshed at the next point, per
    # factorisation backend: about a factorisation's cost in solves at side 60 (SuperLU
    # 0.29 s against 8-11 ms a solve, PARDISO 0.07-0.11 s).  With PARDISO, 20 -> 10
    # took a continuation point from 1.85-2.02 s to 1.30-1.38 s (5: 1.28 s;
    # docs/benchmarks/factorization.md).
    refactor_cg = {"superlu": 20, "pardiso": 10}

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
        # fill-reducing order, from the first Hessian's pattern
        self._perm: np.ndarray | None = None
        # its backend's analysis of that pattern, kept
        self._factorizer: Factorizer | None = None
        self.radius = None
        self.sigma = 0.0
        self._lu: Factor | None = None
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
        step factors again.  The analysis of the pattern is recycled
        (:func:`~ase_sheet.factorization.factorizer_for`): the verdict and the next
        relaxation of the sheet reuse it."""
        self._lu = self._M = None
        if self._factorizer is not None:
            self._factorizer.recycle()
            self._factorizer = None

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
        t = time.perf_counter()
        if self._perm is None:
            # each unknown sits at its node's (x, y): the first row of its column in P
            P = self.P.tocsc()
            node = P.indices[P.indptr[:-1]] // 3
            self._perm = order_for(self.atoms.positions[node, :2], H)
        perm = self._perm
        if self._factorizer is None:
            self._factorizer = factorizer_for(H, perm, floor=PIVOT_FLOOR, definite=True)
        first = self.factorizations == 0
        self._lu = None  # a backend keeps one factor per analysis: the old one goes
        try:
            lu, M, sigma, tries, skipped = shifted_factor(
                H, self.sigma, perm, bound=self.shift_bound and first,
                factorizer=self._factorizer)
        except PatternError:  # a term's couplings moved (contacts): analyse the new pattern
            self._factorizer.release()
            self._factorizer = factorizer_for(H, perm, floor=PIVOT_FLOOR, definite=True)
            lu, M, sigma, tries, skipped = shifted_factor(
                H, self.sigma, perm, bound=self.shift_bound and first,
                factorizer=self._factorizer)
        self.factorizations += tries
        self.shifts_skipped += skipped
        self._lu, self._M = lu, M
        scale = float(np.abs(H.diagonal()).max()) or 1.0
        self.sigma = sigma / 10.0 if sigma > 1e-12 * scale else 0.0
        self.t_factor += time.perf_counter() - t

    def _steihaug(self, H, g: np.ndarray, radius: float,
                  trace: list | None = None) -> tuple[np.ndarray, int, bool]:
        """Truncated PCG for the trust-region step: (p, iterations, hit boundary).

        The M-norms of the iterate and the direction follow from CG's own scalars
        (Conn, Gould & Toint, Trust-Region Methods, Sec. 7.5.1: |z + a d|_M^2,
        z.M.d and d.M.d by recurrence), so an iteration costs one product with H and
        one solve, no product with M.
        ``trace``: a list that receives each iteration's (z, d, d.H.d, z_new, |z_new|_M^2,
        converged, (z.M.z, z.M.d, d.M.d)); given back non-empty (the same H, g and
        preconditioner, a smaller radius: a rejected step), the iterations are replayed
        from it instead of recomputed — the same arithmetic, so the same step bit for
        bit, without solves.
        """

        def to_boundary(norms):
            # tau >= 0 with |z + tau d|_M = radius
            zz, zd, dd = norms
            a, b, c = dd, 2 * zd, zz - radius**2
            return (-b + np.sqrt(max(b * b - 4 * a * c, 0.0))) / (2 * a)

        if trace:
            # a smaller radius ends the same iterations at or before where they ended
            for it, (z, d, dHd, z_new, zz, done, norms) in enumerate(trace, 1):
                if dHd <= 0 or zz >= radius**2:
                    return z + to_boundary(norms) * d, it, True
                if done:
                    return z_new.copy(), it, False
            return trace[-1][3].copy(), len(trace), False
        record = trace.append if trace is not None else (lambda item: None)
        assert self._lu is not None  # factored before the step
        solve = self._lu.solve

        gnorm = float(np.linalg.norm(g))
        tol = min(0.5, np.sqrt(gnorm)) * gnorm
        z = np.zeros_like(g)
        r = g.copy()
        y = solve(r)
        d = -y
        ry = float(r @ y)
        zMz, zMd, dMd = 0.0, 0.0, ry  # d = -y: d.M.d = y.r

        for it in range(1, self.max_cg + 1):
            norms = (zMz, zMd, dMd)
            Hd = H @ d
            dHd = float(d @ Hd)
            if dHd <= 0:
                record((z, d, dHd, None, np.inf, False, norms))
                return z + to_boundary(norms) * d, it, True
            alpha = ry / dHd
            z_new = z + alpha * d
            zz = zMz + 2 * alpha * zMd + alpha**2 * dMd
            if zz >= radius**2:
                record((z, d, dHd, z_new, zz, False, norms))
                return z + to_boundary(norms) * d, it, True
            r = r + alpha * Hd
            done = float(np.linalg.norm(r)) <= tol
            record((z, d, dHd, z_new, zz, done, norms))
            if done:  # a copy: the caller scales its step in place, the trace keeps it
                return z_new.copy(), it, False
            y = solve(r)
            ry_new = float(r @ y)
            beta = ry_new / ry
            d = -y + beta * d
            # z_new.M.y_new = z_new.r_new = 0 and d.M.y_new = d.r_new = 0 in exact CG
            zMd = beta * (zMd + alpha * dMd)
            dMd = ry_new + beta**2 * dMd
            zMz = zz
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
        # The trust region is in the preconditioner's norm: along a direction H (and so
        # M) barely resists, a step of any radius is long, and only maxstep bounds it.
        # A rejected step that maxstep cut shrinks that bound too (a sheet resting
        # on a one-sided support has such a direction: it can lift off).
        cap = self.maxstep
        for _ in range(50):
            replay = bool(trace)
            p, its, boundary = self._steihaug(H, g, self.radius, trace)
            if not replay:
                self.cg_iterations += its
            dx = self.P @ p
            big = float(np.abs(dx).max())
            capped = big > cap
            if capped:
                p *= cap / big
                dx *= cap / big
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
                limit = min(self.refactor_cg[self._factorizer.backend], self.max_cg // 2)
                if its >= limit or (self.refactor_on_poor_step and rho < 0.25):
                    self._lu = None  # CG struggled: refactor at the next point
                return
            self.rejected += 1
            atoms.set_positions(x0.reshape(-1, 3))
            self.radius *= self.shrink
            if capped:
                cap *= self.shrink
            if its > 1 and self.refactor_on_poor_step:
                self._refactor(H)
                trace.clear()  # a new preconditioner: new iterations
        raise RuntimeError("SheetNewton: no acceptable step after 50 trust-radius reductions")
