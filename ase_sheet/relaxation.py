"""relax(): one call for every relaxation method, with honest convergence reporting.

Methods (lattice units: forces in k a, lengths in a):

* ``"newton"`` (default): :class:`~ase_sheet.newton.SheetNewton`, the damped Newton
  method on the exact Hessian.  Far from the minimum a Newton step at side 60 costs
  a sparse factorisation (~0.5 s), while an L-BFGS step costs ~5 ms, so by default
  an L-BFGS prelude runs until ``prelude_fmax``; ``prelude=None`` gives pure Newton.
* ``"cg"``: ``ase.optimize.sciopt.SciPyFminCG``, the paper's method.
* ``"lbfgs"``: ASE ``LBFGS`` with ``alpha=1`` (initial Hessian k, not ASE's 70 eV/A^2),
  ``maxstep=0.5`` a.
* ``"fire"``: ASE ``FIRE`` with ``dt=0.2``, ``maxstep=0.5`` a.

Convergence is declared only when the largest constrained force is <= ``fmax`` AND
the external forces balance: |sum of term forces + pin reaction| <= ``net_tol``
(default ``fmax``).  Anything else is a returned status plus a warning.
"""

from __future__ import annotations

import math
import numbers
import sys
import time
import warnings
from contextlib import ExitStack
from dataclasses import asdict, dataclass, field

import numpy as np
from ase import Atoms

from .calculator import NonFinitePositions
from .modes import lowest_modes
from .newton import SheetNewton, net_external_force
from .outputs import check_output, replacing

METHODS = ("newton", "cg", "lbfgs", "fire")


class ConvergenceWarning(UserWarning):
    """A relaxation stopped before its convergence criteria held."""


@dataclass
class RelaxResult:
    """What a relaxation reached (lattice units) and which criteria held."""

    method: str
    converged: bool
    #: "converged" (a minimum, or not certified), "saddle" (forces met at a saddle),
    #: "stalled", "diverged", "degenerate", "step limit", "line search" (SciPy CG gave
    #: up) or "not converged" (fmax reached, net force not balanced)
    status: str
    fmax_ok: bool
    net_ok: bool
    fmax: float
    net_force: list
    energy: float
    steps: int
    force_calls: int
    wall_time: float
    target_fmax: float
    target_net: float
    message: str = ""
    stages: list = field(default_factory=list)
    #: what the final state is (:class:`~ase_sheet.modes.Verdict`'s dict: minimum,
    #: saddle, undetermined, its lowest eigenvalue), None where not certified
    verdict: dict | None = None
    #: how often Newton stepped off a saddle along its lowest mode and went on
    saddle_escapes: int = 0

    def todict(self) -> dict:
        return asdict(self)


class _Progress:
    """Prints a line at most every ``every`` seconds (and at the end), numbered by the
    optimiser's own step count (the one the status line reports)."""

    def __init__(self, atoms: Atoms, label: str, stream, every: float, t0: float, opt):
        self.atoms, self.label, self.stream, self.every = atoms, label, stream, every
        self.t0, self.opt = t0, opt
        self.last = -np.inf

    @property
    def step(self) -> int:
        return int(self.opt.nsteps)

    def __call__(self, force: bool = False) -> None:
        now = time.perf_counter()
        if self.stream is None or (not force and now - self.last < self.every):
            return
        self.last = now
        f = np.abs(self.atoms.get_forces()).max()
        e = self.atoms.get_potential_energy()
        self.stream.write(
            f"{self.label:>7s} step {self.step:7d}  E {e:.12e}  fmax {f:.3e}  "
            f"t {now - self.t0:7.1f} s\n"
        )
        self.stream.flush()


class Diverged(RuntimeError):
    """The relaxation produced non-finite energies or forces, or nodes ran away."""


class Stalled(RuntimeError):
    """Neither the energy nor the largest force improved over a window of steps."""


class Uphill(RuntimeError):
    """A prelude kept the energy above its start (ASE's L-BFGS takes its steps without
    a line search)."""


#: A prelude stops once its energy has stayed above the start's for this many steps
#: in a row: it is making the start worse, not better.  L-BFGS's first steps often
#: climb for a step or two and recover (continuation points of the crescent study:
#: +15-94 % at step 2), which must not count; the flat disc it wrecked stayed ~1e4
#: times above its start for its whole 2000-step stall window.
UPHILL_STEPS = 200


