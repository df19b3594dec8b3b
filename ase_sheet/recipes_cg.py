"""The paper's minimiser: Numerical Recipes' Polak-Ribiere conjugate gradients.

Liang minimised with the Numerical Recipes routine ``frprmn`` (Press et al., Numerical
Recipes in C, 2nd ed., Sec. 10.6): Polak-Ribiere directions, each followed by a line
minimisation (``linmin``: ``mnbrak`` brackets, ``brent`` refines to a fractional
tolerance of 2e-4 in the step length, energies only), and the stop

    2 |f_{k+1} - f_k| <= ftol (|f_{k+1}| + |f_k| + EPS),   EPS = 1e-10,

an energy criterion, not a force criterion.  :class:`RecipesCG` is that routine as an
ASE optimiser, one ``frprmn`` iteration per step, so every ASE observer, trajectory
and constraint works; ``history`` keeps each iteration's energy and criterion value so
one long run tells where every ``ftol`` would have stopped.
"""

from __future__ import annotations

import math

import numpy as np
from ase import Atoms
from ase.optimize.optimize import Optimizer

#: frprmn's EPS (Numerical Recipes 2nd ed.): guards the criterion when f -> 0.
EPS = 1.0e-10
_GOLD, _GLIMIT, _TINY = 1.618034, 100.0, 1.0e-20  # mnbrak
_CGOLD, _ZEPS, _ITMAX = 0.3819660, 1.0e-10, 100  # brent
LINMIN_TOL = 2.0e-4  # linmin's brent tolerance (~ sqrt of float precision)


def mnbrak(f, ax: float, bx: float):
    """Bracket a minimum of f (Numerical Recipes' mnbrak): (ax, bx, cx, fa, fb, fc)."""
    fa, fb = f(ax), f(bx)
    if fb > fa:
        ax, bx, fa, fb = bx, ax, fb, fa
    cx = bx + _GOLD * (bx - ax)
    fc = f(cx)
    while fb > fc:
        r = (bx - ax) * (fb - fc)
        q = (bx - cx) * (fb - fa)
        u = bx - ((bx - cx) * q - (bx - ax) * r) / (
            2.0 * math.copysign(max(abs(q - r), _TINY), q - r))
        ulim = bx + _GLIMIT * (cx - bx)
        if (bx - u) * (u - cx) > 0.0:
            fu = f(u)
            if fu < fc:
                return bx, u, cx, fb, fu, fc
            if fu > fb:
                return ax, bx, u, fa, fb, fu
            u = cx + _GOLD * (cx - bx)
            fu = f(u)
        elif (cx - u) * (u - ulim) > 0.0:
            fu = f(u)
            if fu < fc:
                bx, cx, u = cx, u, u + _GOLD * (u - cx)
                fb, fc, fu = fc, fu, f(u)
        elif (u - ulim) * (ulim - cx) >= 0.0:
            u = ulim
            fu = f(u)
        else:
            u = cx + _GOLD * (cx - bx)
            fu = f(u)
        ax, bx, cx = bx, cx, u
        fa, fb, fc = fb, fc, fu
    return ax, bx, cx, fa, fb, fc


