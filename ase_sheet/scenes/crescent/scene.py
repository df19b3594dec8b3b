"""The isolated crescent of Liang (paper Sec. III): a hexagon held by six potentials.

Centres at (+-S, 0, 0) (amplitude 2A) and (+-S, +-side*sqrt(3)/4, 0) (amplitude A),
xi = 1.  The paper numbers them 1 = (S, +y), 2 = (S, 0), 3 = (S, -y), 4 = (-S, +y),
5 = (-S, 0), 6 = (-S, -y); forces 2, 4, 6 push +z and 1, 3, 5 push -z.  A repulsive
potential pushes the sheet away from its centre, so "pushes +z" means the sheet
starts above that centre.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np
from ase import Atoms

from ...budget import hexagon_nodes, lattice_nodes
from ...constraints import MirrorSymmetry
from ...material import J_from_thickness
from ...mesh.lattice import hexagonal_sheet
from ...mesh.refinement import area_weights, refine
from ...terms import RepulsivePotential
from ..base import ParameterError, Scene, SceneCheck, Target, parameter, register_scene
from . import levels
from .measure import check_crescent, has_sharp_tip
from .profile import deformation_angle
from .report import LATTICE_WIDTH, analyze, write_figures
from .start import cone_guess, dents

#: Amplitude giving beta ~ 2.74 rad in the standard scene (side 60, h = 0.102 a,
#: S = 30 a); measured with ``find_amplitude`` (see benchmarks/bench_relax.py).
REFERENCE = {"thickness": 0.102, "separation": 30.0, "amplitude": 1.0}

#: Smallest hexagon side: below it the six potentials (xi = 1 a) and the measurement
#: margins (4 a) leave no crescent to measure.
MIN_SIDE = 10

#: Default x of the tip disc's centre, in units of S: the standard scene's tip lies at
#: x = 21.0-22.8 a (curvature peak, segment fits) for S = 30 a.
TIP_AT = 0.73


def scaled_amplitude(thickness: float, separation: float, reference: dict | None = None) -> float:
    """The paper's rules for sweeps: A ~ h^2 at fixed S (fixed deformation while the
    bending modulus ~ h^2 changes) and A ~ 1/S at fixed h (fixed torque); Sec. IV.B-C."""
    ref = REFERENCE if reference is None else reference
    return ref["amplitude"] * (thickness / ref["thickness"]) ** 2 * (ref["separation"] / separation)


def pi_minus(beta: float) -> float:
    """log(pi - beta): the coordinate in which beta moves roughly linearly with log A
    (pi - beta grows like A^0.05-0.1 at h = 0.102, S = 30)."""
    return math.log(math.pi - beta)


def pi_minus_ratio(b1: float, b0: float) -> float:
    """log(pi - b1) - log(pi - b0) as the log of one ratio (the form the study's
    secants have always used: stored fixed-beta states stay bit for bit)."""
    return math.log((math.pi - b1) / (math.pi - b0))


_MARGINS = ("tip_margin", "dent_margin")


@register_scene
@dataclass(frozen=True)
class CrescentScene(Scene):
    """The isolated crescent (paper Sec. III): a hexagonal sheet held by six repulsive
    potentials at (+-S, 0) and (+-S, +-span), relaxed from a symmetry-breaking cone
    (lattice units: a = 1, k = 1)."""

    name = "crescent"
    summary = "the isolated crescent (paper Sec. III): a hexagon held by six potentials"
    log_parameters = frozenset({"thickness", "amplitude"})
    starts = ("cone", "dents")
    # the potentials and the sheet's constants; the mesh parameters need a new sheet
    in_place = frozenset({"thickness", "separation", "amplitude", "xi", "k"})
    targets = {"beta": Target("amplitude", slope=0.075, tol=0.005, transform=pi_minus,
                              help="the deformation angle (rad)", bounds=(0.0, math.pi),
                              difference=pi_minus_ratio)}

    side: int = parameter(60, "hexagon side (lattice spacings)", minimum=MIN_SIDE,
                          exclusive=False)
    thickness: float = parameter(0.102, "h (a)", minimum=0.0)
    separation: float = parameter(30.0, "S (a), 0 < S < side", minimum=0.0,
                                  default_text="side/2")
    amplitude: float = parameter(1.0, "A (k a^10); with a held beta, where the search "
                                 "starts", minimum=0.0,
                                 default_text="the paper's rules, A = h^2/0.102^2 * 30/S")
    xi: float = parameter(1.0, "range of the potentials (a)", minimum=0.0)
    k: float = parameter(1.0, "spring constant", minimum=0.0)
    # distance of the outer centres from the symmetry line; None: the paper's
    # side * sqrt(3) / 4 (Sec. III), which moves them when the sheet grows
    span: float | None = parameter(None, "outer centres' distance from the symmetry "
                                   "line (a; default side*sqrt(3)/4)", minimum=0.0)
    # a graded sheet: the disc around the tip at a/2 (a/4, ... for more
    # levels, each inside the previous: tip_inner); 0 keeps the paper's uniform lattice
    tip_radius: float = parameter(0.0, "radius (a) of the disc around the tip refined to "
                                  "a/2 (0: the uniform lattice)", minimum=0.0,
                                  exclusive=False)
    tip_levels: int = parameter(1, "refinement levels in the tip disc (a/2, a/4, ...), "
                                "each inside the previous (radii: tip_inner)", minimum=1,
                                exclusive=False)
    tip_at: float | None = parameter(None, "x (a) of the tip disc's centre", minimum=0.0,
                                     exclusive=False, default_text=f"{TIP_AT:g} S")
    # where the finer levels' rings go: a ring near the tip biases the width (rings at
    # 14 a: -0.7..+1.5 %, at 20 a and beyond: 0.2 % or less; docs/results/graded_crescent.md)
    tip_inner: float | None = parameter(None, "radius (a) of the innermost level's disc; "
                                        "the levels' radii evenly spaced from tip_radius "
                                        "to it", minimum=0.0, exclusive=False,
                                        default_text="each level inside half the previous")

    def __post_init__(self):
        super().__post_init__()
        # as many levels as the scene offers (coarser() says where they end: the
        # standard scene has two, side 30 with its tip disc and side 30 uniform; its
        # side-120 similar scene four); a graded scene's first is the uniform sheet.
        # Even (graded: odd) so that a chain cut short still starts on a uniform sheet
        object.__setattr__(self, "coarse_levels", 9 if self.tip_radius else 8)

    def validate(self) -> None:
        if isinstance(self.side, bool) or not isinstance(self.side, (int, np.integer)):
            raise ParameterError("side", f"crescent: side must be an integer, got {self.side!r}")
        super().validate()
        if not self.separation < self.side:
            raise ParameterError("separation", "crescent: separation must lie inside the "
                                 f"sheet (S < side = {self.side}), got {self.separation:g}")
        if self.span is not None and not self.span < self.side * math.sqrt(3.0) / 2:
            raise ParameterError("span", "crescent: span must lie inside the sheet (span < "
                                 f"{self.side}*sqrt(3)/2), got {self.span:g}")
        if isinstance(self.tip_levels, bool) or not isinstance(self.tip_levels, (int, np.integer)):
            raise ParameterError("tip_levels", "crescent: tip_levels must be an integer, got "
                                 f"{self.tip_levels!r}")
        if self.tip_radius:
            x0 = self.tip_x0
            if not x0 + self.tip_radius < self.side * math.sqrt(3.0) / 2 - 1:
                raise ParameterError("tip_radius", "crescent: the tip disc must lie inside "
                                     f"the sheet (x {x0:g} + r {self.tip_radius:g} < "
                                     f"{self.side * math.sqrt(3.0) / 2 - 1:.3g})")
            if self.tip_inner is not None and not self.tip_inner <= self.tip_radius:
                raise ParameterError("tip_inner", "crescent: the innermost disc must lie "
                                     f"inside the outermost (tip_inner {self.tip_inner:g} "
                                     f"<= tip_radius {self.tip_radius:g})")
            if self.tip_radii[-1] < 2.0:
                raise ParameterError("tip_inner" if self.tip_inner is not None
                                     else "tip_levels", f"crescent: {self.tip_levels} "
                                     f"levels in a disc of radius {self.tip_radius:g} leave "
                                     "the innermost under 2 a across")
        elif self.tip_inner is not None:
            raise ParameterError("tip_inner", "crescent: tip_inner needs a tip disc "
                                 "(tip_radius > 0)")

    @property
    def tip_radii(self) -> tuple[float, ...]:
        """Each level's disc radius (a), outermost first: from ``tip_radius`` to
        ``tip_inner`` evenly, or halving (``tip_inner`` None); () on the uniform lattice."""
        if not self.tip_radius:
            return ()
        n, r = int(self.tip_levels), float(self.tip_radius)
        if self.tip_inner is None or n == 1:
            return tuple(r / 2**level for level in range(n))
        step = (r - float(self.tip_inner)) / (n - 1)
        return tuple(r - step * level for level in range(n))

    def estimated_nodes(self) -> float:
        """The hexagon's nodes and those each tip disc level adds (three per node of
        the disc at the spacing before)."""
        n = float(hexagon_nodes(self.side))
        for level, r in enumerate(self.tip_radii):
            n += 3 * lattice_nodes(math.pi * r * r, 0.5**level)
        return n

    @property
    def tip_x0(self) -> float:
        """x (a) of the tip disc's centre: ``tip_at``, or :data:`TIP_AT` S."""
        return TIP_AT * self.separation if self.tip_at is None else float(self.tip_at)

    def sheet(self) -> Atoms:
        """The flat sheet: the hexagon, refined in the tip disc when ``tip_radius`` > 0
        (the disc symmetric about y = 0, so :class:`MirrorSymmetry` applies)."""
        if not self.tip_radius:
            return hexagonal_sheet(self.side)
        return _graded_sheet(self.side, self.tip_radii, self.tip_x0).copy()

    @classmethod
    def create(cls, **given) -> CrescentScene:
        """S defaults to side/2, A to the paper's rules at (h, S)."""
        given = {k: v for k, v in given.items() if v is not None}
        side = given.get("side", 60)
        given.setdefault("separation", side / 2)
        given.setdefault("amplitude", scaled_amplitude(given.get("thickness", 0.102),
                                                       given["separation"])
                         if given["separation"] > 0 else 1.0)
        return cls(**given)

    @property
    def J(self) -> float:
        return J_from_thickness(self.thickness, k=self.k)

    def centers(self) -> np.ndarray:
        """(6, 3) potential centres in the paper's order."""
        s = self.separation
        y = self.side * math.sqrt(3.0) / 4.0 if self.span is None else self.span
        return np.array(
            [(s, y, 0), (s, 0, 0), (s, -y, 0), (-s, y, 0), (-s, 0, 0), (-s, -y, 0)], float
        )

    def amplitudes(self) -> np.ndarray:
        a = self.amplitude
        return np.array([a, 2 * a, a, a, 2 * a, a])

    def terms(self) -> list:
        """The six RepulsivePotential terms, in the paper's order; per area on a graded
        sheet (node weights :func:`~ase_sheet.mesh.refinement.area_weights`), so that refining
        changes no physics."""
        w = area_weights(self.sheet()) if self.tip_radius else None
        return [
            RepulsivePotential(c, a, xi=self.xi, weights=w)
            for c, a in zip(self.centers(), self.amplitudes(), strict=True)
        ]

    def build(self, start: str | None = None, *, pin: bool = True,
              cone: dict | None = None) -> Atoms:
        """The sheet from ``start``: ``"cone"`` (symmetry-breaking developable cone,
        :func:`~.start.cone_guess` with keyword arguments ``cone``) or ``"dents"`` (the
        paper's start; it relaxes to the symmetric, crescent-free state).  ``pin``
        fixes x of the centre node (the soft rigid x-translation)."""
        start = "cone" if start is None else start
        atoms = self.sheet()
        pos = atoms.positions
        if start == "cone":
            # the cone's lengths in units of xi, so that a similar (coarser) scene
            # starts from a similar shape; xi = 1 gives cone_guess's defaults
            lengths = {"core": 3.0 * self.xi, "dent": 0.5 * self.xi, "width": 4.0 * self.xi}
            pos[:, 2] = cone_guess(pos, self, **{**lengths, **(cone or {})})
        elif start == "dents":
            pos[:, 2] = dents(pos, self)
        else:
            why = (" (the 'coarse' start was withdrawn: it relaxed the scene with A halved "
                   "on a lattice of twice the spacing, not a similar scene, and the sheet "
                   "escaped the potentials on every scene tried)" if start == "coarse" else "")
            raise ValueError(f"start must be 'cone' or 'dents', got {start!r}{why}")
        atoms.positions = pos
        atoms.set_constraint(MirrorSymmetry.from_atoms(atoms, pin="center" if pin else None))
        self.apply(atoms)
        return atoms

    coarse_levels = 8
    # a start needs no particular path: without refreshing the preconditioner on every
    # poor step the standard scene's side-30 level takes 168 Newton steps, not 310 (to
    # another coarse minimum, the same final state: docs/benchmarks/relax_cold.md)
    coarse_options = {"refactor_on_poor_step": False}

    def coarser(self) -> CrescentScene | None:
        """The next level of a cold start (:func:`.levels.coarser`)."""
        return levels.coarser(self)

    def prolong(self, coarse: Atoms) -> Atoms:
        """This scene's sheet with ``coarse``'s state on it (:func:`.levels.prolong_onto`)."""
        return levels.prolong_onto(self, coarse)

    def refined(self, m: dict) -> CrescentScene | None:
        """One tip level more about the measured tip (:func:`.levels.refined`)."""
        return levels.refined(self, m)

    def todict(self) -> dict:
        d = {**asdict(self), "J": self.J}
        if d["span"] is None:  # the paper's placement: stored states stay as they were
            del d["span"]
        if not d["tip_radius"]:  # the uniform lattice: stored states as they were
            for key in ("tip_radius", "tip_levels", "tip_at", "tip_inner"):
                del d[key]
        else:  # defaults not written: stored graded states stay as they were
            for key in ("tip_at", "tip_inner"):
                if d[key] is None:
                    del d[key]
        return d

    def check(self, atoms: Atoms, dent_margin: float = 4.0, **_) -> SceneCheck:
        """A crescent: the forcing's symmetry broken, every potential pushing its way
        (:func:`~.measure.check_crescent`), and a sharp tip on the line of symmetry
        (:func:`~.measure.has_sharp_tip`; a tipless state is another branch)."""
        c = check_crescent(atoms)
        if not c.found:
            return SceneCheck(False, c.message, details=c.todict())
        if not has_sharp_tip(atoms, exclude=dent_margin):
            return SceneCheck(False, "no crescent: the state is asymmetric but its line of "
                              "symmetry has no sharp tip (a smoothly bent sheet)",
                              branch=True, details=c.todict())
        return SceneCheck(True, c.message, details=c.todict())

    def measure(self, atoms: Atoms, tip_margin: float = 4.0, dent_margin: float = 4.0,
                row_spacing: float | None = None, **_) -> dict:
        """Every Sec. IV.A measurement (:func:`~.report.analyze`)."""
        return analyze(atoms, tip_margin=tip_margin, dent_margin=dent_margin,
                       row_spacing=row_spacing)

    def quantity(self, atoms: Atoms, name: str, **options) -> float:
        if name != "beta":
            return super().quantity(atoms, name, **options)
        return deformation_angle(atoms, **{k: v for k, v in options.items() if k in _MARGINS}).beta

    def record(self, m: dict) -> dict:
        kvp = {**super().record(m), "crescent": bool(m["flags"]["crescent_found"])}
        if "beta" in m:
            kvp["beta"] = float(m["beta"]["beta"])
            kvp["width"] = float(m["width"]["width"])
            for j, v in enumerate(m["crescent_radius"].values()):
                kvp[f"Rc{j + 1}"] = float(v)
        return kvp

    def describe(self, m: dict) -> list[str]:
        flags = m["flags"]
        lines: list[str] = []
        if "measurement_error" in flags:
            return [f"measurement failed: {flags['measurement_error']}"]
        if not flags["crescent_found"]:
            return lines
        w, b = m["width"], m["beta"]
        lines.append(f"beta = {b['beta']:.4f} rad (tip at x = {b['tip_x']:.2f} a)")
        lines.append(f"tip curvature {w['tip_curvature']:.4f} /a (at x = {w['tip_x']:.2f} a), "
                     f"width {w['width']:.3f} a; max |b2|,|b3| = "
                     f"{w['fit_quality_max_b2_b3']:.1e}")
        if not flags.get("sharp_tip", True):
            state = ("this converged state" if flags.get("converged")
                     else "this state (not converged)")
            lines.append(
                f"warning: no sharp tip (|C_tip| is {w['tip_prominence']:.1f}x the median "
                f"|C_par| along the line): {state} is not a crescent, and its "
                "'width' and R_c measure nothing")
        if not flags.get("lattice_resolved", True):
            lines.append(
                f"warning: the crescent is {w['width'] / w.get('tip_spacing', 1.0):.2f} "
                f"lattice spacings wide (< {LATTICE_WIDTH:g}): the tip curvature approaches "
                "1/a and the lattice no longer acts as a continuum")
        mixed = [k for k, ok in flags.get("crescent_line_one_sided", {}).items() if not ok]
        if mixed:
            lines.append(
                "warning: R_c " + ", ".join(mixed) + ": the chosen stretching maxima lie on "
                "both sides of the tip (a row's maximum jumped across the plateau): that "
                "R_c is not a circle's radius")
        rc = ", ".join(f"{k}: {v:.3f}" for k, v in m["crescent_radius"].items())
        lines.append(f"R_c [a] ({rc}); top 3 % of nodes hold "
                     f"{100 * m['stretching']['top3_share']:.1f} % of the stretching energy")
        return lines

    def advice(self) -> str:
        """The standard scene (side 60) scaled to this side, as its coarser levels are
        (every length times f = side / 60, A times f^8: :mod:`.levels`)."""
        if self.side == 60:
            return ""
        f = self.side / 60
        return (f"the standard scene scaled to side {self.side} (lengths x {f:.4g}, A x "
                f"{f:.4g}^8): --thickness {0.102 * f:.4g} --separation {30 * f:.4g} "
                f"--amplitude {f**8:.4g} --xi {f:.4g}")

    def headline(self, m: dict) -> str:
        b = m.get("beta", {}).get("beta", float("nan"))
        w = m.get("width", {}).get("width", float("nan"))
        return f"beta {b:.4f}, width {w:.3f} a"

    def figures(self, m: dict, stem) -> list[str]:
        return write_figures(m, stem)

    def ok(self, m: dict) -> bool:
        """Whether the measured state is a measurable crescent."""
        f = m["flags"]
        return bool(f["crescent_found"] and "measurement_error" not in f
                    and f.get("sharp_tip", True))


@lru_cache(maxsize=8)
def _graded_sheet(side: int, radii: tuple[float, ...], x0: float) -> Atoms:
    sheet = hexagonal_sheet(side)
    for r in radii:
        sheet = refine(sheet, lambda c, r=r: np.hypot(c[:, 0] - x0, c[:, 1]) < r)
    return sheet
