"""relax(): one call for every relaxation method, with honest convergence reporting.

A relaxation is a plan of stages (an optional prelude, then the method; see
:mod:`.methods`), the criteria judged on the state reached, and a verdict on it
(:mod:`ase_sheet.modes`).  Convergence is declared only when the largest constrained
force is <= ``fmax`` AND the external forces balance: |sum of term forces + support
reactions| <= ``net_tol`` (default ``fmax``) AND the state is not a saddle.  Anything
else is a returned status plus a :class:`ConvergenceWarning`.  Lattice units.
"""

from __future__ import annotations

import math
import numbers
import time
import warnings
from contextlib import ExitStack
from dataclasses import asdict, dataclass, field
from typing import IO

import numpy as np
from ase import Atoms

from ..constraints import portable
from ..convergence import DEFAULT_FMAX, net_external_force
from ..factorization import mkl
from ..faults import NonFinitePositions
from ..modes import lowest_modes
from ..newton import SheetNewton
from ..outputs import check_output, replacing
from .guards import Guard, Progress, Status, run_stage
from .methods import check_options, make_optimizer
from .methods import method as method_entry
from .options import Log, Prelude, Recording


class ConvergenceWarning(UserWarning):
    """A relaxation stopped before its convergence criteria held."""


#: Saddles a relaxation steps off before it reports the one it stands on.
MAX_ESCAPES = 5


@dataclass
class RelaxResult:
    """What a relaxation reached (lattice units) and which criteria held."""

    method: str
    converged: bool
    status: Status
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
    #: where the trajectory went (beside the path asked for if another writer took
    #: that meanwhile: :class:`~ase_sheet.outputs.OutputMoved`), None if not recorded
    trajectory: str | None = None

    def todict(self) -> dict:
        d = asdict(self)
        d["status"] = str(self.status)
        return d


def relax(
    atoms: Atoms,
    method: str = "newton",
    fmax: float = DEFAULT_FMAX,
    net_tol: float | None = None,
    steps: int | None = None,
    *,
    prelude: Prelude | None = Prelude(),
    trajectory: str | Recording | None = None,
    log: Log | IO | None = Log(),
    certify: bool | str = True,
    blas_threads: int | None = 1,
    **options,
) -> RelaxResult:
    """Relax ``atoms`` in place and report what was reached.

    ``method``: a method of :data:`~.methods.METHODS`.  ``fmax`` (k a) bounds the
    largest constrained force, ``net_tol`` (default fmax) the net external force.
    ``steps``: iteration cap (default: the method's).  ``prelude``: a stage run first
    when the method is Newton (None: pure Newton).  ``trajectory``: a ``.traj`` path or
    a :class:`Recording`.  ``log``: a :class:`Log`, a stream, or None for quiet.
    ``certify``: a state that meets the criteria gets a verdict
    (:func:`~ase_sheet.modes.lowest_modes`: minimum, saddle, undetermined); a saddle is
    not converged, and Newton steps off it along its lowest mode (the lower of both
    signs) and goes on, up to :data:`MAX_ESCAPES` times; ``certify="verdict"`` stops
    at the saddle, False gives no verdict.  ``blas_threads``: threads the BLAS and MKL
    PARDISO may use meanwhile (None: as they are; one keeps the summation order, so a
    run's path does not depend on the machine's cores, and two runs side by side do
    not slow each other, ``benchmarks/bench_parallel.py``).  ``options``: the method's own (the
    table's), and ``stall_window``: steps without progress (no energy decrease beyond
    round-off, no new lowest fmax) after which a stage stops "stalled".

    Never raises for what happens during the run: a diverged, degenerate (a collapsed
    triangle: non-finite energy), stalled or step-limited run returns with
    ``converged=False``, its ``status`` and ``message``, the last finite state in
    ``atoms``, and a :class:`ConvergenceWarning`.
    """
    _positive_int("blas_threads", blas_threads)
    run = _Run(atoms, method, fmax, net_tol, steps, prelude, trajectory, log, certify,
               options)
    if trajectory is not None and not run.recording.checked:
        check_output(run.recording.path, run.recording.overwrite)
    try:
        atoms.get_potential_energy()
    except (FloatingPointError, NonFinitePositions) as exc:  # bad input, not the run's
        raise ValueError(f"the start state is degenerate: {exc}") from None
    atoms.info.pop("relaxation", None)  # a stale record must not ride on new frames
    # an exception reaches the trajectory's rename, which then keeps the earlier file
    tmp = None
    with ExitStack() as limits:
        if run.recording is not None:
            from ase.io.trajectory import Trajectory

            # closed before the rename (ExitStack: last in, first out)
            tmp = limits.enter_context(replacing(run.recording.path,
                                                 run.recording.overwrite))
            run.traj = limits.enter_context(Trajectory(str(tmp), "w"))
            run.write_frame()
        if blas_threads is not None:
            from threadpoolctl import threadpool_limits

            mkl()  # loaded first: threadpoolctl limits only libraries already loaded
            limits.enter_context(threadpool_limits(limits=blas_threads, user_api="blas"))
        run.execute()
        run.record()
    result = run.result()
    if tmp is not None:
        result.trajectory = str(tmp.written)
    return result


