"""Robot → world of segments (defined in :mod:`sonard.landmarks.transform`)."""

from sonard.landmarks.transform import jacobian_to_world_wrt_pose as jacobian_to_world_wrt_pose
from sonard.landmarks.transform import line_to_world as line_to_world
from sonard.landmarks.transform import points_to_world as points_to_world
from sonard.landmarks.transform import segment_to_world as segment_to_world
