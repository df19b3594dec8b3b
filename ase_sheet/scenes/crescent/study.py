"""The paper's study (Secs. IV.B-C) as data: which sweeps, in which order, from what.

Cold starts: the seed (the reference scene) and the path checks (points far along
continuation chains, relaxed from scratch).  Every sweep runs twice, ``rule``
(the paper's amplitude rules) and ``beta`` (A solved for the sweep's fixed beta),
seeded from the seed; a sweep whose reference amplitude is not known (the small and
large deformations) first solves it once at the reference point (series
``<sweep>/ref``) and both of its series start from that state.  ``run_study``
submits each series as soon as its seed is stored.  The report (:mod:`.report`)
then fits, draws and compares.
"""

from __future__ import annotations

import math
import sys
import time
from concurrent.futures import Executor
from dataclasses import dataclass, field

from ...convergence import DEFAULT_FMAX
from ...studies.run import run_study
from ...studies.series import Hold, Rule, Series
from .scene import CrescentScene
from .study_report import write_report

#: The paper's amplitude rules (Secs. IV.B-C): A ~ h^2 at fixed S, A ~ 1/S at fixed h.
RULE = {"thickness": 2, "separation": -1}


def crescent_series(
    name: str,
    side: int,
    points: list,
    mode: str = "rule",
    amplitude: float | str | None = 1.0,
    reference: dict | None = None,
    beta: float | None = None,
    beta_tol: float = 0.003,
    seed: tuple | None = None,
    fmax: float = DEFAULT_FMAX,
    analysis: dict | None = None,
    span: float | None = None,
    sheet: dict | None = None,
) -> Series:
    """A crescent sweep of (thickness, separation) ``points`` on one side, with A from
    the paper's rules about ``reference`` (``mode`` "rule") or solved at every point so
    that beta = ``beta`` within ``beta_tol`` ("beta"); ``amplitude`` is A at the
    reference (None: solved there for beta; "seed": the seed's).  ``span``: a cold
    start's outer-centre distance (``crescent``); ``sheet``: more scene parameters
    fixed along the sweep (e.g. a graded sheet's tip disc)."""
    if mode not in ("rule", "beta"):
        raise ValueError(f"series {name!r}: mode must be 'rule' or 'beta', got {mode!r}")
    if mode == "beta" and beta is None:
        raise ValueError(f"series {name!r}: mode 'beta' needs a beta")
    if beta is not None and not (0 < beta < math.pi):
        raise ValueError(f"series {name!r}: beta must lie in (0, pi)")
    fixed = {"side": side} if span is None else {"side": side, "span": span}
    fixed.update(sheet or {})
    ref = dict(reference or {"thickness": 0.102, "separation": 30.0})
    derive: Hold | Rule
    if mode == "beta":  # A solved at every point, the rules its first guesses
        assert beta is not None  # checked above
        derive = Hold("beta", beta, beta_tol, guide=Rule("amplitude", dict(RULE), ref, amplitude))
    elif amplitude is None:  # A_ref solved once at the reference, the rules elsewhere
        if beta is None:
            raise ValueError(f"series {name!r}: amplitude=None needs a beta to solve")
        derive = Rule("amplitude", dict(RULE), ref, Hold("beta", beta, beta_tol))
    else:
        derive = Rule("amplitude", dict(RULE), ref, amplitude)
    return Series(name, points, scene="crescent", fixed=fixed, derive=derive, seed=seed,
                  fmax=fmax, analysis=dict(analysis or {}))


@dataclass
class Sweep:
    """One of the paper's sweeps: a parameter varied along ``points`` at fixed beta.

    ``paper``: the paper's fitted slopes for it ({"width": .., "Rc": ..}, None if the
    paper gives none); ``figure``: which of its figures the sweep belongs to.
    ``start``: (sweep, index): each mode's series starts from that sweep's point in
    the same mode instead of from the seed (a closer state, so a shorter first step).
    """

    name: str
    vary: str  # "thickness" or "separation"
    points: list
    beta: float
    amplitude: float | None  # A at the reference point; None: solved for beta there
    figure: str
    label: str
    paper: dict = field(default_factory=dict)
    start: tuple | None = None