class _Guard:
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


def convergence_of(atoms: Atoms, fmax: float | None = None, net_tol: float | None = None) -> dict:
    """Is this state converged?  Judged from the state itself: its largest constrained
    force and its net external force, against ``fmax`` / ``net_tol`` (default: the
    targets of the ``atoms.info["relaxation"]`` record if there is one, else relax()'s
    default 1e-9 k a).  A record that does not describe this state (its fmax differs
    from the state's: the positions moved since) is reported, never trusted.

    Returns {"converged", "fmax", "net_force", "target_fmax", "target_net", "note"}.
    """
    record = atoms.info.get("relaxation") or {}
    if fmax is None:
        fmax = float(record.get("target_fmax", 1e-9))
    if net_tol is None:
        net_tol = float(record.get("target_net", fmax))
    f = float(np.abs(atoms.get_forces()).max())
    net = float(np.abs(net_external_force(atoms)).max())
    converged = f <= fmax and net <= net_tol
    if not record:
        note = "judged from the state (no relaxation record)"
    elif abs(float(record.get("fmax", np.nan)) - f) > 1e-6 * max(f, 1e-300) + 1e-15:
        note = (f"judged from the state; its relaxation record is stale (record fmax "
                f"{record.get('fmax'):.2e}, state {f:.2e}): the positions moved since")
    else:
        note = f"judged from the state; matches its relaxation record ({record.get('method')})"
    return {"converged": bool(converged), "fmax": f, "net_force": net,
            "target_fmax": fmax, "target_net": net_tol, "note": note}


def _certify(atoms: Atoms, opt):
    """The verdict on ``atoms``, reusing the optimiser's fill-reducing order; the
    optimiser's own factor is released first, so that two factorisations of a large
    sheet are never held at once."""
    if isinstance(opt, SheetNewton):
        opt.release()
    return lowest_modes(atoms, k=1, order=getattr(opt, "order", None))


#: Saddles a relaxation steps off before it reports the one it stands on.
MAX_ESCAPES = 5


def _step_off(atoms: Atoms, verdict) -> bool:
    """Move ``atoms`` off a saddle along its lowest mode: the largest node by 0.05 a,
    then less, the sign of the lower energy; False (positions kept) when neither sign
    lowers the energy (the mode's curvature is below round-off)."""
    mode = verdict.modes[0]
    x0 = atoms.positions.copy()
    e0 = atoms.get_potential_energy()
    amplitude = 0.05 / float(np.abs(mode).max())
    for _ in range(8):
        trials = []
        for sign in (1.0, -1.0):
            atoms.positions = x0 + sign * amplitude * mode
            trials.append((atoms.get_potential_energy(), sign))
        e, sign = min(trials)
        if e < e0:
            atoms.positions = x0 + sign * amplitude * mode
            return True
        amplitude /= 4.0
    atoms.positions = x0
    return False


def _evaluations(atoms: Atoms) -> int:
    return int(getattr(atoms.calc, "n_evaluations", 0))


def make_optimizer(method: str, atoms: Atoms, **kw):
    """An ASE optimiser for ``method`` with the lattice-unit settings above, for users
    who drive ASE themselves (``opt = make_optimizer("lbfgs", atoms); opt.run(...)``).
    ``kw``: ``maxstep`` (a), ``dt`` (FIRE), ``net_tol``, ``refactor_on_poor_step`` and
    ``shift_bound`` (Newton)."""
    from ase.optimize import FIRE, LBFGS
    from ase.optimize.sciopt import SciPyFminCG

    if method == "lbfgs":
        return LBFGS(atoms, logfile=None, maxstep=kw.get("maxstep", 0.5), alpha=1.0, memory=20)
    if method == "fire":
        return FIRE(atoms, logfile=None, dt=kw.get("dt", 0.2), maxstep=kw.get("maxstep", 0.5))
    if method == "cg":
        return SciPyFminCG(atoms, logfile=None, alpha=1.0)
    if method == "newton":
        return SheetNewton(
            atoms, logfile=None, maxstep=kw.get("maxstep", 1.0), net_tol=kw.get("net_tol"),
            max_cg=kw.get("max_cg", 40), refactor_on_poor_step=kw.get("refactor_on_poor_step"),
            shift_bound=kw.get("shift_bound", False),
        )
    raise ValueError(f"method must be one of {METHODS}, got {method!r}")


