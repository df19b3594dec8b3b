"""What a relax() call is given besides the method: a prelude, a recording, a log."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import IO


@dataclass(frozen=True)
class Prelude:
    """A cheap first stage before Newton, to ``fmax`` (k a)."""

    method: str = "lbfgs"
    fmax: float = 1e-3


@dataclass(frozen=True)
class Recording:
    """A ``.traj`` of the run: frames every ``interval`` steps (default: the method's,
    :class:`~.methods.Method`), the start and the final state with per-node energies;
    written to a temporary file and renamed when the run ends; an existing file is
    replaced only with ``overwrite``.  ``checked``: the caller checked the path before
    its own work began (a multilevel start), so relax() does not refuse it again; a
    file that appeared meanwhile gets the result beside it."""

    path: str
    interval: int | None = None
    overwrite: bool = False
    checked: bool = False


@dataclass(frozen=True)
class Log:
    """Progress lines to ``stream`` at most every ``every`` seconds."""

    stream: IO = sys.stdout
    every: float = 5.0
