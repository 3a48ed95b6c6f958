"""The planner: BCD runs (Algorithms 1 and 2), their starts and steps, and replanning."""
