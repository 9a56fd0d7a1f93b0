"""The DSP board's serial frame (interfaces.md section 2): encoder and incremental decoder.

Wire layout, little-endian::

    offset size field
    0      2    sync 0xA5 0x5A
    2      1    version = 1
    3      1    N, sensor count (1..32)
    4      2    seq (wraps at 65536)
    6      4    board_time_us (wraps)
    10     4    sensor_ok bitmask, bit i = sensor i connected and fired
    14     1    flags: bit0 supply voltage ok, bit1 DSP overrun
    15     2    P, path records (0..N*N)
    17     ...  P records: tx u8, rx u8, n u8 (0..4), n x u16 time of flight in us
    end    2    CRC-16/CCITT-FALSE over bytes 2 .. end-1, stored little-endian

:class:`FrameDecoder` is pure (no I/O): ``feed(bytes)`` returns the cycles completed by those
bytes, whatever the chunking. Garbage cases and how they are counted (:class:`DecoderCounters`):

* bytes before a sync pattern that do not start a frame: ``garbage_bytes``; each run of them
  that is not the body of a rejected frame is one ``sync_lost``;
* a candidate frame is rejected for: wrong ``version``; N outside 1..32 (``bad_sensor_count``);
  P > N*N (``bad_path_count``); an echo count n > 4 (``bad_echo_count``); tx or rx >= N
  (``bad_sensor_index``); a frame longer than ``max_frame_bytes`` (``too_long``); a wrong
  ``crc``. When another sync + version + valid N starts inside the rejected candidate, the
  rejection is counted as ``truncated`` instead (a frame cut short and followed by the next);
* ``flush()`` (end of stream, disconnect) counts a pending partial frame as ``truncated``.

After a rejection the decoder resumes the sync search two bytes past the rejected sync. It
never skips the whole claimed length of a bad frame (unlike pymodbus' framer, it always moves
forward, but never past a possible good frame): a frame cut short must not swallow the intact
frame behind it; the CRC makes a false sync inside a bad frame harmless. The buffer never holds
more than ``max_frame_bytes`` between calls.

A frame cut short can still pass its CRC when the bytes that complete it are the head of the
next frame (cut one byte short and its CRC's high byte is 0xA5, the next frame's first byte:
1 in 256 such cuts). So after accepting a frame the decoder looks again at its tail: from the
earliest position in it where a sync marker (or a prefix of ``sync, version, N`` reaching the
frame's end) starts, a candidate is tried; if it is a good frame the short one has not
swallowed it (``overlapped`` counts these). A candidate that starts inside an accepted frame
and fails is no rejection and no garbage: those bytes belonged to a good frame.
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields

import numpy as np

from sonard.cycles.model import MAX_ECHOES, SUPPLY_OK, Cycle

SYNC = b"\xa5\x5a"
VERSION = 1
MAX_SENSORS = 32
HEADER_LEN = 17
CRC_LEN = 2
DEFAULT_MAX_FRAME_BYTES = 8192

_HEADER = struct.Struct("<2sBBHIIBH")
_HEADER_TAIL = struct.Struct("<HIIBH")  # from offset 4
_SYNC_V = SYNC + bytes([VERSION])
_K = np.arange(MAX_ECHOES, dtype=np.intp)


def crc16_ccitt_false(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0).

    ``binascii.crc_hqx`` is exactly this CRC when started at 0xFFFF (check value
    ``crc16_ccitt_false(b"123456789") == 0x29B1``).
    """
    return binascii.crc_hqx(data, 0xFFFF)


