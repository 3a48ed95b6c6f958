"""Cross-checks of the planner: the IPOPT reference and the cvxpy versions of the steps."""
