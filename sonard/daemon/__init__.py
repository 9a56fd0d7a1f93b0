"""The sonard daemon: acquisition → processing → fault assessment → Zenoh (``sonard run``)."""