def encode_raw(
    seq: int,
    board_time_us: int,
    sensor_count: int,
    sensor_ok_mask: int,
    flags: int,
    records: Iterable[tuple[int, int, Sequence[int]]],
    version: int = VERSION,
) -> bytes:
    """A frame from raw field values, without validation (tests use it to build bad frames).

    Values are masked to their field widths; ``records`` are (tx, rx, [tof_us, ...]).
    """
    body = bytearray()
    p = 0
    for tx, rx, tofs in records:
        body += bytes((tx & 0xFF, rx & 0xFF, len(tofs) & 0xFF))
        body += struct.pack(f"<{len(tofs)}H", *(int(v) & 0xFFFF for v in tofs))
        p += 1
    head = _HEADER.pack(
        SYNC,
        version & 0xFF,
        sensor_count & 0xFF,
        seq & 0xFFFF,
        board_time_us & 0xFFFFFFFF,
        sensor_ok_mask & 0xFFFFFFFF,
        flags & 0xFF,
        p & 0xFFFF,
    )
    frame = head + bytes(body)
    return frame + struct.pack("<H", crc16_ccitt_false(frame[2:]))


def encode_frame(cycle: Cycle) -> bytes:
    """The serial frame of a cycle (the DSP board's side; used by the emulator and tests).

    ``board_time_us`` defaults to ``round(t * 1e6)``; seq and board time wrap; times of flight
    are rounded to whole µs and clipped to 0..65535. Raises ``ValueError`` for a cycle the
    frame cannot carry (sensor count, sensor index, echo count).
    """
    n_sensors = int(cycle.sensor_ok.shape[0])
    if not 1 <= n_sensors <= MAX_SENSORS:
        raise ValueError(f"sensor count {n_sensors} outside 1..{MAX_SENSORS}")
    p = cycle.path_count
    if p > n_sensors * n_sensors:
        raise ValueError(f"{p} path records, at most {n_sensors * n_sensors} for {n_sensors}")
    if p and (
        int(cycle.tx.min()) < 0
        or int(cycle.rx.min()) < 0
        or int(cycle.tx.max()) >= n_sensors
        or int(cycle.rx.max()) >= n_sensors
    ):
        raise ValueError(f"sensor index outside 0..{n_sensors - 1}")
    mask = int(np.dot(cycle.sensor_ok.astype(np.int64), 1 << np.arange(n_sensors, dtype=np.int64)))
    bt = cycle.board_time_us if cycle.board_time_us is not None else round(cycle.t * 1e6)
    tof = cycle.tof_us
    counts = np.isfinite(tof).sum(axis=1).astype(np.intp)
    if int(counts.max(initial=0)) > MAX_ECHOES:
        raise ValueError(f"more than {MAX_ECHOES} echoes on a path")
    # vectorised record layout: tx, rx, n, then n little-endian u16 (ascending, NaN dropped)
    ticks = np.clip(np.rint(np.sort(tof, axis=1)), 0, 0xFFFF)
    lengths = 3 + 2 * counts
    offs = np.zeros(p, dtype=np.intp)
    if p:
        np.cumsum(lengths[:-1], out=offs[1:])
    body = np.zeros(int(lengths.sum()), dtype=np.uint8)
    body[offs] = cycle.tx
    body[offs + 1] = cycle.rx
    body[offs + 2] = counts
    valid = _K[None, :] < counts[:, None]
    pos = (offs[:, None] + 3 + 2 * _K[None, :])[valid]
    vals = np.nan_to_num(ticks[valid]).astype(np.uint16)
    body[pos] = vals & 0xFF
    body[pos + 1] = vals >> 8
    head = _HEADER.pack(
        SYNC,
        VERSION,
        n_sensors,
        cycle.seq & 0xFFFF,
        int(bt) & 0xFFFFFFFF,
        mask,
        int(cycle.flags) & 0xFF,
        p,
    )
    frame = head + body.tobytes()
    return frame + struct.pack("<H", crc16_ccitt_false(frame[2:]))


