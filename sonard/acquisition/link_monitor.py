"""Link monitor (dissertation 7.5, hardware and serial-link fault diagnosis): are frames
complete, correct and accurately timed, and does the board report its sensors, supply and
timing as healthy? Pure: the caller passes the time; results are :class:`FaultEvent` s.

Software level (per frame and from the decoder counters):

* ``link_lost`` (critical) when no frame arrived for ``link_lost_s``; ``cleared`` on the next;
* ``crc_storm`` (warning): corrupt frames (CRC, version, bad counts or indices, too long) at
  ``error_storm_per_s`` or more over ``storm_window_s``; ``truncation_storm`` likewise for
  truncated frames; both clear below half that rate;
* counters only: late frames (arrival interval > ``late_factor`` × cycle period), sequence gaps
  (lost cycles), duplicates and out-of-order frames.

Board level (from each frame, debounced over ``debounce_cycles`` consecutive cycles):

* ``sensor_not_ok`` (warning, one per sensor): sensor_ok bit clear (not connected or not firing);
* ``blind_sector`` (critical): more than ``blind_sector_max`` adjacent not-ok sensors;
* ``supply_voltage`` (critical, raised on the first frame without the supply-ok flag);
* ``dsp_overrun`` (warning).

Each condition emits one entry when it starts and a ``cleared`` entry (same kind and sensors)
when it ends.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from sonard.acquisition.frame import DecoderCounters
from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle
from sonard.faults.events import FaultEvent, Severity

SEQ_MOD = 65536


@dataclass(slots=True)
class LinkStats:
    """Counters of the serial link as seen by the monitor."""

    frames: int = 0
    late: int = 0
    lost_cycles: int = 0  # sequence numbers skipped
    duplicates: int = 0
    out_of_order: int = 0
    links_lost: int = 0
    last_seq: int | None = None
    last_frame_t: float | None = None
    max_interval_s: float = 0.0
    corrupt_per_s: float = 0.0  # corrupt frames/s over the storm window (at the last tick)
    truncated_per_s: float = 0.0


class LinkMonitor:
    """Stateful link-health assessment; feed ``on_cycle`` per frame and ``tick`` periodically.

    ``on_cycle(cycle, t)`` takes the host arrival time ``t`` (s, monotonic);
    ``tick(t, counters)`` checks link loss and error storms against the decoder counters
    (cumulative, as :class:`DecoderCounters`; a counter going down is taken as a reset).
    Both return the fault events that started or ended.
    """

    def __init__(
        self,
        sensor_count: int,
        cycle_period_s: float,
        *,
        link_lost_s: float = 1.0,
        late_factor: float = 1.5,
        error_storm_per_s: float = 2.0,
        storm_window_s: float = 5.0,
        debounce_cycles: int = 2,
        blind_sector_max: int = 2,
        closed: bool = True,
        start_t: float = 0.0,
    ) -> None:
        self.sensor_count = sensor_count
        self.period = cycle_period_s
        self.link_lost_s = link_lost_s
        self.late_factor = late_factor
        self.storm_rate = error_storm_per_s
        self.storm_window = storm_window_s
        self.debounce = debounce_cycles
        self.blind_max = blind_sector_max
        self.closed = closed
        self.stats = LinkStats()
        self._start_t = start_t
        self._lost = False
        self._bad_run = np.zeros(sensor_count, dtype=np.int64)  # consecutive not-ok cycles
        self._good_run = np.zeros(sensor_count, dtype=np.int64)
        self._not_ok = np.zeros(sensor_count, dtype=np.bool_)  # debounced, reported
        self._blind: set[tuple[int, ...]] = set()
        self._flag_run = {"supply_voltage": [0, 0], "dsp_overrun": [0, 0]}  # bad, good runs
        self._flag_on = {"supply_voltage": False, "dsp_overrun": False}
        self._samples: deque[tuple[float, int, int]] = deque()  # t, corrupt, truncated
        self._base = (0, 0)
        self._last_raw = (0, 0)
        self._storm = {"crc_storm": False, "truncation_storm": False}

    @classmethod
    def from_config(cls, cfg: SonardConfig, start_t: float = 0.0) -> LinkMonitor:
        """Build from the configuration (``[acquisition]``, ``[faults]``, ``[sensors]``)."""
        a = cfg.acquisition
        return cls(
            cfg.sensors.sensor_count,
            cfg.daemon.cycle_period_s,
            link_lost_s=a.link_lost_s,
            late_factor=a.late_factor,
            error_storm_per_s=a.error_storm_per_s,
            storm_window_s=a.storm_window_s,
            debounce_cycles=a.debounce_cycles,
            blind_sector_max=cfg.faults.blind_sector_max,
            closed=cfg.sensors.closed,
            start_t=start_t,
        )

    @property
    def link_up(self) -> bool:
        return not self._lost

    @property
    def active(self) -> list[tuple[str, tuple[int, ...]]]:
        """Conditions in force now: (kind, sensors)."""
        out: list[tuple[str, tuple[int, ...]]] = []
        if self._lost:
            out.append(("link_lost", ()))
        out += [(k, ()) for k, on in self._storm.items() if on]
        out += [(k, ()) for k, on in self._flag_on.items() if on]
        out += [("sensor_not_ok", (int(i),)) for i in np.flatnonzero(self._not_ok)]
        out += [("blind_sector", s) for s in sorted(self._blind)]
        return out

    # -- per frame --------------------------------------------------------------------------

    def on_cycle(self, cycle: Cycle, t: float) -> list[FaultEvent]:
        """Account one decoded frame that arrived at host time ``t``."""
        ev: list[FaultEvent] = []
        st = self.stats
        if self._lost:
            self._lost = False
            gap = t - (st.last_frame_t if st.last_frame_t is not None else self._start_t)
            ev.append(_ev(t, "cleared", "link_lost", "frames arrive again", (), {"gap_s": gap}))
        if st.last_frame_t is not None:
            dt = t - st.last_frame_t
            st.max_interval_s = max(st.max_interval_s, dt)
            if dt > self.late_factor * self.period:
                st.late += 1
        st.last_frame_t = t
        st.frames += 1
        seq = cycle.seq % SEQ_MOD
        if st.last_seq is not None:
            d = (seq - st.last_seq) % SEQ_MOD
            if d == 0:
                st.duplicates += 1
            elif d >= SEQ_MOD // 2:
                st.out_of_order += 1
            else:
                st.lost_cycles += d - 1
                st.last_seq = seq
        else:
            st.last_seq = seq
        ev += self._board(cycle, t)
        return ev

    def _board(self, cycle: Cycle, t: float) -> list[FaultEvent]:
        ev: list[FaultEvent] = []
        ok = np.asarray(cycle.sensor_ok, dtype=np.bool_)
        if ok.shape[0] != self.sensor_count:  # a board reporting another ring: pad / cut
            fixed = np.ones(self.sensor_count, dtype=np.bool_)
            m = min(self.sensor_count, ok.shape[0])
            fixed[:m] = ok[:m]
            ok = fixed
        self._bad_run = np.where(ok, 0, self._bad_run + 1)
        self._good_run = np.where(ok, self._good_run + 1, 0)
        raise_ = ~self._not_ok & (self._bad_run >= self.debounce)
        clear = self._not_ok & (self._good_run >= self.debounce)
        for i in np.flatnonzero(raise_):
            ev.append(
                _ev(
                    t,
                    "warning",
                    "sensor_not_ok",
                    f"sensor {i} not connected or not firing",
                    (int(i),),
                    {"cycles": float(self._bad_run[i])},
                )
            )
        for i in np.flatnonzero(clear):
            ev.append(_ev(t, "cleared", "sensor_not_ok", f"sensor {i} fires again", (int(i),), {}))
        self._not_ok = (self._not_ok | raise_) & ~clear
        blind = set(self._runs(self._not_ok))
        for s in sorted(blind - self._blind):
            ev.append(
                _ev(
                    t,
                    "critical",
                    "blind_sector",
                    f"{len(s)} adjacent sensors not ok ({s[0]}..{s[-1]}), more than "
                    f"{self.blind_max}",
                    s,
                    {"width": float(len(s))},
                )
            )
        for s in sorted(self._blind - blind):
            ev.append(_ev(t, "cleared", "blind_sector", "blind sector ended", s, {}))
        self._blind = blind
        for kind, bad, sev, msg in (
            ("supply_voltage", not cycle.supply_ok, "critical", "sensor supply voltage missing"),
            ("dsp_overrun", cycle.dsp_overrun, "warning", "DSP cycle overrun"),
        ):
            run = self._flag_run[kind]
            run[0], run[1] = (run[0] + 1, 0) if bad else (0, run[1] + 1)
            need = 1 if kind == "supply_voltage" else self.debounce
            if not self._flag_on[kind] and run[0] >= need:
                self._flag_on[kind] = True
                ev.append(_ev(t, sev, kind, msg, (), {"cycles": float(run[0])}))  # type: ignore[arg-type]
            elif self._flag_on[kind] and run[1] >= self.debounce:
                self._flag_on[kind] = False
                ev.append(_ev(t, "cleared", kind, f"{msg}: ended", (), {}))
        return ev

    def _runs(self, bad: np.ndarray) -> list[tuple[int, ...]]:
        """Runs of adjacent not-ok sensors wider than ``blind_sector_max`` (ring order)."""
        n = self.sensor_count
        if not bad.any():
            return []
        if bad.all():
            return [tuple(range(n))] if n > self.blind_max else []
        idx = np.flatnonzero(bad)
        runs: list[list[int]] = []
        for i in idx.tolist():
            if runs and runs[-1][-1] == i - 1:
                runs[-1].append(i)
            else:
                runs.append([i])
        if self.closed and len(runs) > 1 and runs[0][0] == 0 and runs[-1][-1] == n - 1:
            runs[0] = runs.pop() + runs[0]
        return [tuple(r) for r in runs if len(r) > self.blind_max]

    # -- periodic ---------------------------------------------------------------------------

    def tick(self, t: float, counters: DecoderCounters | None = None) -> list[FaultEvent]:
        """Check link loss and error storms at time ``t``."""
        ev: list[FaultEvent] = []
        st = self.stats
        last = st.last_frame_t if st.last_frame_t is not None else self._start_t
        if not self._lost and t - last > self.link_lost_s:
            self._lost = True
            st.links_lost += 1
            ev.append(
                _ev(
                    t,
                    "critical",
                    "link_lost",
                    f"no frame for {t - last:.2f} s",
                    (),
                    {"since_frame_s": t - last, "link_lost_s": self.link_lost_s},
                )
            )
        if counters is not None:
            ev += self._storms(t, counters)
        return ev

    def _storms(self, t: float, c: DecoderCounters) -> list[FaultEvent]:
        raw = (c.rejected - c.truncated, c.truncated)
        if raw[0] < self._last_raw[0] or raw[1] < self._last_raw[1]:  # decoder replaced
            self._base = (
                self._base[0] + self._last_raw[0],
                self._base[1] + self._last_raw[1],
            )
        self._last_raw = raw
        tot = (self._base[0] + raw[0], self._base[1] + raw[1])
        self._samples.append((t, tot[0], tot[1]))
        while len(self._samples) > 1 and self._samples[1][0] <= t - self.storm_window:
            self._samples.popleft()
        _, c0, r0 = self._samples[0]
        ev: list[FaultEvent] = []
        self.stats.corrupt_per_s = (tot[0] - c0) / self.storm_window
        self.stats.truncated_per_s = (tot[1] - r0) / self.storm_window
        for kind, delta, what in (
            ("crc_storm", tot[0] - c0, "corrupt frames"),
            ("truncation_storm", tot[1] - r0, "truncated frames"),
        ):
            rate = delta / self.storm_window
            on = self._storm[kind]
            if not on and rate >= self.storm_rate:
                self._storm[kind] = True
                ev.append(
                    _ev(
                        t,
                        "warning",
                        kind,
                        f"{what}: {rate:.1f}/s",
                        (),
                        {
                            "rate_per_s": rate,
                            "count": float(delta),
                            "crc": float(c.crc),
                            "truncated": float(c.truncated),
                            "rejected": float(c.rejected),
                        },
                    )
                )
            elif on and rate < self.storm_rate / 2:
                self._storm[kind] = False
                ev.append(
                    _ev(t, "cleared", kind, f"{what}: {rate:.1f}/s", (), {"rate_per_s": rate})
                )
        return ev


def _ev(
    t: float,
    severity: Severity,
    kind: str,
    message: str,
    sensors: tuple[int, ...],
    evidence: dict[str, float],
) -> FaultEvent:
    return FaultEvent(
        t=t, severity=severity, kind=kind, message=message, sensors=sensors, evidence=evidence
    )