def _run(opt, fmax: float, steps: int) -> str:
    """Run an optimiser; return '' or why it stopped early."""
    from ase.optimize.sciopt import OptimizerConvergenceError

    try:
        opt.run(fmax=fmax, steps=steps)
    except OptimizerConvergenceError as exc:
        return f"SciPy CG stopped: line search failed ({exc})"
    except FloatingPointError as exc:  # the calculator met a degenerate state
        return f"degenerate: {exc}"
    except NonFinitePositions as exc:  # a step produced NaN or inf positions
        return f"diverged: {exc}"
    except RuntimeError as exc:
        return str(exc)
    return ""


#: Options each method's optimiser takes through ``relax(**options)``.
OPTIONS = {"newton": {"maxstep", "max_cg", "refactor_on_poor_step", "shift_bound"},
           "lbfgs": {"maxstep"},
           "fire": {"dt", "maxstep"}, "cg": set()}

#: Default stall windows (steps without energy or force progress).
STALL_WINDOW = {"newton": 50, "lbfgs": 2000, "fire": 5000, "cg": 2000}


def _status(message: str, converged: bool) -> str:
    if converged:
        return "converged"
    if message.startswith("a saddle"):
        return "saddle"
    for word in ("diverged", "degenerate", "stalled", "step limit", "line search"):
        if word in message:
            return word
    return "not converged"