@dataclass(slots=True)
class DecoderCounters:
    """What the decoder saw, by kind (see the module docstring)."""

    bytes: int = 0
    frames: int = 0
    garbage_bytes: int = 0
    sync_lost: int = 0
    crc: int = 0
    version: int = 0
    bad_sensor_count: int = 0
    bad_path_count: int = 0
    bad_echo_count: int = 0
    bad_sensor_index: int = 0
    too_long: int = 0
    truncated: int = 0
    overlapped: int = 0  # good frames whose head was the tail of the frame accepted before

    @property
    def rejected(self) -> int:
        """Candidate frames rejected, all kinds."""
        return (
            self.crc
            + self.version
            + self.bad_sensor_count
            + self.bad_path_count
            + self.bad_echo_count
            + self.bad_sensor_index
            + self.too_long
            + self.truncated
        )

    def as_dict(self) -> dict[str, int]:
        d = {f.name: int(getattr(self, f.name)) for f in fields(self)}
        d["rejected"] = self.rejected
        return d


class FrameDecoder:
    """Incremental decoder of DSP frames: ``feed(data) -> list[Cycle]``.

    ``t`` of a decoded cycle is ``board_time_us / 1e6`` (the board clock, which wraps); a
    reader that needs a monotonic host time builds a new cycle with it.
    """

    __slots__ = (
        "_buf", "_pos", "_hdr", "_counts", "_o", "_skipping", "_overlap", "counters", "max_frame"
    )

    def __init__(self, max_frame_bytes: int = DEFAULT_MAX_FRAME_BYTES) -> None:
        if max_frame_bytes < HEADER_LEN + CRC_LEN:
            raise ValueError(f"max_frame_bytes must be at least {HEADER_LEN + CRC_LEN}")
        self.max_frame = max_frame_bytes
        self.counters = DecoderCounters()
        self._buf = bytearray()
        self._pos = 0
        self._hdr: tuple[int, int, int, int, int, int] | None = None  # N, seq, bt, mask, fl, P
        self._counts: list[int] = []  # echo counts of the records walked so far
        self._o = HEADER_LEN
        self._skipping = False
        # end (buffer offset) of the frame accepted last while _pos is still inside it: the
        # candidate at _pos is a second look at that frame's tail; 0 otherwise
        self._overlap = 0

    @property
    def buffered(self) -> int:
        """Bytes held for a frame not complete yet (never more than ``max_frame_bytes``)."""
        return len(self._buf) - self._pos

    def feed(self, data: bytes | bytearray | memoryview) -> list[Cycle]:
        """Decode what ``data`` completes; returns the cycles in stream order."""
        self.counters.bytes += len(data)
        self._buf += data
        out: list[Cycle] = []
        self._run(out, final=False)
        return out

    def flush(self) -> list[Cycle]:
        """End of stream (disconnect): a pending partial frame counts as truncated; any whole
        frames behind its sync are still decoded. The buffer is empty afterwards."""
        out: list[Cycle] = []
        self._run(out, final=True)
        rest = len(self._buf) - max(self._pos, self._overlap)
        if rest > 0:
            self.counters.garbage_bytes += rest
        self._buf.clear()
        self._pos = 0
        self._overlap = 0
        self._reset_candidate()
        self._skipping = False
        return out

    # -- internals -------------------------------------------------------------------------

    def _reset_candidate(self) -> None:
        self._hdr = None
        self._counts = []
        self._o = HEADER_LEN

    def _run(self, out: list[Cycle], final: bool) -> None:
        buf = self._buf
        c = self.counters
        while True:
            if self._overlap and self._pos >= self._overlap:
                self._overlap = 0
            if self._hdr is None and (
                len(buf) - self._pos < 2 or buf[self._pos] != 0xA5 or buf[self._pos + 1] != 0x5A
            ):
                i = buf.find(SYNC, self._pos)
                if i < 0:
                    keep = 1 if len(buf) > self._pos and buf[-1] == 0xA5 else 0
                    skipped = len(buf) - max(self._pos, self._overlap) - keep
                    if skipped > 0:
                        c.garbage_bytes += skipped
                        if not self._skipping:
                            c.sync_lost += 1
                            self._skipping = True  # one event per garbage run
                    self._pos = len(buf) - keep
                    if self._overlap and self._pos >= self._overlap:
                        self._overlap = 0
                    break
                skipped = i - max(self._pos, self._overlap)
                if skipped > 0:
                    c.garbage_bytes += skipped
                    if not self._skipping:
                        c.sync_lost += 1
                self._pos = i
                continue  # the overlap end may have been passed
            status = self._try(out)
            if status:
                continue
            # need more bytes
            if self.buffered >= 2 and (final or self._intact_frame_inside()):
                self._reject("truncated", forced=True)
                continue
            break
        if self._pos:
            del buf[: self._pos]
            self._overlap = max(0, self._overlap - self._pos)
            self._pos = 0

    def _tail_start(self, lo: int, end: int) -> int:
        """Earliest offset in ``[lo, end)`` where a frame could start whose head is the tail
        of the frame ending at ``end``: a sync marker with a plausible version and N, or
        their prefix cut by ``end``; -1 if none."""
        buf = self._buf
        j = buf.find(SYNC, lo, end)
        while j >= 0:
            if (j + 2 >= end or buf[j + 2] == VERSION) and (
                j + 3 >= end or 1 <= buf[j + 3] <= MAX_SENSORS
            ):
                return j
            j = buf.find(SYNC, j + 1, end)
        if end - 1 >= lo and buf[end - 1] == 0xA5:
            return end - 1
        return -1

    def _intact_frame_inside(self) -> bool:
        """Whether a complete frame with a good CRC starts inside the pending candidate: then
        the candidate was cut short, and waiting for its claimed length would delay that frame
        by a cycle."""
        buf = self._buf
        j = buf.find(_SYNC_V, self._pos + 2)
        while j >= 0:
            if _intact_length(buf, j, self.max_frame):
                return True
            j = buf.find(_SYNC_V, j + 2)
        return False

    def _reject(self, kind: str, examined: int = 0, forced: bool = False) -> bool:
        buf, pos = self._buf, self._pos
        if pos < self._overlap:
            # a second look inside the frame accepted last: not a frame, nothing to count
            j = self._tail_start(pos + 1, self._overlap)
            self._pos = j if j >= 0 else self._overlap
            self._reset_candidate()
            return True
        if not forced:
            j = buf.find(_SYNC_V, pos + 2, pos + examined + 2)
            if j >= 0 and j + 3 < len(buf) and 1 <= buf[j + 3] <= MAX_SENSORS:
                kind = "truncated"
        setattr(self.counters, kind, getattr(self.counters, kind) + 1)
        self._pos = pos + 2
        self._reset_candidate()
        self._skipping = True
        return True

    def _try(self, out: list[Cycle]) -> bool:
        """Advance the candidate at ``_pos``; True when it was emitted or rejected."""
        buf, pos = self._buf, self._pos
        avail = len(buf) - pos
        hdr = self._hdr
        if hdr is None:
            if avail < 4:
                return False
            if buf[pos + 2] != VERSION:
                return self._reject("version", 3)
            n = buf[pos + 3]
            if not 1 <= n <= MAX_SENSORS:
                return self._reject("bad_sensor_count", 4)
            if avail < HEADER_LEN:
                return False
            seq, bt, mask, flags, p = _HEADER_TAIL.unpack_from(buf, pos + 4)
            if p > n * n:
                return self._reject("bad_path_count", HEADER_LEN)
            if HEADER_LEN + 3 * p + CRC_LEN > self.max_frame:
                return self._reject("too_long", HEADER_LEN)
            hdr = self._hdr = (n, seq, bt, mask, flags, p)
        n, seq, bt, mask, flags, p = hdr
        counts = self._counts
        o = pos + self._o  # absolute offset of the next record
        last = len(buf) - 3  # a record header must fit
        append = counts.append
        # the record walk: one step per path record (its echo count), never per byte; the
        # sensor indices are checked vectorised once the frame is complete
        for _ in range(p - len(counts)):
            if o > last:
                break
            ne = buf[o + 2]
            if ne > MAX_ECHOES:
                return self._reject("bad_echo_count", o - pos + 3)
            append(ne)
            o += 3 + ne + ne
        o -= pos
        self._o = o
        if len(counts) < p:
            # at least one more record (3 bytes) and the CRC still to come
            if o + 3 + CRC_LEN > self.max_frame:
                return self._reject("too_long", o)
            return False
        total = o + CRC_LEN
        if total > self.max_frame:
            return self._reject("too_long", o)
        if avail < total:
            return False
        frame = bytes(buf[pos : pos + total])
        if binascii.crc_hqx(memoryview(frame)[2:o], 0xFFFF) != frame[o] | (frame[o + 1] << 8):
            return self._reject("crc", total)
        cyc = _build_cycle(frame, counts, n, seq, bt, mask, flags)
        if cyc is None:
            return self._reject("bad_sensor_index", total)
        out.append(cyc)
        self.counters.frames += 1
        end = pos + total
        if pos < self._overlap:
            self.counters.overlapped += 1
        # a second look at this frame's tail: it may be the head of the next frame
        j = self._tail_start(pos + 2, end)
        self._pos = j if j >= 0 else end
        self._overlap = end if j >= 0 else 0
        self._reset_candidate()
        self._skipping = False
        return True


