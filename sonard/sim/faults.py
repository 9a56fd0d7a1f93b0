"""Injected faults: per sensor (dissertation 2.3.2: blind, hallucinating, squinting, …) and
on the serial link (applied by the board emulator).

Spec strings (``--fault``): ``SENSOR:KIND[:PARAM]`` or ``link:KIND[:PARAM]``.

=============== ======================================================= ==========
kind            effect                                                  PARAM
=============== ======================================================= ==========
dead            silent: no echo on any path it transmits or receives;    –
                the board still reports it connected (software must
                find it)
disconnected    silent and its ``sensor_ok`` bit cleared                 –
covered         blocked membrane: a constant near direct echo, no        tof µs
                cross echoes                                             (1300)
hallucinating   random echoes on every path it receives                  per path (1.0)
miscalibrated   times of flight it measures scaled                       factor (1.15)
squinting       mounted at heading + PARAM degrees (the config is not)   deg (10)
intermittent    dead in a random PARAM fraction of the cycles            (0.3)
link:garbage    random bytes before a frame, with probability PARAM      (0.2)
link:crc        one byte of a frame flipped, with probability PARAM      (0.1)
link:drop       a frame not sent, with probability PARAM                 (0.1)
link:disconnect silence for 2 s after every PARAM frames                 (20)
=============== ======================================================= ==========
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from sonard.cycles.model import MAX_ECHOES
from sonard.geometry.ring import SensorMount, SensorRing

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

SENSOR_KINDS: dict[str, float] = {
    "dead": 0.0,
    "disconnected": 0.0,
    "covered": 1300.0,
    "hallucinating": 1.0,
    "miscalibrated": 1.15,
    "squinting": 10.0,
    "intermittent": 0.3,
}
LINK_KINDS: dict[str, float] = {"garbage": 0.2, "crc": 0.1, "drop": 0.1, "disconnect": 20.0}
DISCONNECT_S = 2.0


@dataclass(frozen=True, slots=True)
class SensorFault:
    sensor: int
    kind: str
    param: float


@dataclass(frozen=True, slots=True)
class LinkFault:
    kind: str
    param: float


@dataclass(frozen=True, slots=True)
class FaultSet:
    sensors: tuple[SensorFault, ...] = ()
    link: tuple[LinkFault, ...] = ()

    @staticmethod
    def parse(specs: Iterable[str], sensor_count: int | None = None) -> FaultSet:
        """From ``SENSOR:KIND[:PARAM]`` / ``link:KIND[:PARAM]`` strings; ValueError if bad."""
        sensors: list[SensorFault] = []
        link: list[LinkFault] = []
        for spec in specs:
            parts = spec.strip().split(":")
            if len(parts) not in (2, 3):
                raise ValueError(f"fault {spec!r}: expected SENSOR:KIND[:PARAM] or link:KIND")
            who, kind = parts[0].strip().lower(), parts[1].strip().lower()
            table = LINK_KINDS if who == "link" else SENSOR_KINDS
            if kind not in table:
                raise ValueError(f"fault {spec!r}: unknown kind {kind!r} (one of {sorted(table)})")
            try:
                param = float(parts[2]) if len(parts) == 3 else table[kind]
            except ValueError:
                raise ValueError(
                    f"fault {spec!r}: parameter {parts[2]!r} is not a number"
                ) from None
            if who == "link":
                link.append(LinkFault(kind, param))
                continue
            try:
                sensor = int(who)
            except ValueError:
                raise ValueError(f"fault {spec!r}: sensor {who!r} is not an index") from None
            if sensor < 0 or (sensor_count is not None and sensor >= sensor_count):
                raise ValueError(
                    f"fault {spec!r}: sensor {sensor} outside 0..{(sensor_count or 1) - 1}"
                )
            sensors.append(SensorFault(sensor, kind, param))
        return FaultSet(tuple(sensors), tuple(link))

    def link_param(self, kind: str) -> float | None:
        for f in self.link:
            if f.kind == kind:
                return f.param
        return None

    def true_ring(self, ring: SensorRing) -> SensorRing:
        """The ring as physically mounted: squinting sensors turned by their PARAM degrees."""
        sq = {f.sensor: f.param for f in self.sensors if f.kind == "squinting"}
        if not sq:
            return ring
        mounts = tuple(
            SensorMount(m.x, m.y, m.heading + math.radians(sq.get(i, 0.0)))
            for i, m in enumerate(ring.mounts)
        )
        return replace(ring, mounts=mounts)

    def apply(
        self,
        tx: IntArray,
        rx: IntArray,
        tof_us: FloatArray,
        sensor_ok: BoolArray,
        rng: np.random.Generator,
        max_tof_us: float = 12000.0,
    ) -> tuple[FloatArray, BoolArray]:
        """Sensor faults on one cycle's (P, MAX_ECHOES) times of flight and sensor_ok."""
        t = np.array(tof_us, dtype=np.float64, copy=True)
        ok = np.array(sensor_ok, dtype=np.bool_, copy=True)
        for f in self.sensors:
            s = f.sensor
            if s >= ok.shape[0]:
                continue
            on = (tx == s) | (rx == s)
            kind = f.kind
            if kind == "intermittent":
                kind = "dead" if rng.random() < f.param else ""
            if kind in ("dead", "disconnected"):
                t[on] = np.nan
                if kind == "disconnected":
                    ok[s] = False
            elif kind == "covered":
                t[on] = np.nan
                t[(tx == s) & (rx == s), 0] = f.param
            elif kind == "miscalibrated":
                on_rx = rx == s
                scaled = t[on_rx] * f.param
                # a time past the measuring window is not measured (3.2): lost, not scaled
                scaled[scaled > max_tof_us] = np.nan
                t[on_rx] = np.sort(scaled, axis=1)
            elif kind == "hallucinating":
                rows = np.flatnonzero(rx == s)
                n = rng.poisson(f.param, rows.size)
                extra = np.full((t.shape[0], MAX_ECHOES), np.nan)
                for r, k in zip(rows, np.minimum(n, MAX_ECHOES), strict=True):
                    extra[r, :k] = rng.uniform(0.0, max_tof_us, int(k))
                t = np.sort(np.concatenate([t, extra], axis=1), axis=1)[:, :MAX_ECHOES]
        return t, ok
