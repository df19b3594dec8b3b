"""Is a state converged?  Judged from the state itself: its largest constrained force
and the net external force on the sheet (lattice units: forces in k a)."""

from __future__ import annotations

import numpy as np
from ase import Atoms

#: The force tolerance (k a) relax(), the CLI and the studies use unless told otherwise.
DEFAULT_FMAX = 1e-9


def net_external_force(atoms: Atoms) -> np.ndarray:
    """Net external force on the sheet: term forces plus support reactions, (3,).

    Elastic forces sum to zero, and each support (the mirror pin, FixAtoms) supplies
    minus the force on the coordinates it holds, so this equals the sum of the
    constrained forces over all nodes.  It vanishes at equilibrium; a state whose
    every node is below ``fmax`` can still have it large (a collective soft-mode
    residual), which is why relax() checks both.
    """
    return atoms.get_forces().sum(axis=0)


def convergence_of(atoms: Atoms, fmax: float | None = None, net_tol: float | None = None) -> dict:
    """Is this state converged?  Judged from the state itself: its largest constrained
    force and its net external force, against ``fmax`` / ``net_tol`` (default: the
    targets of the ``atoms.info["relaxation"]`` record if there is one, else
    :data:`DEFAULT_FMAX`).  A record that does not describe this state (its fmax
    differs from the state's: the positions moved since) is reported, never trusted.

    Returns {"converged", "fmax", "net_force", "target_fmax", "target_net", "note"}.
    """
    record = atoms.info.get("relaxation") or {}
    if fmax is None:
        fmax = float(record.get("target_fmax", DEFAULT_FMAX))
    if net_tol is None:
        net_tol = float(record.get("target_net", fmax))
    f = float(np.abs(atoms.get_forces()).max())
    net = float(np.abs(net_external_force(atoms)).max())
    converged = f <= fmax and net <= net_tol
    if not record:
        note = "judged from the state (no relaxation record)"
    elif abs(float(record.get("fmax", np.nan)) - f) > 1e-6 * max(f, 1e-300) + 1e-15:
        note = (f"judged from the state; its relaxation record is stale (record fmax "
                f"{record.get('fmax'):.2e}, state {f:.2e}): the positions moved since")
    else:
        note = f"judged from the state; matches its relaxation record ({record.get('method')})"
    return {"converged": bool(converged), "fmax": f, "net_force": net,
            "target_fmax": fmax, "target_net": net_tol, "note": note}
