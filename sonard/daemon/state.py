"""The daemon's shared state: one object every task module reads and writes.

The task modules (:mod:`~sonard.daemon.reader`, :mod:`~sonard.daemon.processing`,
:mod:`~sonard.daemon.faultwriter`, :mod:`~sonard.daemon.maploop`, :mod:`~sonard.daemon.status`,
:mod:`~sonard.daemon.inputs`, :mod:`~sonard.daemon.queryables`) are functions of a
:class:`DaemonState`; :class:`~sonard.daemon.service.Daemon` owns its life cycle (open, run the
task group, shut down). All fields are touched from the event loop only, except where a field
says otherwise (the pipeline thread writes ``work_started``; Zenoh threads read snapshots).
"""

from __future__ import annotations

import asyncio
import bisect
import contextlib
import math
import time
from collections import deque
from collections.abc import AsyncIterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import IO, Any, Protocol

import numpy as np
import zenoh

from sonard.acquisition.frame import DecoderCounters
from sonard.acquisition.link_monitor import LinkMonitor
from sonard.acquisition.ring_buffer import RingBuffer
from sonard.bus.keys import Keys
from sonard.bus.payloads import InputValidator, OdomMsg
from sonard.bus.pubsub import Publishers, Subscription
from sonard.config.model import SonardConfig
from sonard.cycles.bounds import InputBounds
from sonard.cycles.model import Cycle, LaserScan
from sonard.daemon.deadline import StageDeadline
from sonard.daemon.gcpause import GcPauses
from sonard.daemon.notify import Notifier
from sonard.faultlog.store import FaultLog
from sonard.faults.events import FaultEvent
from sonard.geometry.pose import Pose2
from sonard.pipeline import CycleProcessor


class CycleSource(Protocol):
    """What the reader needs: async iteration of cycles, decoder counters, a link state."""

    def __aiter__(self) -> AsyncIterator[Cycle]: ...

    @property
    def counters(self) -> DecoderCounters: ...

    @property
    def state(self) -> Any: ...


@dataclass(frozen=True, slots=True)
class Arrival:
    cycle: Cycle
    mono: float  # time.monotonic() when the reader got the decoded cycle


class Percentiles:
    """The last ``n`` samples; p50/p99/max in one numpy call."""

    def __init__(self, n: int = 1000) -> None:
        self._d: deque[float] = deque(maxlen=n)

    def add(self, v: float) -> None:
        self._d.append(v)

    def summary(self) -> dict[str, float | None]:
        if not self._d:
            return {"p50": None, "p99": None, "max": None}
        a = np.fromiter(self._d, dtype=np.float64, count=len(self._d))
        p50, p99 = np.percentile(a, [50.0, 99.0])
        return {
            "p50": round(float(p50), 3),
            "p99": round(float(p99), 3),
            "max": round(float(a.max()), 3),
        }


@dataclass(slots=True)
class Counters:
    received: int = 0
    processed: int = 0
    dropped_backlog: int = 0  # waited too long (more than max_pending_cycles behind)
    deadline_misses: int = 0
    fault_entries: int = 0
    safety_stops: int = 0
    errors: int = 0


