"""Simulation of the ultrasonic sensing system (docs/simulation.md).

Pure modules: :mod:`acoustics` (specular echo geometry, reused by fault detection 7.2),
:mod:`environment`, :mod:`schedule`, :mod:`noise`, :mod:`faults`, :mod:`laser`,
:mod:`odometry`; :mod:`scenarios` reads scenario files; :mod:`simulator` ties them together.
"""

from sonard.sim.acoustics import (
    PathEchoes,
    Radiation,
    shortest_distances,
    simulate_echoes,
    simulated_distances,
)
from sonard.sim.environment import Environment

__all__ = [
    "Environment",
    "PathEchoes",
    "Radiation",
    "shortest_distances",
    "simulate_echoes",
    "simulated_distances",
]
