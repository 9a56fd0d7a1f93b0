"""Map targets (defined in :mod:`sonard.landmarks.types`, below mapping and localization)."""

from sonard.landmarks.types import MapTarget as MapTarget
from sonard.landmarks.types import PoseWithCovariance as PoseWithCovariance
