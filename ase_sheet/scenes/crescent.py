"""The isolated crescent of Liang (paper Sec. III): a hexagon held by six potentials.

Centres at (+-S, 0, 0) (amplitude 2A) and (+-S, +-side*sqrt(3)/4, 0) (amplitude A),
xi = 1.  The paper numbers them 1 = (S, +y), 2 = (S, 0), 3 = (S, -y), 4 = (-S, +y),
5 = (-S, 0), 6 = (-S, -y); forces 2, 4, 6 push +z and 1, 3, 5 push -z.  A repulsive
potential pushes the sheet away from its centre, so "pushes +z" means the sheet
starts above that centre.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, fields, replace

import numpy as np
from ase import Atoms

from ..analysis.crescent import PUSH, CrescentCheck, check_crescent, has_sharp_tip
from ..analysis.profile import deformation_angle
from ..calculator import SheetCalculator
from ..constraints import MirrorSymmetry
from ..lattice import hexagonal_sheet, rest_positions
from ..material import J_from_thickness
from ..relaxation import relax
from ..terms import RepulsivePotential

__all__ = [  # the classification lives with the measurements; re-exported here
    "PUSH", "CrescentCheck", "CrescentScene", "check_crescent", "cone_guess", "crescent",
    "find_amplitude", "prolong", "restrict", "scaled_amplitude", "set_amplitude",
    "set_scene", "similar_scene",
]

#: Amplitude giving beta ~ 2.74 rad in the standard scene (side 60, h = 0.102 a,
#: S = 30 a); measured with ``find_amplitude`` (see benchmarks/bench_relax.py).
REFERENCE = {"thickness": 0.102, "separation": 30.0, "amplitude": 1.0}


@dataclass(frozen=True)
class CrescentScene:
    """Parameters of a crescent scene (lattice units: a = 1, k = 1)."""

    side: int = 60
    thickness: float = 0.102
    separation: float = 30.0
    amplitude: float = 1.0
    xi: float = 1.0
    k: float = 1.0
    # distance of the outer centres from the symmetry line; None: the paper's
    # side * sqrt(3) / 4 (Sec. III), which moves them when the sheet grows
    span: float | None = None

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

    def potentials(self) -> list:
        """The six RepulsivePotential terms, in the paper's order."""
        return [
            RepulsivePotential(c, a, xi=self.xi)
            for c, a in zip(self.centers(), self.amplitudes(), strict=True)
        ]

    @classmethod
    def from_info(cls, info: dict) -> CrescentScene:
        """The scene of ``atoms.info["crescent"]`` (extra keys such as J ignored; a
        state stored before ``span`` existed has the paper's placement)."""
        return cls(**{f.name: info[f.name] for f in fields(cls) if f.name in info})

    def todict(self) -> dict:
        d = {**asdict(self), "J": self.J}
        if d["span"] is None:  # the paper's placement: stored states stay as they were
            del d["span"]
        return d


def scaled_amplitude(thickness: float, separation: float, reference: dict | None = None) -> float:
    """The paper's rules for sweeps: A ~ h^2 at fixed S (fixed deformation while the
    bending modulus ~ h^2 changes) and A ~ 1/S at fixed h (fixed torque); Sec. IV.B-C."""
    ref = REFERENCE if reference is None else reference
    return ref["amplitude"] * (thickness / ref["thickness"]) ** 2 * (ref["separation"] / separation)


def cone_guess(
    positions: np.ndarray,
    scene: CrescentScene,
    slope: float = 0.15,
    core: float = 3.0,
    dent: float = 0.5,
    width: float = 4.0,
) -> np.ndarray:
    """z of a developable-cone start with its apex at the origin, plus local dents.

    z = rho(r) [f0 + f1 cos(theta) + f3 cos(3 theta)], rho = sqrt(r^2 + core^2) - core,
    with f0 = -2 f3 (2 f0^2 = 8 f3^2: the curve on the unit sphere keeps length 2 pi to
    second order, so the cone is developable) and f1 = 0.  f0 != 0 breaks the
    (x, y, z) -> (-x, y, -z) symmetry of the forcing that a start of dents alone has
    (and every gradient method keeps); the dents, Gaussian bumps of ``width`` (a), put
    each centre at ``dent`` (a) on the side its force needs.  Lengths in lattice units.
    """
    x, y = positions[:, 0], positions[:, 1]
    r = np.hypot(x, y)
    th = np.arctan2(y, x)
    f3 = slope / 3.0
    rho = np.sqrt(r * r + core * core) - core
    cone = rho * (-2.0 * f3 + f3 * np.cos(3 * th))
    z = cone.copy()
    for c, push in zip(scene.centers(), PUSH, strict=True):
        d2 = (x - c[0]) ** 2 + (y - c[1]) ** 2
        near = np.exp(-d2 / (2.0 * width**2))
        zc = cone[np.argmin(d2)]
        z += near * (push * dent - zc)
    return z


