"""The fault assessment stage of the per-cycle chain (dissertation 7.5, "fault diagnosis").

Stable interface: ``FaultAssessor(cfg).assess(cycle, link_events) -> (confidence, events)``.

What it assesses now is the hardware and link level of 7.5: "it can be checked if all sensors
are connected …, if the supply voltage of the sensors is available, and if all sensors can be
properly fired", and whether the serial data are "complete, correct, and accurately timed".
The acquisition layer's :class:`~sonard.acquisition.link_monitor.LinkMonitor` detects these
conditions (debounced, edge-triggered ``FaultEvent`` s); the assessor takes its events of the
cycle, keeps which sensors are declared faulty, adds what only the processing chain knows
(``localization_lost``), and returns all events for the fault protocol. It never emits a
board-level entry itself, so nothing is logged twice.

The perceptual assessment of chapter 7 (simulation-based ``cs``, 7.3; neighborhood-based
``cn``, 7.4; overall ``co = λ1·cs + λ2·cn`` with threshold tf, eqs. 7.3–7.6) plugs in here
later. Until then the confidence record says honestly what is known:

* ``simulation``, ``neighborhood``, ``overall``: ``null`` (not computed; a board check gives no
  confidence figure, and inventing one would mislead a controller);
* ``faulty``: sensors declared not ok by the link monitor, plus those whose ``sensor_ok`` bit
  is clear in this very cycle (they did not fire), all sensors while the supply voltage is
  missing;
* ``unassessed``: every other sensor (no perceptual evidence either way this cycle).

Pure: no I/O, no asyncio.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

import numpy as np

from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle
from sonard.faults.events import FaultEvent


class FaultAssessor:
    """Keeps the declared-faulty sensors from link events; reports localization loss."""

    def __init__(self, cfg: SonardConfig) -> None:
        self.count = cfg.sensors.sensor_count
        self._declared: set[int] = set()
        self._supply_bad = False
        self._lost = False

    def _track(self, ev: FaultEvent) -> None:
        if ev.kind == "sensor_not_ok":
            if ev.severity == "cleared":
                self._declared.difference_update(ev.sensors)
            else:
                self._declared.update(ev.sensors)
        elif ev.kind == "supply_voltage":
            self._supply_bad = ev.severity != "cleared"

    def assess(
        self,
        cycle: Cycle,
        link_events: Iterable[FaultEvent] = (),
        *,
        pose_lost: bool | None = None,
        now: float | None = None,
    ) -> tuple[dict[str, Any], list[FaultEvent]]:
        """The confidence record of ``cycle`` and the fault events to record.

        ``link_events``: the link monitor's events since the previous call (passed through);
        ``pose_lost``: the localizer's ``lost`` flag this cycle (``None``: no estimate).
        """
        events = list(link_events)
        for ev in events:
            self._track(ev)
        if pose_lost is not None and pose_lost != self._lost:
            self._lost = pose_lost
            t = time.time() if now is None else now
            seq = {"seq": float(cycle.seq)}
            events.append(
                FaultEvent(t, "warning", "localization_lost", "localization lost", evidence=seq)
                if pose_lost
                else FaultEvent(
                    t, "cleared", "localization_lost", "localization recovered", evidence=seq
                )
            )
        ok = np.asarray(cycle.sensor_ok, dtype=np.bool_)[: self.count]
        faulty = set(self._declared) | {int(i) for i in np.flatnonzero(~ok)}
        if self._supply_bad or not cycle.supply_ok:
            faulty = set(range(self.count))
        confidence: dict[str, Any] = {
            "simulation": None,
            "neighborhood": None,
            "overall": None,
            "faulty": sorted(faulty),
            "unassessed": [i for i in range(self.count) if i not in faulty],
        }
        return confidence, events

    @property
    def declared(self) -> list[int]:
        """Sensors declared faulty (debounced) after the last cycle."""
        return list(range(self.count)) if self._supply_bad else sorted(self._declared)