def brent(f, ax: float, bx: float, cx: float, fbx: float, tol: float = LINMIN_TOL):
    """Brent's minimisation in a bracket (Numerical Recipes' brent): (xmin, fmin).
    ``fbx`` = f(bx), already known from the bracket (saves one evaluation)."""
    a, b = min(ax, cx), max(ax, cx)
    x = w = v = bx
    fx = fw = fv = fbx
    d = e = 0.0
    for _ in range(_ITMAX):
        xm = 0.5 * (a + b)
        tol1 = tol * abs(x) + _ZEPS
        tol2 = 2.0 * tol1
        if abs(x - xm) <= tol2 - 0.5 * (b - a):
            return x, fx
        if abs(e) > tol1:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            etemp, e = e, d
            if abs(p) >= abs(0.5 * q * etemp) or p <= q * (a - x) or p >= q * (b - x):
                e = a - x if x >= xm else b - x
                d = _CGOLD * e
            else:
                d = p / q
                u = x + d
                if u - a < tol2 or b - u < tol2:
                    d = math.copysign(tol1, xm - x)
        else:
            e = a - x if x >= xm else b - x
            d = _CGOLD * e
        u = x + d if abs(d) >= tol1 else x + math.copysign(tol1, d)
        fu = f(u)
        if fu <= fx:
            if u >= x:
                a = x
            else:
                b = x
            v, w, x = w, x, u
            fv, fw, fx = fw, fx, fu
        else:
            if u < x:
                a = u
            else:
                b = u
            if fu <= fw or w == x:
                v, w = w, u
                fv, fw = fw, fu
            elif fu <= fv or v == x or v == w:
                v, fv = u, fu
    raise RuntimeError("brent: too many iterations")


class RecipesCG(Optimizer):
    """Numerical Recipes' ``frprmn`` as an ASE optimiser (see the module docstring).

    ``ftol``: the routine's fractional energy tolerance; the run stops when it holds
    (``run(fmax=...)`` also stops at ``fmax``, in k a; pass ``fmax=0`` for the paper's
    stop alone).  After a run: ``history`` (one dict per iteration: energy, criterion
    value 2|df|/(|f1|+|f0|+EPS), evaluations so far), ``ftol_met``, ``evaluations``.
    """

    def __init__(self, atoms: Atoms, ftol: float = 1e-8, logfile="-", trajectory=None,
                 **kwargs):
        if not (np.isfinite(ftol) and ftol > 0):
            raise ValueError(f"ftol must be > 0, got {ftol!r}")
        self.ftol = float(ftol)
        super().__init__(atoms, None, logfile, trajectory, **kwargs)

    def initialize(self):
        self.history: list[dict] = []
        self.ftol_met = False
        self.evaluations = 0
        self._g = self._h = None
        self._fp = None

    def read(self):
        raise NotImplementedError("RecipesCG has no restart file")

    def todict(self):
        return {**super().todict(), "ftol": self.ftol}

    def _energy_at(self, x0, xi, t):
        self.atoms.set_positions((x0 + t * xi).reshape(-1, 3))
        self.evaluations += 1
        return self.atoms.get_potential_energy()

    def step(self):
        atoms = self.atoms
        if self._g is None:  # frprmn's set-up: xi = g = h = -grad f
            self._fp = atoms.get_potential_energy()
            self.evaluations += 1
            self._g = atoms.get_forces().ravel().copy()
            self._h = self._g.copy()
        x0 = atoms.get_positions().ravel()
        xi = self._h.copy()
        # linmin: bracket from (0, 1), brent to LINMIN_TOL, move to the minimum
        ax, bx, cx, _, fb, _ = mnbrak(lambda t: self._energy_at(x0, xi, t), 0.0, 1.0)
        xmin, fret = brent(lambda t: self._energy_at(x0, xi, t), ax, bx, cx, fb)
        atoms.set_positions((x0 + xmin * xi).reshape(-1, 3))  # fret is brent's f there
        crit = 2.0 * abs(fret - self._fp) / (abs(fret) + abs(self._fp) + EPS)
        self.history.append({"energy": fret, "criterion": crit,
                             "evaluations": self.evaluations})
        if crit <= self.ftol:
            self.ftol_met = True
            return
        self._fp = fret
        self.evaluations += 1  # dfunc
        xi_new = -atoms.get_forces().ravel()  # the gradient
        gg = float(self._g @ self._g)
        if gg == 0.0:
            self.ftol_met = True
            return
        dgg = float((xi_new + self._g) @ xi_new)  # Polak-Ribiere
        gam = dgg / gg
        self._g = -xi_new
        self._h = self._g + gam * self._h

    def gradient_converged(self, gradient) -> bool:
        return self.ftol_met or (self.fmax is not None and self.fmax > 0
                                 and super().gradient_converged(gradient))
