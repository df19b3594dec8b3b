"""How a relaxation stage stops: its status, and the guards that stop it early."""

from __future__ import annotations

import time
from enum import StrEnum

import numpy as np
from ase import Atoms

from ..faults import NonFinitePositions


class Status(StrEnum):
    """What a relaxation reached (a str: ``result.status == "converged"`` holds)."""

    CONVERGED = "converged"  # the criteria hold at a minimum (or a state not certified)
    SADDLE = "saddle"  # the criteria hold at a saddle
    NOT_CONVERGED = "not converged"  # fmax reached, the net force not balanced
    STALLED = "stalled"
    DIVERGED = "diverged"
    DEGENERATE = "degenerate"  # a collapsed triangle: a non-finite energy
    STEP_LIMIT = "step limit"
    LINE_SEARCH = "line search"  # SciPy's CG gave up
    UPHILL = "uphill"  # a prelude stayed above its start energy
    ABOVE_START = "above start"  # a prelude ended above its start energy


class Stop(RuntimeError):
    """A guard stopping a stage; ``status`` says why."""

    status = Status.NOT_CONVERGED


class Diverged(Stop):
    """The relaxation produced non-finite energies or forces, or nodes ran away."""

    status = Status.DIVERGED


class Stalled(Stop):
    """Neither the energy nor the largest force improved over a window of steps."""

    status = Status.STALLED


class Uphill(Stop):
    """A prelude kept the energy above its start (ASE's L-BFGS takes its steps without
    a line search)."""

    status = Status.UPHILL


class Progress:
    """Prints a line at most every ``every`` seconds (and at the end), numbered by the
    optimiser's own step count (the one the status line reports); a step is printed
    once (a stage that ends at its first step said it already)."""

    def __init__(self, atoms: Atoms, label: str, stream, every: float, t0: float, opt):
        self.atoms, self.label, self.stream, self.every = atoms, label, stream, every
        self.t0, self.opt = t0, opt
        self.last = -np.inf
        self.printed: int | None = None

    @property
    def step(self) -> int:
        return int(self.opt.nsteps)

    def __call__(self, force: bool = False) -> None:
        now = time.perf_counter()
        if self.stream is None or (not force and now - self.last < self.every) \
                or self.step == self.printed:
            return
        self.last, self.printed = now, self.step
        f = np.abs(self.atoms.get_forces()).max()
        e = self.atoms.get_potential_energy()
        self.stream.write(
            f"{self.label:>7s} step {self.step:7d}  E {e:.12e}  fmax {f:.3e}  "
            f"t {now - self.t0:7.1f} s\n"
        )
        self.stream.flush()


#: A prelude stops once its energy has stayed above the start's for this many steps
#: in a row: it is making the start worse, not better.  L-BFGS's first steps often
#: climb for a step or two and recover (continuation points of the crescent study:
#: +15-94 % at step 2), which must not count; the flat disc it wrecked stayed ~1e4
#: times above its start for its whole 2000-step stall window.
UPHILL_STEPS = 200


class Guard:
    """Stops a run whose nodes have run away (a FIRE or MD step far too large) before
    its state goes non-finite.  Also stops a run that makes no progress: no
    energy decrease beyond round-off and no new lowest fmax for ``window`` steps
    (an L-BFGS run on a sheet whose nodes had fallen into an attractive well once
    ran its 10^6 steps).  With ``uphill`` (a prelude), also stops a run whose energy
    stayed above the start's for :data:`UPHILL_STEPS` steps.  Keeps the last finite
    positions, so a step into a degenerate state can be undone."""

    def __init__(self, atoms: Atoms, window: int, uphill: bool = False):
        self.atoms = atoms
        pos = atoms.positions
        self.start_energy = atoms.get_potential_energy()
        self.uphill = uphill
        self.above = 0  # consecutive steps above the start energy
        self.scale = 1e3 * max(float(np.ptp(pos, axis=0).max()), 1.0)
        self.center = pos.mean(axis=0)
        self.step = 0
        self.window = window
        self.good = pos.copy()
        self.best_e = np.inf
        self.best_f = np.inf
        self.last_progress = 0

    def __call__(self) -> None:
        self.step += 1
        # non-finite energies or positions never get here: the calculator raises for
        # them (FloatingPointError, NonFinitePositions) and _run turns that into a status
        e = self.atoms.get_potential_energy()
        far = float(np.abs(self.atoms.positions - self.center).max())
        if far > self.scale:
            raise Diverged(
                f"diverged: a node moved {far:.3g} a from the sheet after step {self.step}"
            )
        self.above = self.above + 1 if e > self.start_energy else 0
        if self.uphill and self.above >= UPHILL_STEPS:
            raise Uphill(f"uphill: the energy stayed above its start ({self.start_energy:.6e})"
                         f" for {UPHILL_STEPS} steps (now {e:.6e}, step {self.step})")
        self.good = self.atoms.positions.copy()
        f = float(np.abs(self.atoms.get_forces()).max())
        progress = False
        if e < self.best_e - 1e-12 * abs(e):
            self.best_e, progress = e, True
        if f < 0.999 * self.best_f:
            self.best_f, progress = f, True
        if progress:
            self.last_progress = self.step
        elif self.step - self.last_progress >= self.window:
            raise Stalled(
                f"stalled: no energy or force progress over {self.window} steps "
                f"(energy {e:.10e}, fmax {f:.2e}, step {self.step})"
            )


def run_stage(opt, fmax: float, steps: int) -> tuple[Status | None, str]:
    """Run an optimiser; (None, "") if it ended by itself, else (status, why)."""
    from ase.optimize.sciopt import OptimizerConvergenceError

    try:
        opt.run(fmax=fmax, steps=steps)
    except OptimizerConvergenceError as exc:
        return Status.LINE_SEARCH, f"SciPy CG stopped: line search failed ({exc})"
    except FloatingPointError as exc:  # the calculator met a degenerate state
        return Status.DEGENERATE, f"degenerate: {exc}"
    except NonFinitePositions as exc:  # a step produced NaN or inf positions
        return Status.DIVERGED, f"diverged: {exc}"
    except Stop as exc:
        return exc.status, str(exc)
    except RuntimeError as exc:  # an optimiser's own give-up (no acceptable step, ...)
        return Status.NOT_CONVERGED, str(exc)
    return None, ""
