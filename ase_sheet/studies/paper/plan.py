"""The paper's study as data: the amplitude rules, a crescent series, the sweeps and
the plan of a whole study (which series, seeded from what).
:mod:`~ase_sheet.studies.paper.study` runs it, :mod:`~ase_sheet.studies.paper.fits` and
:mod:`~ase_sheet.studies.paper.report` read it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ...convergence import DEFAULT_FMAX
from ...scenes.crescent import CrescentScene
from ..series import Hold, Rule, Series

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
class StudyPlan:
    """A whole study as data: the side, the reference scene, the sweeps and their
    options, and the series they make (:class:`~.study.Study` runs and reports it)."""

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
