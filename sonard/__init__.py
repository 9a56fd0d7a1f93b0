"""sonard: perception from a ring of wide-angle ultrasonic sensors."""

__version__ = "0.1.0"
