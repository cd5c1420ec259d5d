"""The services of the mission system, one folder each: pure algorithm modules and a thin ``service.py``."""
