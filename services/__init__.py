"""The services of the mission system, one folder each: pure algorithm modules plus, later, a thin ``service.py``."""
