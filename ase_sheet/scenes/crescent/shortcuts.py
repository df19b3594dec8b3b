"""One-call shortcuts on the crescent scene: build it, move it to new parameters, find
the amplitude of a deformation angle (lattice units)."""

from __future__ import annotations

import math
from typing import cast

from ase import Atoms

from ..base import scene_of
from ..target import hold
from .scene import CrescentScene, scaled_amplitude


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
    """The crescent scene, ready to relax (lattice units): ``CrescentScene(...).build()``.

    ``amplitude`` None uses :func:`scaled_amplitude` (the reference amplitude scaled by
    the paper's rules).  ``start``, ``pin``, ``cone``: see :meth:`CrescentScene.build`.
    ``span``: distance (a) of the outer centres from the symmetry line (default: the
    paper's side sqrt(3)/4); fix it to grow the sheet around an unchanged scene.
    Scene parameters are in ``atoms.info["crescent"]``.
    """
    if amplitude is None and isinstance(thickness, (int, float)) and isinstance(
            separation, (int, float)) and separation > 0:
        amplitude = scaled_amplitude(thickness, separation)
    # amplitude None (a thickness or separation that is no number): validate() says which
    scene = CrescentScene(side, thickness, separation,
                          cast(float, amplitude if amplitude is None else float(amplitude)),
                          xi, k, None if span is None else float(span))
    return scene.build(start, pin=pin, cone=cone)


def set_scene(
    atoms: Atoms,
    thickness: float | None = None,
    separation: float | None = None,
    amplitude: float | None = None,
) -> None:
    """Move a crescent scene to new h, S and/or A in place, keeping its positions (the
    start of a continuation step).  The calculator is updated (results discarded), or
    built if the atoms have none (e.g. after ``atoms.copy()``)."""
    new = {"thickness": thickness, "separation": separation, "amplitude": amplitude}
    scene = scene_of(atoms).replace(**{k: float(v) for k, v in new.items() if v is not None})
    scene.apply(atoms)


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
    """Find A giving deformation angle ``beta`` (rad) by continuation, in place: the
    generic :func:`~ase_sheet.scenes.target.hold` of the scene's ``beta`` target.

    Measured here (h = 0.102, S = 30): pi - beta grows roughly like A^0.05-0.1, so A
    spans decades for a few tenths of a radian; the secants run in (log A,
    log(pi - beta)) from the slope ``exponent``.  A trial that loses the crescent's
    sharp tip (a tipless branch can have the target beta) is not measured.
    ``beta_options`` (tip_margin, dent_margin) go to
    :func:`~ase_sheet.scenes.crescent.profile.deformation_angle` and the tip test (its
    margins are a measurement choice: use the same ones when comparing scenes).
    Returns (A, history); raises RuntimeError if it fails.
    """
    if not (0 < beta < math.pi):
        raise ValueError(f"beta must lie in (0, pi), got {beta!r}")
    return hold(atoms, "beta", beta, tol, fmax=fmax, max_iter=max_iter, slope=exponent,
                log=log, options=beta_options, **relax_options)
