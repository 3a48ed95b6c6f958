"""Solvers of the convex steps: the compiled step solver and line search, and Clarabel."""