def os_thread_name(name: str) -> None:
    """Name the OS thread (``top -H``, ``/proc/<pid>/task/*/comm``); Linux only, best effort."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).prctl(15, name.encode()[:15], 0, 0, 0)  # PR_SET_NAME


def pose_record(p: Pose2) -> dict[str, float]:
    return {"x_m": p.x, "y_m": p.y, "theta_rad": p.theta}


ODOM_STALE_S = 1.0  # odometry older than this (or 4 cycle periods) at a cycle is missing


def odom_max_age_s(period_s: float) -> float:
    """How old the newest odometry may be at a cycle before the cycle has none."""
    return max(ODOM_STALE_S, 4.0 * period_s)


class OdomHistory:
    """The odometry received in the last seconds, by arrival (host monotonic) time: a cycle
    is paired with the odometry of the moment it was decoded, not with the newest one — a
    cycle that waited in the backlog (start-up, a slow cycle before it) would otherwise get
    the motion of the cycles after it, and those the motion of none."""

    def __init__(self, maxlen: int = 512) -> None:
        self._mono: deque[float] = deque(maxlen=maxlen)
        self._pose: deque[Pose2] = deque(maxlen=maxlen)

    def add(self, mono: float, pose: Pose2) -> None:
        if self._mono and mono < self._mono[-1]:
            mono = self._mono[-1]  # arrival times never go back
        self._mono.append(mono)
        self._pose.append(pose)

    @property
    def newest_mono(self) -> float | None:
        """When the newest odometry arrived (``None``: none yet)."""
        return self._mono[-1] if self._mono else None

    def at(self, mono: float, max_age_s: float = math.inf) -> Pose2 | None:
        """The odometry at ``mono``: interpolated between the samples around it (heading on
        the shorter arc), the newest one after them all, the oldest one before them all;
        ``None`` when there is none, or when the newest is more than ``max_age_s`` older than
        ``mono`` (odometry that stopped is missing, not a robot standing still)."""
        if not self._mono:
            return None
        k = bisect.bisect_right(self._mono, mono)
        if k == len(self._mono):
            return self._pose[-1] if mono - self._mono[-1] <= max_age_s else None
        if k == 0:
            return self._pose[0]
        m0, m1 = self._mono[k - 1], self._mono[k]  # m0 <= mono < m1
        return self._pose[k - 1].lerp(self._pose[k], (mono - m0) / (m1 - m0))


def wall_time(mono: float) -> float:
    """UTC wall-clock seconds since the epoch of a ``time.monotonic()`` instant (the bus's
    ``t``, ROS time convention; ``t_mono`` keeps the monotonic value)."""
    return time.time() - (time.monotonic() - mono)


class DaemonState:
    """Everything the tasks share. Resources (session, publishers, fault log, processor) are
    ``None`` until :meth:`Daemon._open` has run."""

    def __init__(
        self, cfg: SonardConfig, notifier: Notifier, status_out: IO[str] | None
    ) -> None:
        self.cfg = cfg
        # where the cycles come from: "serial" (the DSP board) or "emulator" (simulated),
        # published in every record (status, pose, lines, confidence, echoes)
        self.source_kind = "emulator" if cfg.serial.use_emulator else "serial"
        self.keys = Keys(cfg.daemon.robot_id)
        self.period = cfg.daemon.cycle_period_s
        self.notifier = notifier
        self.status_out = status_out
        self.counters = Counters()
        self.validator = InputValidator(InputBounds.from_config(cfg.inputs))
        self.subscriptions: dict[str, Subscription] = {}  # input key → its bounded queue
        self.latency_ms = Percentiles()
        self.processing_ms = Percentiles()
        # where the latency goes: arrival → worker start, worker end → loop, publishing
        self.queue_ms = Percentiles()
        self.return_ms = Percentiles()
        self.publish_ms = Percentiles()
        self.chain_cpu_ms = Percentiles()  # CPU time of the chain (processing_ms is wall)
        self.gc = GcPauses()  # every collection's pause (status.stages_ms.gc)
        self.work_started = 0.0  # written by the pipeline thread
        self.work_busy = False  # written by the pipeline thread: a cycle is in flight
        self.stage_deadline = StageDeadline(self.period)  # stage over the period: a warning
        self.ring: RingBuffer[Arrival] = RingBuffer(cfg.acquisition.ring_buffer_cycles)
        self.next = 0  # index (in appended order) of the next cycle to process
        self.wake = asyncio.Event()
        self.cycle_done = asyncio.Event()  # set after each processed cycle
        # set while the pipeline thread has no cycle (the map pass runs then)
        self.pipeline_idle = asyncio.Event()
        self.stop_event = asyncio.Event()
        self.faults_q: asyncio.Queue[FaultEvent] = asyncio.Queue()
        self.link_pending: list[FaultEvent] = []
        self.active: dict[tuple[str, tuple[int, ...]], FaultEvent] = {}
        self.odom: OdomMsg | None = None  # the newest
        self.odom_history = OdomHistory()
        self.own_odom_stamps: deque[float] = deque(maxlen=16)  # the embedded emulator's
        self.laser: tuple[float, LaserScan] | None = None
        self.last_record: dict[str, Any] | None = None
        self.map_snapshot: dict[str, Any] = {"frame": "world", "segments": []}
        self.map_version = 0
        self.rate_marks: deque[float] = deque(maxlen=64)
        self.last_cycle_mono: float | None = None  # when the last cycle was processed
        # (monotonic, count) of every deadline miss / backlog drop: "recent" for the level
        self.miss_marks: deque[float] = deque(maxlen=64)
        self.drop_marks: deque[tuple[float, int]] = deque(maxlen=64)
        self.started_mono = time.monotonic()
        self.fault_db_path = ""
        self.session: zenoh.Session | None = None
        self.pubs: Publishers | None = None
        self.faultlog: FaultLog | None = None
        self.processor: CycleProcessor | None = None
        self.monitor = LinkMonitor.from_config(cfg, start_t=time.monotonic())
        # every call into the pipeline (process, line_map, reset_pose) goes through this
        self.executor = ThreadPoolExecutor(
            max_workers=1,
            thread_name_prefix="sonard-pipeline",
            initializer=os_thread_name,
            initargs=("sonard-pipeline",),
        )
        self.loop: asyncio.AbstractEventLoop | None = None
