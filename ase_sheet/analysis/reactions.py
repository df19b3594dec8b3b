"""What the supports do: every constraint's and every external term's force on the sheet.

A constraint that holds coordinates (ASE's FixAtoms, FixCartesian, FixedPlane,
FixedLine; the MirrorSymmetry's plane and pin) supplies minus the force on what it
holds: its reaction on node i is (P f)_i - f_i, f the raw forces
(``get_forces(apply_constraint=False)``) and P its projection.  At equilibrium the
reactions and the external terms' forces balance (elastic forces sum to zero), which
:func:`reactions` reports as ``balance``.  Forces in k a.
"""

from __future__ import annotations

import numpy as np
from ase import Atoms


def reactions(atoms: Atoms) -> dict:
    """The sheet's supports and loads, each as its total force on the sheet (3,):

    ``constraints``: [(name, total (3,), per node (N, 3))] each constraint alone;
    ``held``: (N, 3) all constraints together (what ``get_forces()`` removes) and
    ``held_total`` (3,); ``terms``: [(name, total (3,))] each external term
    (``calc.get_term_forces``); ``balance`` (3,): held_total plus the terms' forces,
    ~0 at equilibrium (as large as the force residual otherwise).
    """
    calc = atoms.calc
    if not hasattr(calc, "get_term_forces"):  # the loads would be missing from the balance
        got = "no calculator" if calc is None else f"a {type(calc).__name__}"
        raise ValueError(f"reactions need the external terms' forces, and these atoms have "
                         f"{got} (a state read by plain ASE keeps only its total forces): "
                         "ase_sheet.analysis.state.load_state(path) rebuilds the terms")
    raw = atoms.get_forces(apply_constraint=False)
    held = atoms.get_forces() - raw
    out = []
    for c in atoms.constraints:
        f = raw.copy()
        c.adjust_forces(atoms, f)
        out.append((type(c).__name__, (f - raw).sum(axis=0), f - raw))
    terms = [(type(t).__name__, f) for t, f in zip(calc.terms, calc.get_term_forces(atoms),
                                                  strict=True)]
    term_total = np.sum([f for _, f in terms], axis=0) if terms else np.zeros(3)
    return {"constraints": out, "held": held, "held_total": held.sum(axis=0), "terms": terms,
            "balance": held.sum(axis=0) + term_total}
