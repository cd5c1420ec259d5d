"""The fleet coordinator: which vehicle does which task, re-allocated as the mission goes (issue 15)."""
