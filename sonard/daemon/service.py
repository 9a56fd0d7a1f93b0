"""The sonard service: one supervising :class:`asyncio.TaskGroup` of named tasks.

::

    serial reader ──► ring buffer ──► processing (worker thread, deadline = one cycle period:
    (SerialSource,     (bounded;      extraction → EKF → map update → fault assessment)
     link monitor)     oldest              │
          │            dropped)            ├─► publish pose, lines, confidence, echoes
          └─ link events ─────────────────►└─► fault protocol: SQLite (committed) → ``faults``
                                                                  critical → ``safety/stop``
    map (daemon.map_period_s): consolidate in the worker thread, publish ``map`` on change
    status (1 Hz): ``status`` key, sd_notify STATUS, terminal line
    odom / laser subscribers: validated, latest kept; queryables: map, faults, pose/reset

The pipeline owns mutable filter state, so every call into it (process, line_map, reset_pose)
goes through one single-thread executor: CPU-heavy work stays off the event loop and is never
run concurrently. The reader never waits for processing: when more than
``daemon.max_pending_cycles`` received cycles wait, the oldest are dropped and counted.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import signal
import sys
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
from sonard.bus.keys import OUT_KEYS, Keys
from sonard.bus.payloads import InputValidator, OdomMsg, PoseResetMsg
from sonard.bus.pubsub import Publishers, Subscription, declare_json_queryable
from sonard.bus.session import open_session
from sonard.config.model import SonardConfig
from sonard.cycles.jsonl import cycle_to_dict
from sonard.cycles.model import Cycle, LaserScan
from sonard.daemon.notify import Notifier
from sonard.faultlog.store import FaultLog, resolve_fault_db
from sonard.faults.assessor import FaultAssessor
from sonard.faults.events import FaultEvent
from sonard.geometry.pose import Pose2
from sonard.maps.mapfile import load_map, map_to_dict
from sonard.maps.model import LineMap
from sonard.pipeline import CycleProcessor

log = logging.getLogger("sonard.daemon")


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


class _Shutdown(Exception):
    """Raised by the supervisor task to end the task group on SIGTERM/SIGINT."""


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


def _os_thread_name(name: str) -> None:
    """Name the OS thread (``top -H``, ``/proc/<pid>/task/*/comm``); Linux only, best effort."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).prctl(15, name.encode()[:15], 0, 0, 0)  # PR_SET_NAME


def _stamp(ev: FaultEvent) -> FaultEvent:
    """Wall-clock time for the protocol; producers use the monotonic clock for their logic."""
    return dataclasses.replace(ev, t=time.time(), evidence={**ev.evidence, "t_mono": ev.t})


def _pose_record(p: Pose2) -> dict[str, float]:
    return {"x_m": p.x, "y_m": p.y, "theta_rad": p.theta}


class Daemon:
    """The service. ``await Daemon(cfg).run()`` returns the exit status (0 after a stop)."""

    def __init__(
        self,
        cfg: SonardConfig,
        *,
        source: CycleSource | None = None,
        status_out: IO[str] | None = None,
        install_signals: bool = True,
        notifier: Notifier | None = None,
    ) -> None:
        self.cfg = cfg
        self.keys = Keys(cfg.daemon.robot_id)
        self.period = cfg.daemon.cycle_period_s
        self._source = source
        self._status_out = status_out
        self._install_signals = install_signals
        self.notifier = notifier if notifier is not None else Notifier()
        self.counters = Counters()
        self.validator = InputValidator()
        self.latency_ms = Percentiles()
        self.processing_ms = Percentiles()
        # where the latency goes: arrival → worker start, worker end → loop, publishing
        self.queue_ms = Percentiles()
        self.return_ms = Percentiles()
        self.publish_ms = Percentiles()
        self._work_started = 0.0
        self.ring: RingBuffer[Arrival] = RingBuffer(cfg.acquisition.ring_buffer_cycles)
        self._next = 0  # index (in appended order) of the next cycle to process
        self._wake = asyncio.Event()
        self._cycle_done = asyncio.Event()  # set after each processed cycle (map scheduling)
        self.stop_event = asyncio.Event()
        self._faults_q: asyncio.Queue[FaultEvent] = asyncio.Queue()
        self._link_pending: list[FaultEvent] = []
        self.active: dict[tuple[str, tuple[int, ...]], FaultEvent] = {}
        self._odom: OdomMsg | None = None
        self._laser: tuple[float, LaserScan] | None = None
        self._last_record: dict[str, Any] | None = None
        self._map_snapshot: dict[str, Any] = {"frame": "world", "segments": []}
        self._map_version = 0
        self._rate_marks: deque[float] = deque(maxlen=64)
        self._started = time.monotonic()
        self.fault_db_path = ""
        # set in run()
        self.session: zenoh.Session | None = None
        self.pubs: Publishers | None = None
        self.faultlog: FaultLog | None = None
        self.processor: CycleProcessor | None = None
        self.assessor = FaultAssessor(cfg)
        self.monitor = LinkMonitor.from_config(cfg, start_t=time.monotonic())
        self._executor = ThreadPoolExecutor(
            max_workers=1,
            thread_name_prefix="sonard-pipeline",
            initializer=_os_thread_name,
            initargs=("sonard-pipeline",),
        )
        self._loop: asyncio.AbstractEventLoop | None = None
        self._queryables: list[Any] = []
        self._embedded: Any = None
        self.source: CycleSource | None = None
        self.started = asyncio.Event()  # set once every task runs

    # -- startup ------------------------------------------------------------------------------

    def _open(self) -> None:
        """Everything that can fail on bad configuration, before any task starts."""
        d = self.cfg.daemon
        prior: LineMap | None = load_map(d.prior_map) if d.prior_map else None
        path, warning = resolve_fault_db(d.fault_db)
        if warning:
            log.warning(warning)
        self.fault_db_path = str(path)
        self.faultlog = FaultLog(path)
        self.processor = CycleProcessor(self.cfg, prior)
        if prior is not None:
            self._map_snapshot = map_to_dict(prior)
        self.session = open_session(self.cfg.zenoh)
        self.pubs = Publishers(self.session, self.keys)
        self.pubs.declare(OUT_KEYS + ("odom",))
        self._queryables = [
            declare_json_queryable(self.session, self.keys.map, self._q_map),
            declare_json_queryable(self.session, self.keys.faults, self._q_faults),
            declare_json_queryable(self.session, self.keys.pose_reset, self._q_pose_reset),
        ]

    def _make_source(self) -> CycleSource:
        from sonard.acquisition.serial_source import SerialSource

        cfg = self.cfg
        if cfg.serial.use_emulator:
            from sonard.daemon.embedded import EmbeddedEmulator

            self._embedded = EmbeddedEmulator(cfg, self._publish_odom)
            serial_cfg = cfg.serial.model_copy(update={"port": self._embedded.port})
            cfg = cfg.model_copy(update={"serial": serial_cfg})
        return SerialSource.from_config(cfg)

    def _warm_up(self) -> None:
        """One throwaway cycle through a stateless processor: the extractors' lazily built
        tables (hundreds of ms on the first call) are ready before the first real cycle."""
        proc = CycleProcessor(self.cfg, None, localize=False, build_map=False)
        ring = proc.ring
        tx = [int(v) for v in ring.paths.tx]
        rx = [int(v) for v in ring.paths.rx]
        echoes = [(a, b, [6000.0]) for a, b in zip(tx, rx, strict=True)]
        proc.process(Cycle.from_echo_lists(0, 0.0, echoes, ring.count))

    async def run(self) -> int:
        self._loop = asyncio.get_running_loop()
        if self._install_signals:  # from the start: a stop during start-up still exits 0
            for sig in (signal.SIGTERM, signal.SIGINT):
                self._loop.add_signal_handler(sig, self.stop_event.set)
        try:
            self._open()
        except BaseException:
            self._remove_signals()
            self._close_resources()
            raise
        try:
            await self._loop.run_in_executor(self._executor, self._warm_up)
        except Exception as e:  # noqa: BLE001 - a warm-up failure is not fatal
            log.warning("pipeline warm-up failed: %s", e)
        source = self._source if self._source is not None else self._make_source()
        self.source = source
        log.info(
            "sonard started",
            extra={
                "robot_id": self.cfg.daemon.robot_id,
                "serial": "emulator" if self._embedded else self.cfg.serial.port,
                "listen": ",".join(self.cfg.zenoh.listen),
                "fault_db": self.fault_db_path,
            },
        )
        code = 0
        try:
            async with asyncio.TaskGroup() as tg:
                self._tasks = [
                    tg.create_task(self._supervise(), name="supervisor"),
                    tg.create_task(self._reader(source), name="serial-reader"),
                    tg.create_task(self._link_checks(source), name="link-monitor"),
                    tg.create_task(self._process_loop(), name="processing"),
                    tg.create_task(self._fault_writer(), name="fault-protocol"),
                    tg.create_task(self._map_loop(), name="map-fusion"),
                    tg.create_task(self._status_loop(source), name="status"),
                    tg.create_task(self._odom_in(), name="odom-subscriber"),
                    tg.create_task(self._laser_in(), name="laser-subscriber"),
                ]
                if self._embedded is not None:
                    self._tasks.append(tg.create_task(self._embedded.run(), name="emulator"))
                self.started.set()
        except* _Shutdown:
            log.info("stopping on signal")
        except* Exception as eg:
            for exc in eg.exceptions:
                log.error("task failed: %r", exc, exc_info=exc)
            code = 1
        finally:
            await self._shutdown(source)
        return code

    def _remove_signals(self) -> None:
        if self._install_signals and self._loop is not None:
            for sig in (signal.SIGTERM, signal.SIGINT):
                self._loop.remove_signal_handler(sig)

    def _close_resources(self) -> None:
        for q in self._queryables:
            with contextlib.suppress(Exception):
                q.undeclare()
        self._queryables = []
        if self.faultlog is not None:
            self.faultlog.close()
            self.faultlog = None
        if self.pubs is not None:
            self.pubs.close()
        if self.session is not None:
            with contextlib.suppress(Exception):
                self.session.close()  # type: ignore[no-untyped-call]
            self.session = None

    async def _supervise(self) -> None:
        await self.stop_event.wait()
        raise _Shutdown

    async def _shutdown(self, source: CycleSource) -> None:
        self.notifier.stopping()
        self._remove_signals()
        stop = getattr(source, "stop", None)
        if stop is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(stop(), 0.5)
        # the cycle in flight is dropped: its thread finishes on its own, nobody waits for it
        self._executor.shutdown(wait=False, cancel_futures=True)
        # flush the fault protocol: everything queued is committed and published
        while not self._faults_q.empty():
            self._record_fault(self._faults_q.get_nowait())
        self._close_resources()
        self._status_line_end()
        self.notifier.close()
        log.info("sonard stopped", extra={"processed": self.counters.processed})

    # -- acquisition --------------------------------------------------------------------------

    async def _reader(self, source: CycleSource) -> None:
        async for cycle in source:
            now = time.monotonic()
            self.counters.received += 1
            self.ring.append(Arrival(cycle, now))
            self._link_events(self.monitor.on_cycle(cycle, now))
            self._wake.set()

    async def _link_checks(self, source: CycleSource) -> None:
        every = self.cfg.daemon.link_check_period_s
        while True:
            await asyncio.sleep(every)
            self._link_events(self.monitor.tick(time.monotonic(), source.counters))

    def _link_events(self, events: list[FaultEvent]) -> None:
        """Link events go to the fault protocol at once and to the assessor with a cycle."""
        for ev in events:
            self._faults_q.put_nowait(ev)
        self._link_pending += events

    def _take(self) -> Arrival | None:
        """The next cycle to process; overwritten and too-old cycles are dropped, counted."""
        appended = self.ring.appended
        oldest = appended - len(self.ring)
        if self._next < oldest:
            self.counters.dropped_backlog += oldest - self._next
            self._next = oldest
        waiting = appended - self._next
        if waiting <= 0:
            return None
        limit = self.cfg.daemon.max_pending_cycles
        if waiting > limit:
            self.counters.dropped_backlog += waiting - limit
            self._next = appended - limit
        item = self.ring[self._next - oldest]
        self._next += 1
        return item

    # -- processing ---------------------------------------------------------------------------

    def _work(
        self, cycle: Cycle, odom: Pose2 | None, link_events: list[FaultEvent]
    ) -> tuple[dict[str, Any], list[FaultEvent]]:
        """In the pipeline thread: extraction → EKF → map update → fault assessment, then
        the pose is published."""
        assert self.processor is not None
        self._work_started = time.monotonic()
        result = self.processor.process(cycle, odom)
        t0 = time.perf_counter()
        pose_lost = None if result.estimate is None else bool(result.estimate.lost)
        confidence, events = self.assessor.assess(cycle, link_events, pose_lost=pose_lost)
        ms = 1e3 * (time.perf_counter() - t0)
        result.confidence = confidence
        result.timing_ms["faults"] = ms
        result.timing_ms["total"] = result.timing_ms.get("total", 0.0) + ms
        record = result.record()
        # the pose goes out from here, without waiting for the hop back to the event loop
        # (Zenoh publishers are thread-safe; the other records follow from the loop)
        assert self.pubs is not None
        self.pubs.put("pose", {"seq": record["seq"], "t": record["t"], "pose": record["pose"]})
        return record, events

    async def _process_loop(self) -> None:
        loop = asyncio.get_running_loop()
        # idle wake-ups only as often as the watchdog needs them (none without a watchdog)
        idle = (
            None
            if self.notifier.watchdog_s is None
            else max(self.period, self.notifier.watchdog_s / 4)
        )
        while True:
            try:
                await asyncio.wait_for(self._wake.wait(), idle)
            except TimeoutError:
                # idle (no cycle: link down, board slow) but not hung: keep the watchdog fed
                self.notifier.watchdog()
                continue
            self._wake.clear()
            while (arr := self._take()) is not None:
                cycle = arr.cycle
                if cycle.laser is None and self._laser is not None:
                    t_l, scan = self._laser
                    if time.monotonic() - t_l <= self.period:
                        cycle = dataclasses.replace(cycle, laser=scan)
                odom = self._odom.pose if self._odom is not None else None
                link, self._link_pending = self._link_pending, []
                record, events = await loop.run_in_executor(
                    self._executor, self._work, cycle, odom, link
                )
                back = time.monotonic()
                self._publish_cycle(cycle, record)
                done = time.monotonic()
                self.queue_ms.add(1e3 * (self._work_started - arr.mono))
                self.return_ms.add(1e3 * (back - self._work_started) - record["timing_ms"]["total"])
                self.publish_ms.add(1e3 * (done - back))
                lat = done - arr.mono
                self.latency_ms.add(1e3 * lat)
                self.processing_ms.add(float(record.get("timing_ms", {}).get("total", 0.0)))
                if lat > self.period:
                    self.counters.deadline_misses += 1
                self.counters.processed += 1
                self._cycle_done.set()
                self._rate_marks.append(done)
                linked = {id(e) for e in link}
                for ev in events:
                    if id(ev) not in linked:  # link events are already in the protocol
                        self._faults_q.put_nowait(ev)
                if not self.notifier.ready_sent:
                    self.notifier.ready("first cycle processed")
                    log.info("first cycle processed", extra={"seq": cycle.seq})
                self.notifier.watchdog()  # from the processing path: a hung pipeline stops it

    def _publish_cycle(self, cycle: Cycle, record: dict[str, Any]) -> None:
        assert self.pubs is not None
        head = {"seq": record["seq"], "t": record["t"]}
        self.pubs.put("lines", {**head, "lines": record["lines"]})
        self.pubs.put(
            "confidence",
            {**head, "confidence": record["confidence"], "timing_ms": record["timing_ms"]},
        )
        if self.cfg.daemon.publish_echoes:
            self.pubs.put("echoes", cycle_to_dict(cycle))
        self._last_record = record

    # -- fault protocol -----------------------------------------------------------------------

    def _record_fault(self, ev: FaultEvent) -> None:
        """Commit (acknowledged = durable), then publish; critical → also ``safety/stop``."""
        assert self.faultlog is not None
        assert self.pubs is not None
        ev = _stamp(ev)
        try:
            entry_id = self.faultlog.append(ev)
        except Exception as e:  # noqa: BLE001 - the protocol must not stop the service
            self.counters.errors += 1
            log.error("fault protocol write failed: %s", e)
            entry_id = -1
        self._publish_fault(entry_id, ev)

    def _publish_fault(self, entry_id: int, ev: FaultEvent) -> None:
        assert self.pubs is not None
        self.counters.fault_entries += 1
        key = (ev.kind, tuple(ev.sensors))
        if ev.severity == "cleared":
            self.active.pop(key, None)
        else:
            self.active[key] = ev
        rec = ev.as_record()
        rec["id"] = entry_id
        self.pubs.put("faults", rec)
        lvl = logging.WARNING if ev.severity != "cleared" else logging.INFO
        log.log(
            lvl,
            f"fault {ev.severity}: {ev.kind}: {ev.message}",
            extra={"fault_id": entry_id, "sensors": ",".join(map(str, ev.sensors))},
        )
        if ev.severity == "critical":
            self.counters.safety_stops += 1
            self.pubs.put(
                "safety/stop",
                {
                    "t": ev.t,
                    "reason": f"{ev.kind}: {ev.message}",
                    "kind": ev.kind,
                    "sensors": list(ev.sensors),
                    "fault_id": entry_id,
                },
            )

    async def _fault_writer(self) -> None:
        assert self.faultlog is not None
        while True:
            ev = await self._faults_q.get()
            ev = _stamp(ev)
            try:
                entry_id = await asyncio.to_thread(self.faultlog.append, ev)
            except Exception as e:  # noqa: BLE001
                self.counters.errors += 1
                log.error("fault protocol write failed: %s", e)
                entry_id = -1
            self._publish_fault(entry_id, ev)

    # -- map, status --------------------------------------------------------------------------

    def _map_now(self) -> dict[str, Any] | None:
        assert self.processor is not None
        m = self.processor.line_map()
        return None if m is None else map_to_dict(m)

    async def _map_loop(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(self.cfg.daemon.map_period_s)
            if self.counters.processed == 0 or self.processor is None or not self.processor.slam:
                continue
            # right after a cycle: the map pass then runs in the gap before the next cycle
            # instead of delaying one that arrives meanwhile
            self._cycle_done.clear()
            await self._cycle_done.wait()
            snap = await loop.run_in_executor(self._executor, self._map_now)
            if snap is not None and snap != self._map_snapshot:
                self._map_snapshot = snap
                self._map_version += 1
                assert self.pubs is not None
                self.pubs.put("map", snap)

    def status(self, source: CycleSource | None = None) -> dict[str, Any]:
        now = time.monotonic()
        marks = [m for m in self._rate_marks if now - m <= 5.0]
        rate = (
            (len(marks) - 1) / (marks[-1] - marks[0])
            if len(marks) > 1 and marks[-1] > marks[0]
            else 0.0
        )
        rec = self._last_record or {}
        link: dict[str, Any] = {"up": self.monitor.link_up}
        st = self.monitor.stats
        link.update(
            frames=st.frames,
            late=st.late,
            lost_cycles=st.lost_cycles,
            duplicates=st.duplicates,
            out_of_order=st.out_of_order,
            links_lost=st.links_lost,
        )
        if source is not None:
            with contextlib.suppress(Exception):
                link["decoder"] = source.counters.as_dict()
            with contextlib.suppress(Exception):
                s = source.state
                link["state"] = s.as_dict() if hasattr(s, "as_dict") else str(s)
        return {
            "t": time.time(),
            "uptime_s": round(now - self._started, 3),
            "seq": rec.get("seq"),
            "rate_hz": round(rate, 3),
            "cycles": {
                "received": self.counters.received,
                "processed": self.counters.processed,
                "dropped": self.counters.dropped_backlog,
                "deadline_misses": self.counters.deadline_misses,
            },
            "latency_ms": self.latency_ms.summary(),
            "processing_ms": self.processing_ms.summary(),
            "stages_ms": {
                "queue": self.queue_ms.summary(),
                "return": self.return_ms.summary(),
                "publish": self.publish_ms.summary(),
            },
            "link": link,
            "faulty": self.assessor.declared,
            "active_faults": [
                {"severity": e.severity, "kind": e.kind, "sensors": list(e.sensors)}
                for e in self.active.values()
            ],
            "fault_entries": self.counters.fault_entries,
            "lines": len(rec.get("lines") or []),
            "pose": rec.get("pose"),
            "map_segments": len(self._map_snapshot.get("segments", [])),
            "localization": self._localization_status(),
            "bad_input": dict(self.validator.rejected),
        }

    def _localization_status(self) -> dict[str, Any] | None:
        """The filter's mode and its odometry calibration (a drifting wheel shows here)."""
        proc = self.processor
        if proc is None or proc.localizer is None:
            return None
        mode = f"{proc.cfg.localization.slam}_slam" if proc.slam else "prior_map"
        cal = proc.localizer.calibration  # a tuple read at once; the worker replaces the state
        odom = None if len(cal) != 3 else {
            "trans_scale": cal[0], "rot_scale": cal[1], "heading_drift_rad_per_m": cal[2]}
        return {"mode": mode, "odom_calibration": odom}

    def status_line(self, s: dict[str, Any]) -> str:
        pose = s.get("pose")
        ptxt = (
            f"({pose['x_m']:+.2f}, {pose['y_m']:+.2f}, {np.degrees(pose['theta_rad']):+.0f}°)"
            + (" LOST" if pose.get("lost") else "")
            if pose
            else "(none)"
        )
        lat = s["latency_ms"]
        ltxt = f"{lat['p50']:.1f}/{lat['p99']:.1f} ms" if lat["p50"] is not None else "-"
        link = "up" if s["link"]["up"] else "DOWN"
        return (
            f"sonard {s['rate_hz']:4.1f} Hz  seq {s['seq']}  link {link}  lines {s['lines']:2d}"
            f"  pose {ptxt}  map {s['map_segments']}  faults {len(s['active_faults'])}"
            f"  latency p50/p99 {ltxt}  dropped {s['cycles']['dropped']}"
            f"  late {s['cycles']['deadline_misses']}"
        )

    def _status_line_end(self) -> None:
        out = self._status_out
        if out is not None and out.isatty():
            with contextlib.suppress(Exception):
                out.write("\n")
                out.flush()

    async def _status_loop(self, source: CycleSource) -> None:
        every = self.cfg.daemon.status_period_s
        log_every = self.cfg.daemon.status_log_period_s
        last_log = time.monotonic()
        tty = self._status_out is not None and self._status_out.isatty()
        while True:
            await asyncio.sleep(every)
            s = self.status(source)
            assert self.pubs is not None
            self.pubs.put("status", s)
            line = self.status_line(s)
            self.notifier.status(line)
            if tty and self._status_out is not None:
                self._status_out.write("\r\x1b[K" + line)
                self._status_out.flush()
            elif log_every > 0 and time.monotonic() - last_log >= log_every:
                last_log = time.monotonic()
                log.info(line)

    # -- inputs -------------------------------------------------------------------------------

    def _publish_odom(self, t: float, pose: Pose2) -> None:
        """Embedded emulator: its odometry goes out on ``odom`` like a wheelchair's would."""
        if self.pubs is not None:
            self.pubs.put("odom", {"t": t, **_pose_record(pose)})

    async def _odom_in(self) -> None:
        assert self.session is not None
        async with Subscription(self.session, self.keys.odom, maxsize=64) as sub:
            async for r in sub:
                m = self.validator.odom(r.payload)
                if m is not None:
                    self._odom = m

    async def _laser_in(self) -> None:
        assert self.session is not None
        async with Subscription(self.session, self.keys.laser, maxsize=8) as sub:
            async for r in sub:
                m = self.validator.laser(r.payload)
                if m is not None:
                    self._laser = (r.mono, m.scan)

    # -- queryables (called on Zenoh threads: read snapshots, hand work to the loop) ----------

    def _q_map(self, params: dict[str, str], body: bytes | None) -> Any:
        return self._map_snapshot

    def _q_faults(self, params: dict[str, str], body: bytes | None) -> Any:
        assert self.faultlog is not None
        entries = self.faultlog.history(
            limit=int(params.get("limit", "100")),
            after_id=int(params.get("after_id", "0")),
            since_t=float(params["since_t"]) if "since_t" in params else None,
            severity=params.get("severity") or None,
            kind=params.get("kind") or None,
        )
        return [e.as_record() for e in entries]

    def _q_pose_reset(self, params: dict[str, str], body: bytes | None) -> Any:
        """``get sonard/<id>/pose/reset`` with a JSON body {"x_m", "y_m", "theta_rad"} or the
        same as selector parameters: restart the filter at that world pose."""
        if body:
            m = PoseResetMsg.model_validate_json(body)
        else:
            m = PoseResetMsg.model_validate(params)
        pose = Pose2(m.x_m, m.y_m, m.theta_rad)
        loop = self._loop
        assert loop is not None
        assert self.processor is not None
        proc = self.processor
        loop.call_soon_threadsafe(
            lambda: loop.run_in_executor(self._executor, proc.reset_pose, pose)
        )
        log.info("pose reset requested", extra=_pose_record(pose))
        return {"ok": True, "pose": _pose_record(pose)}


def run_daemon(cfg: SonardConfig, status_out: IO[str] | None = None) -> int:
    """Run the service to completion on uvloop when available."""
    out = status_out if status_out is not None else sys.stdout

    async def main() -> int:
        return await Daemon(cfg, status_out=out).run()

    try:
        import uvloop
    except ImportError:
        return asyncio.run(main())
    return int(uvloop.run(main()))
