"""The route planner: Differential Evolution task allocation over the task graph (section 4)."""
