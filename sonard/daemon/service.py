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

Each task lives in its own module as functions of the shared
:class:`~sonard.daemon.state.DaemonState`: :mod:`~sonard.daemon.reader`,
:mod:`~sonard.daemon.processing`, :mod:`~sonard.daemon.faultwriter`,
:mod:`~sonard.daemon.maploop`, :mod:`~sonard.daemon.status`, :mod:`~sonard.daemon.inputs`,
:mod:`~sonard.daemon.queryables`. This module owns the life cycle: open the resources, run
the task group, shut down.

The pipeline owns mutable filter state, so every call into it (process, line_map, reset_pose)
goes through one single-thread executor: CPU-heavy work stays off the event loop and is never
run concurrently. The reader never waits for processing: when more than
``daemon.max_pending_cycles`` received cycles wait, the oldest are dropped and counted.
"""

from __future__ import annotations

import asyncio
import contextlib
import faulthandler
import logging
import signal
import sys
from concurrent.futures import ThreadPoolExecutor
from typing import IO, Any

from sonard import earlystop
from sonard.bus.keys import OUT_KEYS, Keys
from sonard.bus.payloads import InputValidator, OdomMsg
from sonard.bus.pubsub import Publishers
from sonard.bus.session import open_session
from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle
from sonard.daemon import (
    deadline,
    faultwriter,
    gcpause,
    inputs,
    maploop,
    processing,
    queryables,
    reader,
    status,
)
from sonard.daemon.notify import Notifier
from sonard.daemon.state import Arrival, Counters, CycleSource, DaemonState, Percentiles
from sonard.faultlog.store import FaultLog, resolve_fault_db
from sonard.maps.mapfile import load_map, map_to_dict
from sonard.maps.model import LineMap
from sonard.pipeline import CycleProcessor

__all__ = ["Arrival", "Counters", "CycleSource", "Daemon", "Percentiles", "run_daemon"]

log = logging.getLogger("sonard.daemon")

LOOP_STALL_S = 4.0  # a stalled event loop: every thread's stack to stderr (``_watch_loop``)


class _Shutdown(Exception):
    """Raised by the supervisor task to end the task group on SIGTERM/SIGINT."""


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
        stop_watchdog: bool = False,
    ) -> None:
        """``stop_watchdog`` (``sonard run``: the process is the daemon's): a stop that takes
        longer than ``daemon.stop_timeout_s`` dumps every thread's stack and exits 1."""
        self.st = DaemonState(cfg, notifier if notifier is not None else Notifier(), status_out)
        self._source = source
        self._install_signals = install_signals
        self._stop_watchdog = stop_watchdog
        self._stopping = False
        self._queryables: list[Any] = []
        self._embedded: Any = None
        self._tasks: list[asyncio.Task[None]] = []
        self.source: CycleSource | None = None
        self.started = asyncio.Event()  # set once every task runs

    # -- the shared state, by its old names -----------------------------------------------

    @property
    def cfg(self) -> SonardConfig:
        return self.st.cfg

    @property
    def keys(self) -> Keys:
        return self.st.keys

    @property
    def notifier(self) -> Notifier:
        return self.st.notifier

    @property
    def counters(self) -> Counters:
        return self.st.counters

    @property
    def validator(self) -> InputValidator:
        return self.st.validator

    @property
    def stop_event(self) -> asyncio.Event:
        return self.st.stop_event

    @property
    def _executor(self) -> ThreadPoolExecutor:
        return self.st.executor

    @property
    def _last_record(self) -> dict[str, Any] | None:
        return self.st.last_record

    @property
    def _odom(self) -> OdomMsg | None:
        return self.st.odom

    def status(self, source: CycleSource | None = None) -> dict[str, Any]:
        return status.status(self.st, source)

    # -- startup ------------------------------------------------------------------------------

    def _open(self) -> None:
        """Everything that can fail on bad configuration, before any task starts."""
        st = self.st
        d = st.cfg.daemon
        prior: LineMap | None = load_map(d.prior_map) if d.prior_map else None
        path, warning = resolve_fault_db(d.fault_db)
        if warning:
            log.warning(warning)
        st.fault_db_path = str(path)
        st.faultlog = FaultLog(path)
        st.processor = CycleProcessor(st.cfg, prior)
        if prior is not None:
            st.map_snapshot = map_to_dict(prior)
        st.session = open_session(st.cfg.zenoh)
        st.pubs = Publishers(st.session, st.keys)
        st.pubs.declare(OUT_KEYS + ("odom",))
        self._queryables = queryables.declare(st)

    def _make_source(self) -> CycleSource:
        from sonard.acquisition.serial_source import SerialSource

        cfg = self.st.cfg
        if cfg.serial.use_emulator:
            from sonard.daemon.embedded import EmbeddedEmulator

            st = self.st
            self._embedded = EmbeddedEmulator(cfg, lambda t, p: inputs.publish_odom(st, t, p))
            serial_cfg = cfg.serial.model_copy(update={"port": self._embedded.port})
            cfg = cfg.model_copy(update={"serial": serial_cfg})
        return SerialSource.from_config(cfg)

    def _warm_up(self) -> None:
        """One throwaway cycle through a stateless processor: the extractors' lazily built
        tables (hundreds of ms on the first call) are ready before the first real cycle."""
        proc = CycleProcessor(self.st.cfg, None, localize=False, build_map=False)
        ring = proc.ring
        tx = [int(v) for v in ring.paths.tx]
        rx = [int(v) for v in ring.paths.rx]
        echoes = [(a, b, [6000.0]) for a, b in zip(tx, rx, strict=True)]
        proc.process(Cycle.from_echo_lists(0, 0.0, echoes, ring.count))

    async def run(self) -> int:
        st = self.st
        st.loop = loop = asyncio.get_running_loop()
        if self._install_signals:  # from the start: a stop during start-up still exits 0
            for sig in (signal.SIGTERM, signal.SIGINT):
                loop.add_signal_handler(sig, st.stop_event.set)
            if earlystop.requested():  # a stop that came before these handlers
                st.stop_event.set()
        try:
            self._open()
        except BaseException:
            self._remove_signals()
            self._close_resources()
            raise
        try:
            await loop.run_in_executor(st.executor, self._warm_up)
        except Exception as e:  # noqa: BLE001 - a warm-up failure is not fatal
            log.warning("pipeline warm-up failed: %s", e)
        # everything alive now lives as long as the daemon: out of the collector's way (a
        # full collection of it is a 100-200 ms stop of every thread, docs/daemon.md)
        frozen = gcpause.freeze_startup()
        st.gc.install()
        source = self._source if self._source is not None else self._make_source()
        self.source = source
        st.source_kind = "emulator" if self._embedded is not None else "serial"
        if self._embedded is not None:
            log.warning(
                "SIMULATED cycles: the built-in DSP board emulator runs instead of a serial "
                "port; every record says source=emulator (set serial.port for the robot)",
                extra={"scenario": st.cfg.sim.scenario},
            )
        log.info(
            "sonard started",
            extra={
                "robot_id": st.cfg.daemon.robot_id,
                "serial": "emulator" if self._embedded else st.cfg.serial.port,
                "listen": ",".join(st.cfg.zenoh.listen),
                "fault_db": st.fault_db_path,
                "gc_frozen": frozen,
                "cycle_period_s": st.cfg.daemon.cycle_period_s,
                # the fault decisions' time base (docs/faults.md): at 40 Hz one cycle in ten
                "fault_evidence_period_s": st.cfg.faults.evidence_period_s,
            },
        )
        code = 0
        if self._stop_watchdog:
            # armed before the tasks start: a loop stuck in a task's first step (a Zenoh
            # declaration, say) is dumped too, before the loop watch's first turn
            faulthandler.dump_traceback_later(LOOP_STALL_S, exit=False)
        try:
            async with asyncio.TaskGroup() as tg:
                if self._stop_watchdog:  # first, so it runs before any other task's first step
                    self._tasks.append(tg.create_task(self._watch_loop(), name="loop-watch"))
                self._tasks += [
                    tg.create_task(self._supervise(), name="supervisor"),
                    tg.create_task(reader.read_cycles(st, source), name="serial-reader"),
                    tg.create_task(reader.check_link(st, source), name="link-monitor"),
                    tg.create_task(processing.process_loop(st), name="processing"),
                    tg.create_task(deadline.pipeline_watch(st), name="pipeline-watch"),
                    tg.create_task(faultwriter.fault_writer(st), name="fault-protocol"),
                    tg.create_task(maploop.map_loop(st), name="map-fusion"),
                    tg.create_task(status.status_loop(st, source), name="status"),
                    tg.create_task(inputs.odom_in(st), name="odom-subscriber"),
                    tg.create_task(inputs.laser_in(st), name="laser-subscriber"),
                ]
                if self._embedded is not None:
                    self._tasks.append(tg.create_task(self._embedded.run(), name="emulator"))
                for t in self._tasks:
                    # a failed task ends the group as a stop does: the stop watchdog is armed
                    # before the group's cancellation reaches the other tasks' teardown
                    t.add_done_callback(self._arm_on_failure)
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
        if self._install_signals and self.st.loop is not None:
            for sig in (signal.SIGTERM, signal.SIGINT):
                self.st.loop.remove_signal_handler(sig)
            # already stopping: a further SIGTERM (systemd's, a second kill) must not turn the
            # clean shutdown into a death by signal
            signal.signal(signal.SIGTERM, signal.SIG_IGN)

    def _close_resources(self) -> None:
        st = self.st
        for q in self._queryables:
            with contextlib.suppress(Exception):
                q.undeclare()
        self._queryables = []
        if st.faultlog is not None:
            st.faultlog.close()
            st.faultlog = None
        if st.pubs is not None:
            st.pubs.close()
        if st.session is not None:
            with contextlib.suppress(Exception):
                st.session.close()  # type: ignore[no-untyped-call]
            st.session = None

    async def _watch_loop(self) -> None:
        """Every second re-arms faulthandler's timer: an event loop that stalls for
        ``LOOP_STALL_S`` gets every thread's stack written to stderr from faulthandler's C
        thread (it fires while the loop or the GIL is stuck), before systemd's watchdog
        (WatchdogSec=5s) restarts the service, so the journal says where it stood."""
        try:
            while not self._stopping:
                faulthandler.dump_traceback_later(LOOP_STALL_S, exit=False)
                await asyncio.sleep(1.0)
        finally:
            if not self._stopping:  # stopping: the stop watchdog's timer stays armed
                faulthandler.cancel_dump_traceback_later()

    async def _supervise(self) -> None:
        await self.st.stop_event.wait()
        self._arm_stop_watchdog()
        raise _Shutdown

    def _arm_on_failure(self, task: asyncio.Task[Any]) -> None:
        if not task.cancelled() and task.exception() is not None:
            self._arm_stop_watchdog()

    def _arm_stop_watchdog(self) -> None:
        """From the stop signal on, not only from ``_shutdown``: a task that does not end
        when the task group cancels it (a library call blocking in its ``finally``) would
        otherwise hang the stop before ``_shutdown`` is reached, silently. faulthandler's
        own C thread: it fires even when a stuck thread holds the GIL (Zenoh's teardown
        waiting on a callback that waits for the GIL), and it also covers the interpreter's
        exit (the pipeline thread is joined there). Armed once: the deadline counts from
        the stop signal."""
        if self._stop_watchdog and not self._stopping:
            faulthandler.dump_traceback_later(self.st.cfg.daemon.stop_timeout_s, exit=True)
        self._stopping = True

    async def _shutdown(self, source: CycleSource) -> None:
        st = self.st
        st.notifier.stopping()
        self._remove_signals()
        # (armed already by the supervisor or a failed task's callback; this covers any other
        # way out of the group: an error in its body, run() itself cancelled)
        self._arm_stop_watchdog()
        stop = getattr(source, "stop", None)
        if stop is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(stop(), 0.5)
        # the cycle in flight is dropped: its thread finishes on its own, nobody waits for it
        st.executor.shutdown(wait=False, cancel_futures=True)
        faultwriter.flush_faults(st)
        self._close_resources()
        status.status_line_end(st)
        st.notifier.close()
        st.gc.remove()
        log.info(
            "sonard stopped",
            extra={
                "processed": st.counters.processed,
                "deadline_misses": st.counters.deadline_misses,
                "dropped": st.counters.dropped_backlog,
                **st.gc.log_fields(),
            },
        )


def run_daemon(cfg: SonardConfig, status_out: IO[str] | None = None) -> int:
    """Run the service to completion on uvloop when available."""
    out = status_out if status_out is not None else sys.stdout
    # `kill -USR1 <pid>`: every thread's stack to stderr (the journal), from the C signal
    # handler, so it answers even when the event loop or the GIL is stuck
    faulthandler.register(signal.SIGUSR1, all_threads=True)

    async def main() -> int:
        return await Daemon(cfg, status_out=out, stop_watchdog=True).run()

    try:
        import uvloop
    except ImportError:
        return asyncio.run(main())
    return int(uvloop.run(main()))
