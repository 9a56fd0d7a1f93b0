"""Pure geometry: speed of sound, poses, lines in Hesse normal form, the sensor ring."""

from sonard.geometry.lines import Line, Segment, wrap_angle
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import EchoPaths, SensorMount, SensorRing
from sonard.geometry.sound import (
    cross_circle_radius,
    speed_of_sound,
    tof_to_cross_path,
    tof_to_direct_distance,
)

__all__ = [
    "EchoPaths",
    "Line",
    "Pose2",
    "Segment",
    "SensorMount",
    "SensorRing",
    "cross_circle_radius",
    "speed_of_sound",
    "tof_to_cross_path",
    "tof_to_direct_distance",
    "wrap_angle",
]