def _intact_length(buf: bytearray, j: int, max_frame: int) -> int:
    """Length of a complete, valid frame at ``buf[j]``, else 0 (non-incremental check)."""
    avail = len(buf) - j
    if avail < HEADER_LEN + CRC_LEN:
        return 0
    n = buf[j + 3]
    if not 1 <= n <= MAX_SENSORS:
        return 0
    p = int.from_bytes(buf[j + 15 : j + 17], "little")
    if p > n * n:
        return 0
    o = HEADER_LEN
    for _ in range(p):
        b = j + o
        if o + 3 > avail or buf[b + 2] > MAX_ECHOES or buf[b] >= n or buf[b + 1] >= n:
            return 0
        o += 3 + 2 * buf[b + 2]
        if o + CRC_LEN > max_frame:
            return 0
    if o + CRC_LEN > avail:
        return 0
    crc = buf[j + o] | (buf[j + o + 1] << 8)
    if binascii.crc_hqx(bytes(buf[j + 2 : j + o]), 0xFFFF) != crc:
        return 0
    return o + CRC_LEN


def _build_cycle(
    frame: bytes, counts: list[int], n: int, seq: int, bt: int, mask: int, flags: int
) -> Cycle | None:
    """The cycle of a complete frame whose CRC is good; None if a sensor index is >= N."""
    a = np.frombuffer(frame, dtype=np.uint8)
    ne = np.array(counts, dtype=np.intp)
    o = np.empty(ne.shape[0], dtype=np.intp)
    if o.shape[0]:
        o[0] = HEADER_LEN
        np.cumsum(3 + 2 * ne[:-1], out=o[1:])
        o[1:] += HEADER_LEN
    tx = a[o].astype(np.int64)
    rx = a[o + 1].astype(np.int64)
    if o.shape[0] and (int(tx.max()) >= n or int(rx.max()) >= n):
        return None
    valid = _K[None, :] < ne[:, None]
    idx = np.where(valid, o[:, None] + 3 + 2 * _K[None, :], 0)
    tof = a[idx].astype(np.float64) + 256.0 * a[idx + 1]
    tof[~valid] = np.nan
    tof.sort(axis=1)  # the wire says ascending; keep the Cycle invariant if it is not
    ok = ((mask >> np.arange(n)) & 1).astype(np.bool_)
    return Cycle(
        seq=seq,
        t=bt / 1e6,
        tx=tx,
        rx=rx,
        tof_us=tof,
        sensor_ok=ok,
        board_time_us=bt,
        flags=flags,
    )


__all__ = [
    "DEFAULT_MAX_FRAME_BYTES",
    "SUPPLY_OK",
    "DecoderCounters",
    "FrameDecoder",
    "crc16_ccitt_false",
    "encode_frame",
    "encode_raw",
]
