"""The world service: the operating field (real coastline, currents, obstacles, task graph)."""
