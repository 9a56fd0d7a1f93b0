"""The fault assessment stage of the per-cycle chain (dissertation 7.5, "fault diagnosis").

Stable interface: ``FaultAssessor(cfg).assess(cycle, link_events) -> (confidence, events)``.

What it assesses now is the hardware and link level of 7.5: "it can be checked if all sensors
are connected …, if the supply voltage of the sensors is available, and if all sensors can be
properly fired" (the board's ``sensor_ok`` bits and ``flags``), plus the serial-link events
the acquisition layer's link monitor reports, which it passes through. The perceptual
assessment of chapter 7 (simulation-based ``cs``, 7.3; neighborhood-based ``cn``, 7.4;
overall ``co = λ1·cs + λ2·cn`` with threshold tf, eqs. 7.3–7.6) plugs in here later; until then
the confidence record says honestly what is known:

* ``simulation``, ``neighborhood`` and ``overall``: ``null`` (not computed; a board check gives
  no confidence figure, and inventing one would mislead a controller);
* ``faulty``: the sensors the board reports not connected or not fired (all sensors when the
  supply voltage is missing); ``unassessed``: every other sensor (no perceptual evidence
  either way this cycle).

Events are edge-triggered: an entry when a condition starts, a ``cleared`` entry with the same
kind and sensors when it ends. Pure: no I/O, no asyncio.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle
from sonard.faults.events import FaultEvent


def blind_runs(dead: Sequence[bool], closed: bool) -> list[tuple[int, ...]]:
    """Maximal runs of adjacent dead sensors (wrapping around when the ring is closed)."""
    n = len(dead)
    if n == 0 or not any(dead):
        return []
    if all(dead):
        return [tuple(range(n))]
    start = 0
    if closed:  # begin right after an alive sensor so that no run is split by the wrap
        start = next(i for i in range(n) if not dead[i]) + 1
    runs: list[tuple[int, ...]] = []
    cur: list[int] = []
    for k in range(n):
        i = (start + k) % n if closed else k
        if dead[i]:
            cur.append(i)
        elif cur:
            runs.append(tuple(cur))
            cur = []
    if cur:
        runs.append(tuple(cur))
    return runs


class FaultAssessor:
    """Keeps which conditions are active and reports their starts and ends."""

    def __init__(self, cfg: SonardConfig) -> None:
        self.count = cfg.sensors.sensor_count
        self.closed = cfg.sensors.closed
        self.blind_max = cfg.faults.blind_sector_max
        self._not_ok: set[int] = set()
        self._blind: set[tuple[int, ...]] = set()
        self._supply_bad = False
        self._overrun = False
        self._lost = False

    def assess(
        self,
        cycle: Cycle,
        link_events: Iterable[FaultEvent] = (),
        *,
        pose_lost: bool | None = None,
        now: float | None = None,
    ) -> tuple[dict[str, Any], list[FaultEvent]]:
        """The confidence record of ``cycle`` and the fault events it starts or ends.

        ``link_events`` (from the link monitor) are passed through first; ``pose_lost`` is the
        localizer's ``lost`` flag of this cycle (``None``: no estimate, no change).
        """
        t = time.time() if now is None else now
        events = list(link_events)
        ok = np.asarray(cycle.sensor_ok, dtype=np.bool_)
        if ok.shape[0] != self.count:  # a board with another N: compare what overlaps
            ok = np.resize(ok, self.count) if ok.shape[0] else np.zeros(self.count, np.bool_)
        dead = ~ok
        seq = float(cycle.seq)

        not_ok = {int(i) for i in np.flatnonzero(dead)}
        for i in sorted(not_ok - self._not_ok):
            events.append(
                FaultEvent(
                    t,
                    "warning",
                    "sensor_not_ok",
                    f"sensor {i} not connected or not fired (board)",
                    (i,),
                    {"seq": seq},
                )
            )
        for i in sorted(self._not_ok - not_ok):
            events.append(
                FaultEvent(
                    t, "cleared", "sensor_not_ok", f"sensor {i} fires again", (i,), {"seq": seq}
                )
            )
        self._not_ok = not_ok

        blind = {r for r in blind_runs(dead.tolist(), self.closed) if len(r) > self.blind_max}
        for r in sorted(blind - self._blind):
            events.append(
                FaultEvent(
                    t,
                    "critical",
                    "blind_sector",
                    f"{len(r)} adjacent sensors blind (more than {self.blind_max})",
                    r,
                    {"width": float(len(r)), "seq": seq},
                )
            )
        for r in sorted(self._blind - blind):
            events.append(
                FaultEvent(
                    t,
                    "cleared",
                    "blind_sector",
                    f"sector {r[0]}..{r[-1]} sees again",
                    r,
                    {"width": float(len(r)), "seq": seq},
                )
            )
        self._blind = blind

        supply_bad = not cycle.supply_ok
        if supply_bad != self._supply_bad:
            events.append(
                FaultEvent(
                    t,
                    "critical",
                    "supply_voltage",
                    "sensor supply voltage missing",
                    evidence={"seq": seq},
                )
                if supply_bad
                else FaultEvent(
                    t,
                    "cleared",
                    "supply_voltage",
                    "sensor supply voltage back",
                    evidence={"seq": seq},
                )
            )
            self._supply_bad = supply_bad

        if cycle.dsp_overrun != self._overrun:
            self._overrun = cycle.dsp_overrun
            events.append(
                FaultEvent(
                    t,
                    "warning",
                    "dsp_overrun",
                    "DSP board cycle late (overrun flag)",
                    evidence={"seq": seq},
                )
                if self._overrun
                else FaultEvent(
                    t, "cleared", "dsp_overrun", "DSP board on time again", evidence={"seq": seq}
                )
            )

        if pose_lost is not None and pose_lost != self._lost:
            self._lost = pose_lost
            events.append(
                FaultEvent(
                    t, "warning", "localization_lost", "localization lost", evidence={"seq": seq}
                )
                if pose_lost
                else FaultEvent(
                    t,
                    "cleared",
                    "localization_lost",
                    "localization recovered",
                    evidence={"seq": seq},
                )
            )

        faulty = set(range(self.count)) if supply_bad else not_ok
        confidence: dict[str, Any] = {
            "simulation": None,
            "neighborhood": None,
            "overall": None,
            "faulty": sorted(faulty),
            "unassessed": [i for i in range(self.count) if i not in faulty],
        }
        return confidence, events

    @property
    def faulty(self) -> list[int]:
        """Sensors declared faulty after the last cycle."""
        return list(range(self.count)) if self._supply_bad else sorted(self._not_ok)
