"""Relaxation: the methods' table, the guards that stop a stage, and relax()."""

from .guards import Status
from .methods import METHODS, Method, make_optimizer
from .options import Log, Prelude, Recording
from .run import MAX_ESCAPES, ConvergenceWarning, RelaxResult, relax

__all__ = ["MAX_ESCAPES", "METHODS", "ConvergenceWarning", "Log", "Method", "Prelude",
           "Recording", "RelaxResult", "Status", "make_optimizer", "relax"]
