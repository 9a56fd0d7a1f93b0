"""Corner phantoms and short duplicates (defined in :mod:`sonard.landmarks.corners`)."""

from sonard.landmarks.corners import CornerRule as CornerRule
from sonard.landmarks.corners import absorbs as absorbs
from sonard.landmarks.corners import angle_between as angle_between
from sonard.landmarks.corners import is_corner_phantom as is_corner_phantom