def prolong(coarse_positions: np.ndarray, coarse_side: int) -> np.ndarray:
    """Positions on a hexagonal sheet of side 2*coarse_side from one of coarse_side.

    The fine lattice has half the spacing: a fine node is a coarse node or the
    midpoint of a coarse edge, and takes that node's (or the edge's mean) position,
    doubled so that lengths stay in the fine lattice's units.
    """
    sc, sf = int(coarse_side), 2 * int(coarse_side)
    cidx = -np.ones((2 * sc + 1, 2 * sc + 1), dtype=np.int64)
    n = 0
    for J in range(-sc, sc + 1):
        for I in range(-sc, sc + 1):
            if abs(I + J) <= sc:
                cidx[I + sc, J + sc] = n
                n += 1
    if n != len(coarse_positions):
        raise ValueError(f"{len(coarse_positions)} positions do not form a sheet of side {sc}")
    fine = []
    for j in range(-sf, sf + 1):
        for i in range(-sf, sf + 1):
            if abs(i + j) > sf:
                continue
            if i % 2 == 0 and j % 2 == 0:
                a = b = cidx[i // 2 + sc, j // 2 + sc]
            elif j % 2 == 0:  # along a1
                a, b = cidx[(i - 1) // 2 + sc, j // 2 + sc], cidx[(i + 1) // 2 + sc, j // 2 + sc]
            elif i % 2 == 0:  # along a2
                a, b = cidx[i // 2 + sc, (j - 1) // 2 + sc], cidx[i // 2 + sc, (j + 1) // 2 + sc]
            else:  # along a2 - a1
                a = cidx[(i + 1) // 2 + sc, (j - 1) // 2 + sc]
                b = cidx[(i - 1) // 2 + sc, (j + 1) // 2 + sc]
            fine.append((a, b))
    ab = np.array(fine)
    return coarse_positions[ab[:, 0]] + coarse_positions[ab[:, 1]]  # 2 * mean


def restrict(fine_positions: np.ndarray, fine_side: int) -> np.ndarray:
    """Positions on a hexagonal sheet of side fine_side/2 from one of fine_side: every
    other node (twice the spacing), lengths halved to stay in the coarse lattice's
    units.  The inverse of :func:`prolong` on the nodes both lattices share."""
    sf = int(fine_side)
    if sf % 2:
        raise ValueError(f"restrict needs an even side, got {sf}")

    def codes(side: int, scale: int) -> np.ndarray:
        flat = rest_positions({"lattice": "hexagonal", "side": side, "spacing": 1.0})
        j = np.rint(flat[:, 1] / (math.sqrt(3) / 2)).astype(np.int64)
        i = np.rint(flat[:, 0] - j / 2).astype(np.int64)
        return (scale * i + sf) * (2 * sf + 1) + (scale * j + sf)

    fine, coarse = codes(sf, 1), codes(sf // 2, 2)
    if len(fine_positions) != len(fine):
        raise ValueError(f"{len(fine_positions)} positions do not form a sheet of side {sf}")
    order = np.argsort(fine)
    return fine_positions[order[np.searchsorted(fine[order], coarse)]] / 2.0


#: Amplitude factor per doubling of the sheet in lattice units at fixed xi (see
#: :func:`similar_scene`).
SIMILARITY_AMPLITUDE = 512.0


def similar_scene(atoms: Atoms, factor: float, amplitude: float | None = None) -> Atoms:
    """The same physical scene on a lattice ``factor`` (2 or 1/2) times finer: side, h
    and S times ``factor`` in lattice units, positions prolonged or restricted from
    ``atoms`` (the same shape in units of h), A times 512 per doubling unless given.

    Why 512 (the paper's Sec. IV.A check, halving a): at fixed xi the push of a centre
    on a sheet at distance d sums A d^-8 over the nodes near it, whose density is fixed
    in units of a, so doubling d costs 2^8; and the force needed for the same shape
    doubles (bending ~ h^2 over a lever arm ~ S).  A start, not an answer: match beta
    with :func:`find_amplitude` (measured: beta 2.712 against 2.742 at side 120).
    """
    info = atoms.info["crescent"]
    side = int(info["side"])
    if factor == 2:
        pos = prolong(atoms.positions, side)
    elif factor == 0.5:
        pos = restrict(atoms.positions, side)
    else:
        raise ValueError(f"factor must be 2 or 0.5, got {factor!r}")
    amp = info["amplitude"] * SIMILARITY_AMPLITUDE ** math.log2(factor)
    new = crescent(
        side=int(round(side * factor)),
        thickness=info["thickness"] * factor,
        separation=info["separation"] * factor,
        amplitude=amp if amplitude is None else amplitude,
        xi=info["xi"],
        k=info["k"],
        span=None if info.get("span") is None else info["span"] * factor,
    )
    new.positions = pos
    return new


def crescent(
    side: int = 60,
    thickness: float = 0.102,
    separation: float = 30.0,
    amplitude: float | None = None,
    *,
    xi: float = 1.0,
    k: float = 1.0,
    start: str = "cone",
    pin: bool = True,
    cone: dict | None = None,
    span: float | None = None,
) -> Atoms:
    """The crescent scene, ready to relax (lattice units).

    ``amplitude`` None uses :func:`scaled_amplitude` (the reference amplitude scaled by
    the paper's rules).  ``start``: ``"cone"`` (symmetry-breaking developable cone,
    the default) or ``"dents"`` (the paper's start:
    only the nodes near the centres moved; it relaxes to the symmetric, crescent-free
    state, kept for tests).  ``cone``: keyword arguments for :func:`cone_guess`.
    ``pin`` fixes x of the centre node (the soft rigid x-translation).  ``span``:
    distance (a) of the outer centres from the symmetry line (default: the paper's
    side sqrt(3)/4); fix it to grow the sheet around an unchanged scene.
    Scene parameters are in ``atoms.info["crescent"]``.
    """
    for name, value in (("thickness", thickness), ("separation", separation)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            math.isfinite(value) and value > 0
        ):
            raise ValueError(f"{name} must be a positive number (a), got {value!r}")
    if amplitude is None:
        amplitude = scaled_amplitude(thickness, separation)
    if not (np.isfinite(amplitude) and amplitude > 0):
        raise ValueError(f"amplitude must be > 0, got {amplitude!r}")
    if not (0 < separation < side):
        raise ValueError(f"separation must lie inside the sheet (0 < S < side = {side})")
    if span is not None and not (0 < span < side * math.sqrt(3.0) / 2):
        raise ValueError(f"span must lie inside the sheet (0 < span < {side}*sqrt(3)/2)")
    scene = CrescentScene(side, thickness, separation, float(amplitude), xi, k,
                          None if span is None else float(span))
    atoms = hexagonal_sheet(side)
    pos = atoms.positions
    if start == "cone":
        pos[:, 2] = cone_guess(pos, scene, **(cone or {}))
    elif start == "dents":
        for c, push in zip(scene.centers(), PUSH, strict=True):
            near = np.hypot(pos[:, 0] - c[0], pos[:, 1] - c[1]) < 2.5
            pos[near, 2] = push * 1.0
    else:
        why = (" (the 'coarse' start was withdrawn: it relaxed the scene with A halved on a "
               "lattice of twice the spacing, not a similar scene, and the sheet escaped "
               "the potentials on every scene tried)" if start == "coarse" else "")
        raise ValueError(f"start must be 'cone' or 'dents', got {start!r}{why}")
    atoms.positions = pos
    atoms.set_constraint(MirrorSymmetry.from_atoms(atoms, pin="center" if pin else None))
    atoms.calc = SheetCalculator(k=k, thickness=thickness, potentials=scene.potentials())
    atoms.info["crescent"] = scene.todict()
    return atoms


def set_scene(
    atoms: Atoms,
    thickness: float | None = None,
    separation: float | None = None,
    amplitude: float | None = None,
) -> None:
    """Move a crescent scene to new h, S and/or A in place, keeping its positions (the
    start of a continuation step).  The calculator is updated (results discarded), or
    built if the atoms have none (e.g. after ``atoms.copy()``)."""
    scene = CrescentScene.from_info(atoms.info["crescent"])
    new = {"thickness": thickness, "separation": separation, "amplitude": amplitude}
    scene = replace(scene, **{k: float(v) for k, v in new.items() if v is not None})
    if isinstance(atoms.calc, SheetCalculator):
        atoms.calc.set(thickness=scene.thickness, potentials=scene.potentials())
    else:
        atoms.calc = SheetCalculator(
            k=scene.k, thickness=scene.thickness, potentials=scene.potentials()
        )
    atoms.info["crescent"] = scene.todict()


def set_amplitude(atoms: Atoms, amplitude: float) -> None:
    """Change A of a crescent scene in place (potentials rebuilt, results discarded)."""
    set_scene(atoms, amplitude=amplitude)


def find_amplitude(
    atoms: Atoms,
    beta: float,
    tol: float = 0.005,
    fmax: float = 1e-7,
    max_iter: int = 10,
    exponent: float = 0.075,
    log=None,
    beta_options: dict | None = None,
    **relax_options,
) -> tuple[float, list[dict]]:
    """Find A giving deformation angle ``beta`` (rad) by continuation, in place.

    Measured here (h = 0.102, S = 30): pi - beta grows roughly like A^0.05-0.1, so A
    spans decades for a few tenths of a radian.  Each trial relaxes from the previous
    relaxed state; the next A is a secant step in (log A, log(pi - beta)), starting from
    ``exponent``.  A trial that loses the crescent's sharp tip (``has_sharp_tip``: a
    tipless branch can have the target beta) is not measured: the search returns to
    the last A that kept it and halves the step.  Stops when |beta - target| <= ``tol``;
    returns (A, history) with one dict per trial (A, beta (None for a tipless trial),
    energy, converged).  ``beta_options`` go to
    :func:`~ase_sheet.analysis.deformation_angle` (its margins are a measurement
    choice: use the same ones when comparing scenes).  Raises RuntimeError if it fails.
    """
    if not (0 < beta < math.pi):
        raise ValueError(f"beta must lie in (0, pi), got {beta!r}")
    history: list[dict] = []
    amp = float(atoms.info["crescent"]["amplitude"])
    target = math.log(math.pi - beta)
    slope = exponent
    margin = (beta_options or {}).get("dent_margin", 4.0)
    good = None  # (A, positions) of the last trial that kept the crescent's tip
    for _ in range(max_iter):
        set_amplitude(atoms, amp)
        res = relax(atoms, fmax=fmax, quiet=True, **relax_options)
        check = check_crescent(atoms)
        if not check.found:
            raise RuntimeError(f"find_amplitude: at A = {amp:.4g}: {check.message}")
        if not has_sharp_tip(atoms, exclude=margin):
            # a tipless branch can have the same beta: step back towards the last
            # A that kept the tip instead of measuring this one
            history.append({"amplitude": amp, "beta": None, "energy": res.energy,
                            "converged": res.converged, "sharp_tip": False})
            if log is not None:
                log.write(f"  A = {amp:.5g}: no sharp tip, halving the step\n")
            if good is None:
                raise RuntimeError(f"find_amplitude: at A = {amp:.4g} the sheet has no "
                                   "sharp tip (not a crescent)")
            amp = math.sqrt(amp * good[0])
            atoms.positions = good[1]
            continue
        good = (amp, atoms.positions.copy())
        b = deformation_angle(atoms, **(beta_options or {})).beta
        history.append(
            {"amplitude": amp, "beta": b, "energy": res.energy, "converged": res.converged}
        )
        if log is not None:
            state = "converged" if res.converged else "NOT converged"
            log.write(f"  A = {amp:.5g}: beta = {b:.4f} rad ({state})\n")
            log.flush()
        if abs(b - beta) <= tol:
            return amp, history
        measured = [t for t in history if t["beta"] is not None]
        if len(measured) >= 2:
            h0, h1 = measured[-2], measured[-1]
            dy = math.log(math.pi - h1["beta"]) - math.log(math.pi - h0["beta"])
            dx = math.log(h1["amplitude"]) - math.log(h0["amplitude"])
            if dx != 0 and dy / dx > 1e-3:
                slope = dy / dx
        step = (target - math.log(math.pi - b)) / slope
        amp = amp * math.exp(float(np.clip(step, -math.log(30.0), math.log(30.0))))
    last = [t["beta"] for t in history if t["beta"] is not None][-1]
    raise RuntimeError(f"find_amplitude: beta {last:.4f} after {max_iter} trials, target {beta}")
