"""A series: a named sweep of one scene along float parameters, and how one more
parameter is set at every point.

``derive`` is one of:

* None: the swept parameters alone (a grid);
* :class:`Rule`: a power law in the swept parameters, value = value_ref prod
  (p / p_ref)^e (e.g. the crescent's A = A_ref (h / h_ref)^2 (S_ref / S), paper
  Secs. IV.B-C); value_ref a number, the seed's (``"seed"``), or solved at the
  reference point by a :class:`Hold`;
* :class:`Hold`: a measured quantity held at a value at every point by adjusting the
  scene target's parameter (:func:`ase_sheet.scenes.target.hold`), its first guesses
  from a guide rule extrapolated along the chain (value_ref None: solved first at the
  reference point).

Each validates itself against the scene and the points.  Running a series is
:func:`ase_sheet.studies.chain.run_series`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..convergence import DEFAULT_FMAX
from ..scenes import scene_class


@dataclass(frozen=True)
class Hold:
    """``quantity`` held at ``value`` within ``tol`` (default: the scene target's) by
    adjusting its parameter; ``guide`` gives the first guesses (None: the parameter as
    the neighbour has it)."""

    quantity: str
    value: float
    tol: float | None = None
    guide: Rule | None = None

    def check(self, series: Series, cls) -> Hold:
        """This hold with its tolerance filled in, or ValueError naming what is wrong."""
        where = f"series {series.name!r}"
        spec = cls.targets.get(self.quantity)
        if spec is None:
            raise ValueError(f"{where}: {series.scene} cannot hold {self.quantity!r} "
                             f"(targets: {', '.join(cls.targets) or 'none'})")
        if isinstance(self.value, bool) or not isinstance(self.value, (int, float)):
            raise ValueError(f"{where}: hold needs a value")
        if self.guide is not None:
            if self.guide.parameter != spec.parameter:
                raise ValueError(f"{where}: {self.quantity} is held by {spec.parameter}, "
                                 f"not {self.guide.parameter}")
            self.guide.check(series, solved_by=self)
        return Hold(self.quantity, self.value, spec.tol if self.tol is None else self.tol,
                    self.guide)

    def parameter(self, cls) -> str:
        return cls.targets[self.quantity].parameter


@dataclass(frozen=True)
class Rule:
    """``parameter`` = ``value`` prod (p / reference[p])^e over ``exponents``; ``value``
    a number (> 0), ``"seed"`` (the seed state's), a :class:`Hold` solved at the
    reference point, or (only as a hold's guide) None: the hold's value there."""

    parameter: str
    exponents: dict
    reference: dict
    value: float | str | Hold | None = None

    def check(self, series: Series, solved_by: Hold | None = None) -> None:
        where = f"series {series.name!r}"
        bad = [k for k in self.exponents if k not in series.swept or k not in self.reference]
        if bad:
            raise ValueError(f"{where}: rule terms {bad} need swept and reference values")
        if self.parameter in series.swept:
            raise ValueError(f"{where}: {self.parameter} is both swept and derived")
        v = self.value
        solving = isinstance(v, Hold) or (v is None and solved_by is not None)
        if solving and series.reference_index(self.reference) is None:
            raise ValueError(f"{where}: solving {self.parameter} needs the reference point "
                             f"{self.reference} among the points")
        if v is None and solved_by is None:
            raise ValueError(f"{where}: value=None needs a held quantity to solve")
        if v == "seed" and series.seed is None:
            raise ValueError(f"{where}: value='seed' needs a seed")
        if not (solving or v == "seed" or (isinstance(v, (int, float))
                                           and not isinstance(v, bool) and v > 0)):
            raise ValueError(f"{where}: value must be > 0, 'seed' or solved by a hold")

    def at(self, point: dict, ref_value: float) -> float:
        """``ref_value`` times prod (p / p_ref)^e over the rule's terms."""
        v = ref_value
        for k, e in self.exponents.items():
            r = point[k] / self.reference[k] if e > 0 else self.reference[k] / point[k]
            v = v * (r if abs(e) == 1 else r ** abs(e))
        return v


@dataclass
class Series:
    """A named sweep of one scene: ``points`` are dicts of the swept parameters.

    ``scene``: a registered scene's name; ``fixed``: parameters of every cold start
    (e.g. the side; a continued state keeps its seed's); ``derive``: None, a
    :class:`Rule` or a :class:`Hold` (module docstring).  ``seed``: (series, index) of
    a stored state to start from; None: a cold start.  ``fmax`` (k a) of every
    relaxation; ``analysis``: options of the scene's ``measure``, ``check`` and held
    ``quantity``.
    """

    name: str
    points: list = field(default_factory=list)
    scene: str = "crescent"
    fixed: dict = field(default_factory=dict)
    derive: Rule | Hold | None = None
    seed: tuple | None = None
    fmax: float = DEFAULT_FMAX
    analysis: dict = field(default_factory=dict)

    def __post_init__(self):
        cls = scene_class(self.scene)
        self._check_points(cls)
        if self.seed is not None:
            self.seed = (str(self.seed[0]), int(self.seed[1]))
        if isinstance(self.derive, Hold):
            self.derive = self.derive.check(self, cls)
        elif isinstance(self.derive, Rule):
            if isinstance(self.derive.value, Hold):
                held = self.derive.value.check(self, cls)
                if held.parameter(cls) != self.derive.parameter:
                    raise ValueError(f"series {self.name!r}: {held.quantity} is held by "
                                     f"{held.parameter(cls)}, not {self.derive.parameter}")
                self.derive = Rule(self.derive.parameter, self.derive.exponents,
                                   self.derive.reference, held)
            self.derive.check(self)
        elif self.derive is not None:
            raise ValueError(f"series {self.name!r}: derive must be None, a Rule or a Hold")

    def _check_points(self, cls) -> None:
        where = f"series {self.name!r}"
        if not self.points:
            raise ValueError(f"{where} has no points")
        names = set(cls.parameters())
        keys = list(self.points[0])
        both = sorted(set(keys) & set(self.fixed))
        if both:
            raise ValueError(f"{where}: {both} are both swept and fixed")
        for p in self.points:
            if list(p) != keys:
                raise ValueError(f"{where}: every point needs the keys {keys}, got {p!r}")
            for k, v in p.items():
                if k not in names:
                    raise ValueError(f"{where}: {k!r} is not a parameter of {self.scene}")
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ValueError(f"{where}: bad point {p!r}")
            try:  # the scene's own bounds and cross-checks, before anything runs
                cls.create(**self.fixed, **p)
            except ValueError as exc:
                raise ValueError(f"{where}: bad point {p!r}: {exc}") from exc

    # ------------------------------------------------------------------ views
    @property
    def mode(self) -> str:
        """"hold" (a quantity held at every point), "rule" or "grid" (stored per row)."""
        if isinstance(self.derive, Hold):
            return "hold"
        return "rule" if isinstance(self.derive, Rule) else "grid"

    @property
    def rule(self) -> Rule | None:
        """The power law of the derived parameter: the rule, or a hold's guide."""
        return self.derive.guide if isinstance(self.derive, Hold) else self.derive

    @property
    def held(self) -> Hold | None:
        """The hold in play: at every point, or at the reference only (a rule's value)."""
        if isinstance(self.derive, Hold):
            return self.derive
        rule = self.derive
        return rule.value if rule is not None and isinstance(rule.value, Hold) else None

    @property
    def derived(self) -> str | None:
        """The name of the parameter set at every point (None for a grid)."""
        if isinstance(self.derive, Hold):
            return self.derive.parameter(scene_class(self.scene))
        return None if self.derive is None else self.derive.parameter

    @property
    def reference_value(self) -> float | str | None:
        """The derived parameter's value at the reference: a number, "seed", or None
        (solved there)."""
        rule = self.rule
        if rule is None or isinstance(rule.value, Hold):
            return None
        return rule.value

    @property
    def swept(self) -> list[str]:
        return list(self.points[0])

    def reference_index(self, reference: dict | None = None) -> int | None:
        """Index of the rule's reference point (or ``reference``) among the points."""
        ref = reference if reference is not None else (self.rule.reference if self.rule
                                                       else {})
        for i, p in enumerate(self.points):
            if all(k in ref and math.isclose(v, ref[k]) for k, v in p.items()):
                return i
        return None

    def rule_value(self, point: dict, ref_value: float) -> float:
        """The rule at ``point`` from its reference value (no rule: ``ref_value``)."""
        return ref_value if self.rule is None else self.rule.at(point, ref_value)

    def todict(self) -> dict:
        return asdict(self)


def coordinates(series: Series, p: dict) -> np.ndarray:
    """A point's place along the series: log of each swept parameter (they are
    scales), or the value itself for a parameter that is not positive everywhere."""
    return np.array([math.log(p[k]) if all(pt[k] > 0 for pt in series.points) else float(p[k])
                     for k in series.swept])


def run_order(series: Series, seed_point: dict | None) -> list[tuple[int, int | None]]:
    """(index, index it continues from) in run order: outward from the point nearest
    the seed (the reference point when value_ref is solved; point 0 from a cold start)."""
    n = len(series.points)
    found = series.reference_index() if series.rule is not None else None
    if series.rule is not None and series.reference_value is None:  # solved there first
        if found is None:
            raise ValueError(f"series {series.name!r}: its rule's reference is none of its "
                             "points")
        start = found
    elif seed_point is None:
        start = 0
    else:
        c = coordinates(series, seed_point)
        start = min(range(n), key=lambda i: float(
            np.abs(coordinates(series, series.points[i]) - c).sum()))
    order: list[tuple[int, int | None]] = [(start, None)]
    order += [(i, i - 1) for i in range(start + 1, n)]
    order += [(i, i + 1) for i in range(start - 1, -1, -1)]
    return order