def _positive_int(name: str, value, none_ok: bool = True) -> None:
    if (value is None and none_ok) or (isinstance(value, numbers.Integral)
                                       and not isinstance(value, bool) and int(value) >= 1):
        return
    raise ValueError(f"{name} must be a positive int or None, got {value!r}")


def _tolerance(name: str, value, inf_ok: bool) -> None:
    # fmax = inf would call any state converged; net_tol = inf leaves the net force out
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            float(value) > 0 and (math.isfinite(value) or inf_ok)):
        raise ValueError(f"{name} must be a finite number > 0 (k a), got {value!r}")


class _Run:
    """One relax() call: its checked settings, its stages and what they reached."""

    def __init__(self, atoms, method_name, fmax, net_tol, steps, prelude, trajectory, log,
                 certify, options):
        self.method = method_entry(method_name)
        self.stall_window = options.pop("stall_window", None)
        check_options(method_name, options)
        if prelude is not None:
            if not isinstance(prelude, Prelude):
                raise ValueError(f"prelude must be a Prelude or None, got {prelude!r}")
            method_entry(prelude.method)
        _positive_int("stall_window", self.stall_window)
        _positive_int("steps", steps)
        _tolerance("fmax", fmax, False)
        _tolerance("net_tol", 1.0 if net_tol is None else net_tol, True)
        if certify not in (True, False, "verdict"):
            raise ValueError(f"certify must be True, False or 'verdict', got {certify!r}")
        self.atoms, self.fmax, self.steps, self.options = atoms, fmax, steps, options
        self.net_tol = fmax if net_tol is None else float(net_tol)
        self.prelude = prelude if method_name == "newton" and prelude is not None \
            and prelude.fmax > fmax else None
        self.recording = Recording(trajectory) if isinstance(trajectory, str) else trajectory
        if isinstance(log, Log) or log is None:
            self.log = log
        else:
            self.log = Log(stream=log)
        self.certify = certify
        self.traj = None
        self.t0 = time.perf_counter()
        self.calls0 = _evaluations(atoms)
        self.stages: list[dict] = []
        self.status: Status | None = None
        self.message = ""
        self.verdict = None
        self.escapes = 0

    def write_frame(self) -> None:
        """A frame of the state as plain ASE reads it (:func:`~ase_sheet.constraints.portable`)."""
        self.traj.write(portable(self.atoms))

    # ------------------------------------------------------------------ stages
    def stage(self, name: str, fmax: float, steps: int | None, is_prelude: bool, options):
        """Run one optimiser, append its record; (status or None, why, optimiser)."""
        m = method_entry(name)
        steps = steps or m.steps
        atoms = self.atoms
        opt = make_optimizer(name, atoms, net_tol=self.net_tol, **options)
        progress = Progress(atoms, name, None if self.log is None else self.log.stream,
                            5.0 if self.log is None else self.log.every, self.t0, opt)
        opt.attach(progress)
        start = atoms.positions.copy()
        guard = Guard(atoms, self.stall_window or m.stall_window, uphill=is_prelude)
        opt.attach(guard)
        if self.traj is not None:
            # ~0.5 MB per frame at side 60: keep files to tens of MB by default
            opt.attach(self.write_frame, interval=self.recording.interval or m.traj_interval)
        ts = time.perf_counter()
        status, why = run_stage(opt, fmax, steps)
        if isinstance(opt, SheetNewton):
            opt.release()  # the factor's memory; its analysis kept for the next user
        if status in (Status.DEGENERATE, Status.DIVERGED):
            atoms.positions = guard.good  # the last finite state, not the broken one
        note = ""
        if is_prelude:
            status, why, note = self._judge_prelude(status, why, guard, start)
        if status is None and opt.nsteps >= steps:
            status, why = Status.STEP_LIMIT, f"step limit ({steps}) reached"
        progress(force=True)
        self.stages.append({"method": name, "steps": int(opt.nsteps), "fmax_target": fmax,
                            "wall_time": time.perf_counter() - ts, "stopped": why or note})
        return status, why, opt

    def _judge_prelude(self, status, why, guard, start):
        """A prelude that made the start worse is abandoned (seen: ASE's L-BFGS
        crumpling a flat disc on a ring, E 0 -> 14): Newton, a trust region that never
        goes uphill, takes over from the start itself; a stalled one hands over."""
        atoms = self.atoms
        broken = (Status.UPHILL, Status.DEGENERATE, Status.DIVERGED)
        if status not in broken and atoms.get_potential_energy() > guard.start_energy:
            status, why = Status.ABOVE_START, \
                f"it ended above its start energy ({why or 'converged'})"
        if status in (*broken, Status.ABOVE_START):
            atoms.positions = start
            return None, "", f"{why}; abandoned, Newton from the start state"
        if status is Status.STALLED:
            return None, "", f"{why}; Newton from there"
        return status, why, ""

    def execute(self) -> None:
        """The plan, then the criteria and the verdict (leaving saddles)."""
        plan = [(self.method.name, self.fmax, self.steps, False, self.options)]
        if self.prelude is not None:
            plan.insert(0, (self.prelude.method, self.prelude.fmax, None, True, {}))
        opt = None
        for name, fmax, steps, is_prelude, options in plan:
            status, why, opt = self.stage(name, fmax, steps, is_prelude, options)
            if status is not None:
                self.status, self.message = status, f"{name}: {why}"
                break
        self.criteria()
        if self.certify and self.ok and self.status is None \
                and hasattr(self.atoms.calc, "get_hessian"):
            self._certify(opt)

    def criteria(self) -> None:
        self.f = float(np.abs(self.atoms.get_forces()).max())
        self.net = net_external_force(self.atoms)
        self.fmax_ok = self.f <= self.fmax
        self.net_ok = float(np.abs(self.net).max()) <= self.net_tol

    @property
    def ok(self) -> bool:
        return self.fmax_ok and self.net_ok

    def _certify(self, opt) -> None:
        verdict = _verdict(self.atoms, opt)
        leave = self.certify is True and self.method.name == "newton"
        while (leave and verdict.kind == "saddle" and self.escapes < MAX_ESCAPES
               and _step_off(self.atoms, verdict)):
            self.escapes += 1
            self._say(f"a saddle ({verdict.line()}): stepping off along its lowest mode "
                      f"({self.escapes} of at most {MAX_ESCAPES})")
            self.stages[-1]["stopped"] = f"a saddle ({verdict.line()}): stepped off"
            status, why, opt = self.stage("newton", self.fmax, self.steps, False, self.options)
            self.criteria()
            if status is not None or not self.ok:
                self.status = status or Status.NOT_CONVERGED
                self.message = f"newton: {why or 'after a saddle'}"
                return
            verdict = _verdict(self.atoms, opt)
        self.verdict = verdict
        self._say(f"verdict: {verdict.line()}")
        if verdict.kind == "saddle":
            self.status = Status.SADDLE
            self.message = f"a saddle: {verdict.line()}" + (
                f" after {self.escapes} step(s) off saddles" if self.escapes else "")

    def _say(self, line: str) -> None:
        if self.log is not None and self.log.stream is not None:
            self.log.stream.write(f"{line}\n")
            self.log.stream.flush()

    # ------------------------------------------------------------------ results
    @property
    def converged(self) -> bool:
        # a stage that stopped early at a state meeting the criteria is converged
        # (uncertified); a saddle never is
        return self.ok and self.status is not Status.SADDLE

    def record(self) -> None:
        """The final state says how converged it is; analysis tools read this back."""
        atoms = self.atoms
        atoms.info["relaxation"] = {
            "method": self.method.name, "converged": self.converged, "fmax": self.f,
            "net_force": float(np.abs(self.net).max()), "target_fmax": self.fmax,
            "target_net": self.net_tol,
            "verdict": None if self.verdict is None else self.verdict.todict(),
        }
        if self.traj is not None:
            atoms.get_potential_energies()  # so the last frame carries per-node energies
            self.write_frame()

    def result(self) -> RelaxResult:
        converged, message = self.converged, self.message
        status = Status.CONVERGED if converged else self.status or Status.NOT_CONVERGED
        if not converged and not message:
            message = (f"the optimiser stopped with fmax {self.f:.1e} but the external "
                       "forces do not balance" if self.fmax_ok
                       else "the optimiser stopped before fmax was reached")
        stages = self.stages
        name = self.method.name
        result = RelaxResult(
            method=name if len(stages) < 2 else f"{stages[0]['method']}+{name}",
            converged=converged, status=status, fmax_ok=self.fmax_ok, net_ok=self.net_ok,
            fmax=self.f, net_force=[float(v) for v in self.net],
            energy=float(self.atoms.get_potential_energy()),
            steps=sum(s["steps"] for s in stages),
            force_calls=_evaluations(self.atoms) - self.calls0,
            wall_time=time.perf_counter() - self.t0, target_fmax=self.fmax,
            target_net=self.net_tol, message=message, stages=stages,
            verdict=None if self.verdict is None else self.verdict.todict(),
            saddle_escapes=self.escapes)
        if not converged:
            warnings.warn(
                f"relaxation ({result.method}) did not converge: fmax {self.f:.2e} "
                f"(target {self.fmax:.1e}), net force {np.abs(self.net).max():.2e} "
                f"(target {self.net_tol:.1e})" + (f"; {message}" if message else ""),
                ConvergenceWarning, stacklevel=3)
        return result


def _verdict(atoms: Atoms, opt):
    """The verdict on ``atoms``, reusing the optimiser's fill-reducing order (its factor
    was released at the end of its stage, so that two factorisations of a large sheet
    are never held at once)."""
    return lowest_modes(atoms, k=1, order=getattr(opt, "order", None))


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

