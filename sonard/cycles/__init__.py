"""Measurement cycles: the in-memory model (numpy arrays per echo path) and the JSONL format."""

from sonard.cycles.model import MAX_ECHOES, Cycle, LaserScan

__all__ = ["MAX_ECHOES", "Cycle", "LaserScan"]