@dataclass
class Study:
    """A whole study: the side, the reference scene, the sweeps and their options."""

    name: str
    side: int
    reference: dict  # thickness, separation, amplitude of the seed scene
    sweeps: list
    checks: list  # [{"sweep": name, "index": i}, ...]: points re-run from a cold start
    analysis: dict = field(default_factory=dict)
    fmax: float = DEFAULT_FMAX
    # 0.003 rad left states of two runs up to 2.4 % apart in width (d ln w / d ln(pi -
    # beta) ~ -2); 0.001 costs 13 more trials over 42 points (~10 % of a study) and
    # moved no width slope by more than 0.013 (docs/results/paper_study.md)
    beta_tol: float = 0.001
    # scene parameters every series keeps (e.g. {"tip_radius": 14, "tip_levels": 2}:
    # a graded sheet); empty: the paper's uniform lattice
    sheet: dict = field(default_factory=dict)

    def __post_init__(self):
        try:  # the sheet's own bounds (the side), before anything runs
            self.scene()
        except ValueError as exc:
            raise ValueError(f"study {self.name!r}: {exc}") from exc

    def scene(self) -> CrescentScene:
        """The scene every worker relaxes (its size is the study's memory)."""
        return CrescentScene.create(side=self.side, **self.sheet)

    def run(self, url: str, executor: Executor | None = None, log=sys.stdout) -> dict:
        """Run the whole study (skipping stored points); returns its wall time (s)."""
        return run(self, url, executor=executor, log=log)

    def write_report(self, url: str, out, times: dict | None = None) -> dict:
        """Fit, draw and write the report (:mod:`.study_report`)."""
        return write_report(self, url, out, times=times)

    def label(self) -> dict:
        """What makes two runs the same study (a store holds one:
        :meth:`~ase_sheet.studies.store.StudyStore.claim`)."""
        return {"study": self.name, "side": self.side, "sheet": dict(self.sheet)}

    def _series(self, name: str, points: list, mode: str, value, beta=None, seed=None,
                reference: dict | None = None) -> Series:
        return crescent_series(name, self.side, points, mode, value,
                               reference or self._ref_point(), beta=beta,
                               beta_tol=self.beta_tol, seed=seed, fmax=self.fmax,
                               analysis=self.analysis, sheet=self.sheet)

    @property
    def seed(self) -> Series:
        return self._series("seed", [self._ref_point()], "rule", self.reference["amplitude"])

    def _ref_point(self) -> dict:
        return {k: self.reference[k] for k in ("thickness", "separation")}

    def ref_series(self, sweep: Sweep) -> Series:
        """A_ref solved for the sweep's beta at the reference point, from the seed."""
        return self._series(f"{sweep.name}/ref", [self._ref_point()], "beta", None,
                            beta=sweep.beta, seed=("seed", 0))

    def series(self, sweep: Sweep, mode: str) -> Series:
        solved = sweep.amplitude is None
        if sweep.start is not None:
            if solved:
                raise ValueError(f"sweep {sweep.name!r}: a start needs a given amplitude")
            seed = (f"{sweep.start[0]}/{mode}", int(sweep.start[1]))
        else:
            seed = (f"{sweep.name}/ref", 0) if solved else ("seed", 0)
        return self._series(f"{sweep.name}/{mode}", sweep.points, mode,
                            "seed" if solved else sweep.amplitude, beta=sweep.beta, seed=seed)

    @staticmethod
    def check_name(check: dict) -> str:
        return f"check/{check['sweep']}#{check['index']}"

    def check_series(self, check: dict) -> Series:
        """A cold start of a check point with the rule amplitude of its sweep."""
        sweep = self.sweep(check["sweep"])
        if sweep.amplitude is None:
            raise ValueError("a path check needs a sweep whose amplitude is given")
        rule = self.series(sweep, "rule")
        point = sweep.points[check["index"]]
        # its own A as the reference value: the rule's factor is 1 at the point
        return self._series(self.check_name(check), [point], "rule",
                            rule.rule_value(point, 1) * sweep.amplitude, reference=point)

    def sweep(self, name: str) -> Sweep:
        for s in self.sweeps:
            if s.name == name:
                return s
        raise KeyError(name)

    def all_series(self) -> list[Series]:
        """Every series, in submission order among those whose seeds are stored: the
        cold starts, the reference solves, then every sweep's beta series before the
        rule series.  A beta series solves A at each point (2-4 relaxations a point,
        ~1.6x a rule series' work), and submitting the longer series first lets the
        workers' last series end together (the longest-first rule of list scheduling:
        a simulation of the paper study's schedule from one run's point times: 119.0 ->
        114.6 s on 2 workers, docs/benchmarks/factorization.md)."""
        refs = [self.ref_series(s) for s in self.sweeps if s.amplitude is None]
        known = [s for s in self.sweeps if s.amplitude is not None]
        solved = [s for s in self.sweeps if s.amplitude is None]
        sweeps = [self.series(s, m) for m in ("beta", "rule") for s in (*known, *solved)]
        checks = [self.check_series(c) for c in self.checks]
        return [self.seed, *checks, *refs, *sweeps]


