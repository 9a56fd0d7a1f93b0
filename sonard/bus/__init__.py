"""The Zenoh bus: key space, session, publishers, subscribers and queryables (interfaces.md 6)."""

from sonard.bus.keys import Keys
from sonard.bus.session import open_session, zenoh_config

__all__ = ["Keys", "open_session", "zenoh_config"]
