"""The paper's study (Secs. IV.B-C) as data: which sweeps, in which order, from what.

Cold starts: the seed (the reference scene) and the path checks (points far along
continuation chains, relaxed from scratch).  Every sweep runs twice, ``rule``
(the paper's amplitude rules) and ``beta`` (A solved for the sweep's fixed beta),
seeded from the seed; a sweep whose reference amplitude is not known (the small and
large deformations) first solves it once at the reference point (series
``<sweep>/ref``) and both of its series start from that state.  ``run_study``
submits each series as soon as its seed is stored.  The report
(:mod:`~ase_sheet.studies.paper.report`) then fits, draws and compares.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import Executor

from ..run import run_study
from .plan import RULE, StudyPlan, Sweep, crescent_series
from .report import write_report

__all__ = ["RULE", "SEPARATIONS", "THICKNESSES", "Study", "Sweep", "crescent_series",
           "graded_large_study", "mini_study", "paper_study", "run"]


class Study(StudyPlan):
    """A whole study (:class:`~.plan.StudyPlan`) that runs into a store and writes its
    report: what ``ase-sheet study NAME`` calls."""

    def run(self, url: str, executor: Executor | None = None, log=sys.stdout) -> dict:
        """Run the whole study (skipping stored points); returns its wall time (s)."""
        return run(self, url, executor=executor, log=log)

    def write_report(self, url: str, out, times: dict | None = None) -> dict:
        """Fit, draw and write the report (:mod:`~ase_sheet.studies.paper.report`)."""
        return write_report(self, url, out, times=times)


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
