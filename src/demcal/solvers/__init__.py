"""One adapter per solver; importing this package registers them."""
from .base import SOLVERS, SolverAdapter, solvers_running
from . import liggghts, yade  # noqa: F401  (registration)

__all__ = ["SOLVERS", "SolverAdapter", "solvers_running"]
