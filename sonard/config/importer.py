"""``[importer]``: how ``sonard import ranges`` / ``rosbag`` map a recording onto the ring
(docs/real-data.md). Ignored by everything else."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from sonard.config.base import Section

Index = Annotated[int, Field(ge=0, le=31)]


class ImporterConfig(Section):
    # a range at or above this is "no echo": the path was listened to and heard nothing
    no_return_m: Annotated[float, Field(gt=0.0)] = 5.0  # range ≥ this (m): no echo
    # import ranges: the [sensors] index of each range column, in column order (empty: column
    # k is sensor k); further columns (a label) are ignored
    csv_columns: list[Index] = Field(default_factory=list)  # [sensors] index per range column
    csv_period_s: Annotated[float, Field(gt=0.0)] = 0.25  # time between two rows
    # import rosbag: topics (the command line's --sonar-topic/--odom-topic/--laser-topic win)
    sonar_topic: str = ""  # sensor_msgs/PointCloud, PointCloud2 or Range; "" = none
    odom_topic: str = ""  # nav_msgs/Odometry; "" = none
    laser_topic: str = ""  # sensor_msgs/LaserScan (taken in the robot frame); "" = none
    # PointCloud / PointCloud2 sonar: the point index of each [sensors] sensor (empty: point k
    # is sensor k); a sensor's range is the distance of its point from its mount
    cloud_points: list[Index] = Field(default_factory=list)  # point index per [sensors] sensor
    # Range sonar: the header frame_id of each [sensors] sensor, in sensor order
    range_frames: list[str] = Field(default_factory=list)  # frame_id per [sensors] sensor
    # Range sonar: readings are gathered into cycles this long (the latest per sensor)
    range_period_s: Annotated[float, Field(gt=0.0)] = 0.25  # cycle length of Range readings (s)