def relax(
    atoms: Atoms,
    method: str = "newton",
    fmax: float = 1e-9,
    net_tol: float | None = None,
    steps: int | None = None,
    trajectory: str | None = None,
    traj_interval: int | None = None,
    prelude: str | None = "lbfgs",
    prelude_fmax: float = 1e-3,
    log=sys.stdout,
    log_every: float = 5.0,
    quiet: bool = False,
    blas_threads: int | None = 1,
    stall_window: int | None = None,
    overwrite: bool = False,
    certify: bool = True,
    leave_saddles: bool = True,
    **options,
) -> RelaxResult:
    """Relax ``atoms`` in place and report what was reached.

    ``fmax`` (k a) bounds the largest constrained force, ``net_tol`` (default fmax)
    the net external force.  ``steps``: iteration cap (default 2000 for Newton, 10^6
    for first-order methods).  ``trajectory``: a ``.traj`` path; frames every
    ``traj_interval`` steps (default: every 25th Newton step, every 500th otherwise)
    plus the start and the final state with per-node energies, written to a temporary
    file beside it and renamed when the run ends (an existing file is refused with an
    :class:`~ase_sheet.outputs.OutputError` unless ``overwrite``).  Progress goes to
    ``log`` every ``log_every`` seconds unless ``quiet``.  ``blas_threads``: threads
    the BLAS libraries may use meanwhile (None: leave them as they are).  Alone on 2
    cores one thread costs nothing (0.31 vs 0.32 s per Newton step at side 60), but two
    relaxations side by side with BLAS's default threads each ran 1.9-2.6x slower than
    alone, and 1.0-1.2x with one (``benchmarks/bench_parallel.py``); a fixed count also
    keeps the summation order, so a run's path does not depend on the machine's cores.
    ``stall_window``: steps without progress (no energy decrease beyond round-off, no
    new lowest fmax) after which a stage stops with status "stalled" (default per
    method, :data:`STALL_WINDOW`).  Extra ``options`` go to the optimiser (``maxstep``,
    ``dt``, ``max_cg``, ``refactor_on_poor_step``, ``shift_bound``; :data:`OPTIONS`); any
    other keyword is a TypeError.  ``certify``: a state that meets the criteria gets a
    verdict (:func:`~ase_sheet.modes.lowest_modes`: minimum, saddle, undetermined); a
    saddle is not converged, and with ``leave_saddles`` (Newton) the run steps off it
    along its lowest mode (both signs tried, the lower kept) and goes on, up to
    :data:`MAX_ESCAPES` times (``leave_saddles=False`` stops there, as relax() did
    before verdicts).

    Never raises for what happens during the run: a diverged, degenerate (a collapsed
    triangle: non-finite energy), stalled or step-limited run returns with
    ``converged=False``, its ``status`` and ``message``, the last finite state in
    ``atoms``, and a :class:`ConvergenceWarning`.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    unknown = sorted(set(options) - OPTIONS[method])
    if unknown:
        raise TypeError(
            f"relax() got unknown option(s) {unknown} for method {method!r}; "
            f"it passes on {sorted(OPTIONS[method]) or 'none'}"
        )
    if prelude is not None and prelude not in METHODS:
        raise ValueError(f"prelude must be one of {METHODS} or None, got {prelude!r}")
    if stall_window is not None and not (isinstance(stall_window, int) and stall_window >= 1):
        raise ValueError(f"stall_window must be a positive int or None, got {stall_window!r}")
    # fmax = inf would call any state converged; net_tol = inf leaves the net force out
    for name, value, inf_ok in (("fmax", fmax, False),
                                ("net_tol", 1.0 if net_tol is None else net_tol, True)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
                value > 0 and (math.isfinite(value) or inf_ok)):
            raise ValueError(f"{name} must be a finite number > 0 (k a), got {value!r}")
    if steps is not None and not (isinstance(steps, numbers.Integral) and steps >= 1):
        raise ValueError(f"steps must be a positive int or None, got {steps!r}")
    if blas_threads is not None and not (isinstance(blas_threads, int) and blas_threads >= 1):
        raise ValueError(f"blas_threads must be a positive int or None, got {blas_threads!r}")
    net_tol = fmax if net_tol is None else float(net_tol)
    if trajectory is not None:
        check_output(trajectory, overwrite)
    try:
        atoms.get_potential_energy()
    except (FloatingPointError, NonFinitePositions) as exc:  # bad input, not the run's
        raise ValueError(f"the start state is degenerate: {exc}") from None
    stream = None if quiet else log
    t0 = time.perf_counter()
    atoms.info.pop("relaxation", None)  # a stale record must not ride on new frames
    calls0 = _evaluations(atoms)
    stages = []
    message = ""
    traj = None
    # an exception reaches the trajectory's rename, which then keeps the earlier file
    with ExitStack() as limits:
        if trajectory is not None:
            from ase.io.trajectory import Trajectory

            # closed before the rename (ExitStack: last in, first out)
            tmp = limits.enter_context(replacing(trajectory))
            traj = limits.enter_context(Trajectory(str(tmp), "w", atoms))
            traj.write()
        if blas_threads is not None:
            from threadpoolctl import threadpool_limits

            limits.enter_context(threadpool_limits(limits=blas_threads, user_api="blas"))
        plan = [(method, fmax, steps)]
        if method == "newton" and prelude is not None and prelude_fmax > fmax:
            plan.insert(0, (prelude, prelude_fmax, None))

        def stage(stage_method, stage_fmax, stage_steps, prelude_stage, opts):
            """Run one optimiser; append its record to ``stages``; return why it stopped
            early ('' if it did not) and the optimiser."""
            if stage_steps is None:
                stage_steps = 2000 if stage_method == "newton" else 1_000_000
            opt = make_optimizer(stage_method, atoms, net_tol=net_tol, **opts)
            progress = _Progress(atoms, stage_method, stream, log_every, t0, opt)
            opt.attach(progress)
            start = atoms.positions.copy()
            guard = _Guard(atoms, stall_window or STALL_WINDOW[stage_method],
                           uphill=prelude_stage)
            opt.attach(guard)
            if traj is not None:
                # ~0.5 MB per frame at side 60: keep files to tens of MB by default
                interval = traj_interval or (25 if stage_method == "newton" else 500)
                opt.attach(traj.write, interval=interval)
            ts = time.perf_counter()
            why = _run(opt, stage_fmax, stage_steps)
            if why.startswith(("degenerate", "diverged")):
                atoms.positions = guard.good  # the last finite state, not the broken one
            stages_note = None
            if prelude_stage and not why.startswith(("uphill", "degenerate", "diverged")) \
                    and atoms.get_potential_energy() > guard.start_energy:
                why = f"it ended above its start energy ({why or 'converged'})"
            if prelude_stage and why.startswith(("uphill", "degenerate", "diverged", "it ended")):
                # the prelude made the start worse (seen: ASE's L-BFGS crumpling a flat
                # disc on a ring, E 0 -> 14): Newton, a trust region that never goes
                # uphill, takes over from the start itself
                atoms.positions = start
                stages_note = f"{why}; abandoned, Newton from the start state"
                why = ""
            elif prelude_stage and why.startswith("stalled"):
                stages_note = f"{why}; Newton from there"
                why = ""
            if not why and opt.nsteps >= stage_steps:
                why = f"step limit ({stage_steps}) reached"
            progress(force=True)
            stages.append({"method": stage_method, "steps": int(opt.nsteps),
                           "fmax_target": stage_fmax, "wall_time": time.perf_counter() - ts,
                           "stopped": why or (stages_note or "")})
            return why, opt

        opt = None
        for k, (stage_method, stage_fmax, stage_steps) in enumerate(plan):
            why, opt = stage(stage_method, stage_fmax, stage_steps, len(plan) > 1 and k == 0,
                             options if stage_method == method else {})
            if why:
                message = f"{stage_method}: {why}"
                break

        def criteria():
            f = float(np.abs(atoms.get_forces()).max())
            net = net_external_force(atoms)
            return f, net, f <= fmax, float(np.abs(net).max()) <= net_tol

        f, net, fmax_ok, net_ok = criteria()
        verdict, escapes = None, 0
        if certify and fmax_ok and net_ok and not message and hasattr(atoms.calc,
                                                                       "get_hessian"):
            verdict = _certify(atoms, opt)
            while (leave_saddles and verdict.kind == "saddle" and method == "newton"
                   and escapes < MAX_ESCAPES and _step_off(atoms, verdict)):
                escapes += 1
                stages[-1]["stopped"] = f"a saddle ({verdict.line()}): stepped off"
                why, opt = stage("newton", fmax, steps, False, options)
                f, net, fmax_ok, net_ok = criteria()
                if why or not (fmax_ok and net_ok):
                    message = f"newton: {why or 'after a saddle'}"
                    verdict = None
                    break
                verdict = _certify(atoms, opt)
        saddle = verdict is not None and verdict.kind == "saddle"
        if saddle:
            message = f"a saddle: {verdict.line()}" + (
                f" after {escapes} step(s) off saddles" if escapes else "")
        # the final state says how converged it is; analysis tools read this back
        atoms.info["relaxation"] = {
            "method": method,
            "converged": bool(fmax_ok and net_ok and not saddle),
            "fmax": f,
            "net_force": float(np.abs(net).max()),
            "target_fmax": fmax,
            "target_net": net_tol,
            "verdict": None if verdict is None else verdict.todict(),
        }
        if traj is not None:
            atoms.get_potential_energies()  # so the last frame carries per-node energies
            traj.write()
    converged = fmax_ok and net_ok and not saddle
    if not converged and not message:
        message = (
            f"the optimiser stopped with fmax {f:.1e} but the external forces do not balance"
            if fmax_ok
            else "the optimiser stopped before fmax was reached"
        )
    result = RelaxResult(
        method=method if len(stages) < 2 else f"{stages[0]['method']}+{method}",
        converged=converged,
        status=_status(message, converged),
        fmax_ok=fmax_ok,
        net_ok=net_ok,
        fmax=f,
        net_force=[float(v) for v in net],
        energy=float(atoms.get_potential_energy()),
        steps=sum(s["steps"] for s in stages),
        force_calls=_evaluations(atoms) - calls0,
        wall_time=time.perf_counter() - t0,
        target_fmax=fmax,
        target_net=net_tol,
        message=message,
        stages=stages,
        verdict=None if verdict is None else verdict.todict(),
        saddle_escapes=escapes,
    )
    if not converged:
        warnings.warn(
            f"relaxation ({result.method}) did not converge: fmax {f:.2e} "
            f"(target {fmax:.1e}), net force {np.abs(net).max():.2e} (target {net_tol:.1e})"
            + (f"; {message}" if message else ""),
            ConvergenceWarning,
            stacklevel=2,
        )
    return result