#: Thickness grid: log-uniform, ratio 1.27, through the reference h = 0.102 a
#: (h from 0.063 to 0.209: a factor 3.3).
THICKNESSES = tuple(round(0.102 * 1.27**k, 4) for k in range(-2, 4))
#: Separation grid: the paper's range at side 60 (Sec. IV.C: 26 a to 41 a).
SEPARATIONS = (26.0, 29.0, 32.0, 35.0, 38.0, 41.0)


def paper_study(side: int = 60) -> Study:
    """The paper's sweeps (Sec. IV.B: thickness at S = 30 for beta = 2.926, 2.743,
    2.635; IV.C: separation at h = 0.127, 0.194, beta = 2.74; thickness at S = 35, 40)."""
    def hs(S):
        return [{"thickness": h, "separation": S} for h in THICKNESSES]

    def ss(h):
        return [{"thickness": h, "separation": S} for S in SEPARATIONS]

    sweeps = [
        Sweep("h_S30_small", "thickness", hs(30.0), 2.926, None, "7-8", "S = 30, small beta",
              {"width": 0.474, "Rc": 0.344}),
        Sweep("h_S30_medium", "thickness", hs(30.0), 2.743, 1.0, "7-8", "S = 30, medium beta",
              {"width": 0.475, "Rc": 0.351}),
        Sweep("h_S30_large", "thickness", hs(30.0), 2.635, None, "7-8", "S = 30, large beta",
              {"width": 0.477, "Rc": 0.357}),
        Sweep("S_h0.127", "separation", ss(0.127), 2.74, 1.0, "9-10", "h = 0.127",
              {"width": 0.609, "Rc": 0.689}),
        Sweep("S_h0.194", "separation", ss(0.194), 2.74, 1.0, "9-10", "h = 0.194",
              {"width": 0.531, "Rc": 0.709}),
        # from the separation sweep's S = 35 and S = 41 points: a step of 2 % in h (and
        # 2.5 % in S) instead of the seed's 17-33 % in S (53-119 s per first point)
        Sweep("h_S35", "thickness", hs(35.0), 2.74, 1.0, "11", "S = 35",
              {"width": 0.532, "Rc": None}, start=("S_h0.127", 3)),
        Sweep("h_S40", "thickness", hs(40.0), 2.74, 1.0, "11", "S = 40",
              {"width": 0.567, "Rc": None}, start=("S_h0.127", 5)),
    ]
    ref = {"thickness": 0.102, "separation": 30.0, "amplitude": 1.0}
    # the end of the longest chain (seed -> S 29 ... 41 at h .194) and the end of the
    # medium thickness chain (h .102 -> .209 at S 30)
    checks = [{"sweep": "S_h0.194", "index": 5}, {"sweep": "h_S30_medium", "index": 5}]
    return Study("paper", side, ref, sweeps, checks)


def mini_study(side: int = 20) -> Study:
    """A miniature of the study for tests and CI: side 20, S = 10, three thicknesses,
    one sweep (both modes).  Physics at this size is not the paper's."""
    pts = [{"thickness": h, "separation": 10.0} for h in (0.092, 0.102, 0.113)]
    sweeps = [Sweep("h_S10", "thickness", pts, 2.62, 0.003, "7-8", "S = 10 (mini)", {})]
    ref = {"thickness": 0.102, "separation": 10.0, "amplitude": 0.003}
    return Study("mini", side, ref, sweeps, [{"sweep": "h_S10", "index": 2}],
                 beta_tol=0.0005)


def graded_large_study(side: int = 60, tip_levels: int = 3) -> Study:
    """The large-deformation thickness sweep (beta 2.635, S = 30; paper Sec. IV.B) on a
    graded sheet: the tip disc r = 20 a at a/2, r = 10 a at a/4 and (``tip_levels`` 3)
    r = 5 a at a/8, so that every tip (2.2-6.8 a wide there) is at least ten spacings
    across (at a/4 the two thinnest were 8.9 and 9.6) and the closure rings
    stay off it (docs/results/graded_crescent.md)."""
    paper = paper_study(side)
    sweep = paper.sweep("h_S30_large")
    return Study("graded_large", side, dict(paper.reference), [sweep], [],
                 sheet={"tip_radius": 20.0, "tip_levels": tip_levels})


def run(study: Study, url: str, executor: Executor | None = None, log=sys.stdout) -> dict:
    """Run the whole study (skipping stored points); returns its wall time (s)."""
    series = study.all_series()
    if log:
        log.write(f"{len(series)} series, {sum(len(s.points) for s in series)} points\n")
        log.flush()
    t0 = time.perf_counter()
    run_study(series, url, executor=executor, log=log, label=study.label())
    return {"total": time.perf_counter() - t0}
