"""Hold a measured quantity at a target by adjusting one parameter of a scene.

The crescent's fixed-beta amplitude search, written once for any scene that declares
the quantity in :data:`Scene.targets`: each trial relaxes from the previous relaxed
state (continuation); the next value is a secant step in (log parameter,
``transform(quantity)``), clipped to a factor 30; a trial that ends on another
branch (:attr:`SceneCheck.branch`) is not measured: the search goes back to the last
trial on the intended branch and halves the step in log.
"""

from __future__ import annotations

import math

import numpy as np
from ase import Atoms

from ..relaxation import relax
from .base import scene_of


def hold(
    atoms: Atoms,
    quantity: str,
    value: float,
    tol: float,
    fmax: float = 1e-7,
    max_iter: int = 10,
    slope: float | None = None,
    log=None,
    options: dict | None = None,
    **relax_options,
) -> tuple[float, list[dict]]:
    """Adjust the parameter that holds ``quantity`` until |quantity - value| <= tol,
    relaxing ``atoms`` in place.  ``slope``: the first secant slope (default the
    Target's); ``options``: measurement options for the scene's ``check`` and
    ``quantity``; the rest go to :func:`~ase_sheet.relax`.  Returns (the parameter's
    value, history: one dict per trial with the parameter, the quantity (None for a
    trial on another branch), energy, converged).  Raises RuntimeError if the state
    leaves the scene or ``max_iter`` trials do not reach the target.
    """
    scene = scene_of(atoms)
    spec = scene.targets.get(quantity)
    if spec is None:
        raise ValueError(f"{scene.name}: cannot hold {quantity!r} (targets: "
                         f"{', '.join(scene.targets) or 'none'})")
    name = spec.parameter
    if name not in type(scene).in_place:  # a trial moves the state by apply() alone
        raise ValueError(f"{scene.name}: holding {quantity} adjusts {name}, which is not "
                         f"in {type(scene).__name__}.in_place: declare it there if apply() "
                         "moves a state to a new value")
    opts = dict(options or {})
    history: list[dict] = []
    x = float(getattr(scene, name))
    goal = spec.y(value)
    slope = spec.slope if slope is None else slope
    good = None  # (value, positions) of the last trial on the intended branch
    for _ in range(max_iter):
        scene = scene.replace(**{name: x})
        scene.apply(atoms)
        # a trial is not a result: no verdict (the caller's final relaxation gives it)
        res = relax(atoms, fmax=fmax, log=None, **{"certify": False, **relax_options})
        check = scene.check(atoms, **opts)
        if not check.ok and not check.branch:
            raise RuntimeError(f"hold {quantity}: at {name} = {x:.4g}: {check.message}")
        if not check.ok:
            history.append({name: x, quantity: None, "energy": res.energy,
                            "converged": res.converged, "branch": check.message})
            if log is not None:
                log.write(f"  {name} = {x:.5g}: {check.message}; halving the step\n")
            if good is None:
                raise RuntimeError(f"hold {quantity}: at {name} = {x:.4g}: {check.message}")
            x = math.sqrt(x * good[0])
            atoms.positions = good[1]
            continue
        good = (x, atoms.positions.copy())
        q = scene.quantity(atoms, quantity, **opts)
        history.append({name: x, quantity: q, "energy": res.energy, "converged": res.converged})
        if log is not None:
            state = "converged" if res.converged else "NOT converged"
            log.write(f"  {name} = {x:.5g}: {quantity} = {q:.4f} ({state})\n")
            log.flush()
        if abs(q - value) <= tol:
            return x, history
        measured = [t for t in history if t[quantity] is not None]
        if len(measured) >= 2:
            t0, t1 = measured[-2], measured[-1]
            dy = spec.y(t1[quantity]) - spec.y(t0[quantity])
            dx = math.log(t1[name]) - math.log(t0[name])
            if dx != 0 and dy / dx > spec.min_slope:
                slope = dy / dx
        step = (goal - spec.y(q)) / slope
        x = x * math.exp(float(np.clip(step, -math.log(30.0), math.log(30.0))))
    last = [t[quantity] for t in history if t[quantity] is not None][-1]
    raise RuntimeError(f"hold {quantity}: {last:.4f} after {max_iter} trials, target {value}")


def secant_slope(history: list[dict], quantity: str, spec) -> float | None:
    """d transform(quantity) / d log(parameter) from the last two measured trials of a
    :func:`hold` history for the Target ``spec`` (None if undefined or not above its
    ``min_slope``): the first slope of the next point's search."""
    history = [t for t in history if t.get(quantity) is not None]
    if len(history) < 2:
        return None
    h0, h1 = history[-2], history[-1]
    dx = math.log(h1[spec.parameter] / h0[spec.parameter])
    dy = spec.dy(h1[quantity], h0[quantity])
    return dy / dx if dx != 0 and dy / dx > spec.min_slope else None
