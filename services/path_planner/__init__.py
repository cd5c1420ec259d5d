"""The path planner: Firefly-optimised B-spline paths through currents and obstacles (section 3)."""
