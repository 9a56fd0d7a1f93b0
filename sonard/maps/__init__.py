"""Line maps: the model (segments with optional extras) and the map file (interfaces.md 4)."""

from sonard.maps.mapfile import load_map, map_to_dict, parse_map, write_map
from sonard.maps.model import LineMap, MapSegment

__all__ = ["LineMap", "MapSegment", "load_map", "map_to_dict", "parse_map", "write_map"]
