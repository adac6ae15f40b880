"""Fold solver (paper §4.3–4.6): rest model, forces, fold filter, relaxation, staging."""
from foldgen.solver.solve import SolveResult, Solver, SolverParams, solve

__all__ = ["SolveResult", "Solver", "SolverParams", "solve"]
