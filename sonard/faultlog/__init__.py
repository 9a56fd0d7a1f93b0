"""The durable fault protocol: an SQLite journal of fault events (dissertation 7.5)."""

from sonard.faultlog.store import FaultEntry, FaultLog, resolve_fault_db

__all__ = ["FaultEntry", "FaultLog", "resolve_fault_db"]
